//! Pixel-grid operations the segmenter and tracker share: resampling between a frame and the
//! working grid, morphology by distance, and connected regions.

use super::{Mask, Rgb};

/// A frame box-averaged by an integer `factor`, as interleaved RGB f32 (0-255).
pub struct Small {
    pub width: usize,
    pub height: usize,
    pub factor: usize,
    pub rgb: Vec<[f32; 3]>,
}

/// The integer factor that brings `width x height` to at most `max_pixels`.
pub fn factor_for(width: usize, height: usize, max_pixels: usize) -> usize {
    let mut f = 1;
    while (width / f) * (height / f) > max_pixels.max(1) {
        f += 1;
    }
    f
}

/// `frame` averaged over `factor x factor` blocks (a partial block at the edge is dropped).
pub fn shrink(frame: Rgb<'_>, factor: usize) -> Small {
    let (w, h) = (
        (frame.width / factor).max(1),
        (frame.height / factor).max(1),
    );
    let mut rgb = vec![[0.0f32; 3]; w * h];
    let norm = 1.0 / (factor * factor) as f32;
    for (y, row) in rgb.chunks_mut(w).enumerate() {
        for (x, px) in row.iter_mut().enumerate() {
            let mut sum = [0u32; 3];
            for yy in y * factor..((y + 1) * factor).min(frame.height) {
                let line = &frame.data[yy * frame.width * 3..];
                for xx in x * factor..((x + 1) * factor).min(frame.width) {
                    for c in 0..3 {
                        sum[c] += u32::from(line[xx * 3 + c]);
                    }
                }
            }
            *px = sum.map(|s| s as f32 * norm);
        }
    }
    Small {
        width: w,
        height: h,
        factor,
        rgb,
    }
}

/// A full-size mask block-averaged onto the working grid, as the fraction of object pixels.
pub fn shrink_mask(mask: &Mask, small: &Small) -> Vec<f32> {
    let f = small.factor;
    let mut out = vec![0.0f32; small.width * small.height];
    for (y, row) in out.chunks_mut(small.width).enumerate() {
        for (x, v) in row.iter_mut().enumerate() {
            let (mut hits, mut n) = (0u32, 0u32);
            for yy in y * f..((y + 1) * f).min(mask.height) {
                for xx in x * f..((x + 1) * f).min(mask.width) {
                    hits += u32::from(mask.data[yy * mask.width + xx] != 0);
                    n += 1;
                }
            }
            *v = if n == 0 { 0.0 } else { hits as f32 / n as f32 };
        }
    }
    out
}

/// A working-grid labelling back at `width x height`: bilinear over the cell centres,
/// thresholded at one half, so boundaries are not staircases of `factor` pixels.
pub fn grow_mask(labels: &[u8], small: &Small, width: usize, height: usize) -> Mask {
    let (sw, sh) = (small.width, small.height);
    let f = small.factor as f32;
    let at = |x: usize, y: usize| f32::from(labels[y.min(sh - 1) * sw + x.min(sw - 1)]);
    let mut data = vec![0u8; width * height];
    for (y, row) in data.chunks_mut(width).enumerate() {
        let sy = ((y as f32 + 0.5) / f - 0.5).max(0.0);
        let (y0, ty) = (sy as usize, sy.fract());
        for (x, v) in row.iter_mut().enumerate() {
            let sx = ((x as f32 + 0.5) / f - 0.5).max(0.0);
            let (x0, tx) = (sx as usize, sx.fract());
            let top = at(x0, y0) * (1.0 - tx) + at(x0 + 1, y0) * tx;
            let bottom = at(x0, y0 + 1) * (1.0 - tx) + at(x0 + 1, y0 + 1) * tx;
            *v = u8::from(top * (1.0 - ty) + bottom * ty >= 0.5);
        }
    }
    Mask {
        width,
        height,
        data,
    }
}

/// City-block distance (in cells) from each cell to the nearest cell where `inside` is false;
/// 0 outside. Two passes.
pub fn distance_inside(inside: &[bool], width: usize, height: usize) -> Vec<u32> {
    let far = (width + height) as u32;
    let mut d: Vec<u32> = inside.iter().map(|&i| if i { far } else { 0 }).collect();
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            if d[i] == 0 {
                continue;
            }
            let mut v = d[i];
            if x > 0 {
                v = v.min(d[i - 1] + 1);
            }
            if y > 0 {
                v = v.min(d[i - width] + 1);
            }
            d[i] = v;
        }
    }
    for y in (0..height).rev() {
        for x in (0..width).rev() {
            let i = y * width + x;
            let mut v = d[i];
            if x + 1 < width {
                v = v.min(d[i + 1] + 1);
            }
            if y + 1 < height {
                v = v.min(d[i + width] + 1);
            }
            d[i] = v;
        }
    }
    d
}

/// 4-connected regions of the cells where `on` holds: a region id per cell (0 = off, 1..).
pub fn regions(on: &[u8], width: usize, height: usize) -> (Vec<u32>, u32) {
    let mut id = vec![0u32; on.len()];
    let mut next = 0u32;
    let mut stack = Vec::new();
    for start in 0..on.len() {
        if on[start] == 0 || id[start] != 0 {
            continue;
        }
        next += 1;
        id[start] = next;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % width, i / width);
            let mut visit = |j: usize| {
                if on[j] != 0 && id[j] == 0 {
                    id[j] = next;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < width {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - width);
            }
            if y + 1 < height {
                visit(i + width);
            }
        }
    }
    (id, next)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shrinking_and_growing_a_mask_keeps_a_block_in_place() {
        let (w, h) = (40, 30);
        let mut data = vec![0u8; w * h];
        for y in 10..20 {
            for x in 8..24 {
                data[y * w + x] = 1;
            }
        }
        let mask = Mask {
            width: w,
            height: h,
            data,
        };
        let frame = vec![0u8; w * h * 3];
        let small = shrink(
            Rgb {
                width: w,
                height: h,
                data: &frame,
            },
            2,
        );
        let labels: Vec<u8> = shrink_mask(&mask, &small)
            .iter()
            .map(|&v| u8::from(v >= 0.5))
            .collect();
        assert_eq!(grow_mask(&labels, &small, w, h), mask);
    }

    #[test]
    fn distance_and_regions_see_two_separate_blocks() {
        let (w, h) = (7, 3);
        let on: Vec<u8> = [0, 1, 1, 1, 0, 1, 1].repeat(h);
        let inside: Vec<bool> = on.iter().map(|&v| v != 0).collect();
        let d = distance_inside(&inside, w, h);
        assert_eq!(&d[w..2 * w], &[0, 1, 2, 1, 0, 1, 2]);
        let (id, n) = regions(&on, w, h);
        assert_eq!(n, 2);
        assert_eq!((id[1], id[3], id[5], id[6]), (1, 1, 2, 2));
    }
}
