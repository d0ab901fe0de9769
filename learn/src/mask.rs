//! The task-relevant objects' mask of a label image, at the model's mask size.

/// The union of `labels`' pixels in a label image, area-averaged to `(h, w)` and thresholded at
/// half a cell.
pub fn task_mask(
    image: &[u8],
    width: usize,
    height: usize,
    labels: &[u8],
    hw: (usize, usize),
) -> Vec<f32> {
    let (mh, mw) = hw;
    let mut out = vec![0.0; mh * mw];
    for (my, row) in out.chunks_mut(mw).enumerate() {
        let (y0, y1) = (
            my * height / mh,
            ((my + 1) * height / mh).max(my * height / mh + 1),
        );
        for (mx, cell) in row.iter_mut().enumerate() {
            let (x0, x1) = (
                mx * width / mw,
                ((mx + 1) * width / mw).max(mx * width / mw + 1),
            );
            let mut hits = 0usize;
            for y in y0..y1.min(height) {
                let line = &image[y * width..(y + 1) * width];
                hits += line[x0..x1.min(width)]
                    .iter()
                    .filter(|v| labels.contains(v))
                    .count();
            }
            let area = (y1 - y0) * (x1 - x0);
            *cell = if 2 * hits >= area { 1.0 } else { 0.0 };
        }
    }
    out
}
