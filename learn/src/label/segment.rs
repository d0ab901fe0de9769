//! The default segmenter: clicks to a mask by a graph cut with colour models (GrabCut-like,
//! seeded by clicks instead of a rectangle), no model download.
//!
//! ```
//! use flowrt_learn::label::{Click, Rgb, Segmenter, segment::ClickSegmenter};
//! // A red square on grey.
//! let (w, h) = (64, 48);
//! let mut data = vec![128u8; w * h * 3];
//! for y in 10..30 {
//!     for x in 20..44 {
//!         data[(y * w + x) * 3..][..3].copy_from_slice(&[220, 30, 30]);
//!     }
//! }
//! let frame = Rgb { width: w, height: h, data: &data };
//! let click = Click { x: 32.0, y: 20.0, positive: true };
//! let mask = ClickSegmenter::default().segment(frame, &[click], None).unwrap();
//! assert_eq!(mask.data.iter().filter(|&&v| v == 1).count(), 20 * 24);
//! ```
//!
//! Each click fixes a small disc (object or background) and lends its colours to that side's
//! model; the background model also gets the rest of the image (or, when correcting, everything
//! outside the previous mask), since the objects are a small part of a frame. A cut, a
//! re-estimate of both models from it and a second cut (GrabCut's iteration) follow. A previous
//! mask is a soft prior; a new click first moves the region of its colour round it to its side
//! (a negative click takes a wrongly included part out, a positive one adds a missed part), then
//! the cut settles the boundary. Only regions connected to a positive click or
//! to the previous mask are kept: a same-coloured object elsewhere is not the one clicked.

use super::colour::Samples;
use super::cut::{Energy, cut};
use super::raster::{Small, factor_for, grow_mask, regions, shrink, shrink_mask};
use super::{Click, LabelError, Mask, Rgb, Segmenter, check_frame};

/// Graph-cut segmentation from clicks (see the module doc).
#[derive(Debug, Clone)]
pub struct ClickSegmenter {
    /// The frame is box-averaged to at most this many pixels first (speed: a 640x480 frame is
    /// cut at 320x240).
    pub max_pixels: usize,
    /// Radius of the disc a click fixes, frame pixels.
    pub click_radius_px: f64,
    /// Cost of a cut between two equal colours, nats (the smoothness weight).
    pub smoothness: f32,
    /// How strongly the previous mask holds where the clicks and colours do not say otherwise,
    /// nats per pixel.
    pub prior_nats: f32,
    /// When correcting a previous mask, a click moves the region of its colour (within this RGB
    /// distance, 0-255, of the clicked pixel's) to its side before the cut.
    pub flood_tolerance: f32,
    /// Cuts, each after re-estimating the colour models from the last one.
    pub iterations: usize,
}

impl Default for ClickSegmenter {
    fn default() -> Self {
        Self {
            max_pixels: 320 * 240,
            click_radius_px: 5.0,
            smoothness: 12.0,
            prior_nats: 1.5,
            flood_tolerance: 40.0,
            iterations: 2,
        }
    }
}

/// The cells 4-connected to `start` whose colour lies within `tolerance` (RGB distance, 0-255)
/// of the colour at `start`.
fn flood(small: &Small, start: usize, tolerance: f32) -> Vec<usize> {
    let (w, h) = (small.width, small.height);
    let seed = small.rgb[start];
    let near = |i: usize| {
        let c = small.rgb[i];
        (0..3).map(|k| (c[k] - seed[k]).powi(2)).sum::<f32>() <= tolerance * tolerance
    };
    let mut seen = vec![false; w * h];
    let mut stack = vec![start];
    seen[start] = true;
    let mut out = Vec::new();
    while let Some(i) = stack.pop() {
        out.push(i);
        let (x, y) = (i % w, i / w);
        let next = [
            (x > 0).then(|| i - 1),
            (x + 1 < w).then(|| i + 1),
            (y > 0).then(|| i - w),
            (y + 1 < h).then(|| i + w),
        ];
        for j in next.into_iter().flatten() {
            if !seen[j] && near(j) {
                seen[j] = true;
                stack.push(j);
            }
        }
    }
    out
}

/// Cells within `radius` cells of (`cx`, `cy`).
fn disc(small: &Small, cx: usize, cy: usize, radius: usize) -> Vec<usize> {
    let r = radius as isize;
    let mut out = Vec::new();
    for dy in -r..=r {
        for dx in -r..=r {
            let (x, y) = (cx as isize + dx, cy as isize + dy);
            if dx * dx + dy * dy <= r * r
                && (0..small.width as isize).contains(&x)
                && (0..small.height as isize).contains(&y)
            {
                out.push(y as usize * small.width + x as usize);
            }
        }
    }
    out
}

impl Segmenter for ClickSegmenter {
    fn segment(
        &mut self,
        frame: Rgb<'_>,
        clicks: &[Click],
        previous: Option<&Mask>,
    ) -> Result<Mask, LabelError> {
        check_frame(frame, "the frame to segment")?;
        for c in clicks {
            if !(c.x >= 0.0 && c.y >= 0.0 && c.x < frame.width as f64 && c.y < frame.height as f64)
            {
                return Err(LabelError::Invalid(format!(
                    "click at ({}, {}) lies outside the {}x{} frame",
                    c.x, c.y, frame.width, frame.height
                )));
            }
        }
        if let Some(p) = previous
            && (p.width, p.height, p.data.len())
                != (frame.width, frame.height, frame.data.len() / 3)
        {
            return Err(LabelError::Invalid(format!(
                "the previous mask is {}x{} ({} bytes) but the frame is {}x{}; pass the mask of this frame",
                p.width,
                p.height,
                p.data.len(),
                frame.width,
                frame.height
            )));
        }
        let small = shrink(
            frame,
            factor_for(frame.width, frame.height, self.max_pixels),
        );
        let n = small.width * small.height;
        let f = small.factor as f64;
        let radius = (self.click_radius_px / f).round().max(1.0) as usize;
        let cell = |c: &Click| {
            let x = ((c.x / f) as usize).min(small.width - 1);
            let y = ((c.y / f) as usize).min(small.height - 1);
            y * small.width + x
        };
        // Later clicks override earlier ones where their discs overlap: they are corrections.
        let mut hard = vec![0i8; n];
        let (mut pos_cells, mut neg_cells) = (Vec::new(), Vec::new());
        for c in clicks {
            let i = cell(c);
            for j in disc(&small, i % small.width, i / small.width, radius) {
                hard[j] = if c.positive { 1 } else { -1 };
            }
        }
        for (j, &v) in hard.iter().enumerate() {
            match v {
                1 => pos_cells.push(j),
                -1 => neg_cells.push(j),
                _ => {}
            }
        }
        let mut before = previous.map(|p| shrink_mask(p, &small));
        if let Some(b) = &mut before {
            // A correction: the click's colour region, as far as it reaches, changes side.
            for c in clicks {
                let side = if c.positive { 1.0 } else { 0.0 };
                for i in flood(&small, cell(c), self.flood_tolerance) {
                    b[i] = side;
                }
            }
        }
        if pos_cells.is_empty() && before.as_ref().is_none_or(|b| b.iter().all(|&v| v < 0.5)) {
            return Ok(Mask {
                width: frame.width,
                height: frame.height,
                data: vec![0; frame.width * frame.height],
            });
        }
        let prior: Vec<f32> = match &before {
            Some(b) => b
                .iter()
                .map(|&v| self.prior_nats * (2.0 * v - 1.0))
                .collect(),
            None => vec![0.0; n],
        };

        // First models: clicks, and the previous mask or the whole image.
        let mut object = Samples::default();
        let mut background = Samples::default();
        object.add(&small.rgb, pos_cells.iter().copied(), 1.0);
        background.add(&small.rgb, neg_cells.iter().copied(), 1.0);
        match &before {
            Some(b) => {
                object.add(
                    &small.rgb,
                    (0..n).filter(|&i| b[i] >= 0.5 && hard[i] == 0),
                    1.0,
                );
                background.add(
                    &small.rgb,
                    (0..n).filter(|&i| b[i] < 0.5 && hard[i] == 0),
                    1.0,
                );
            }
            None => background.add(&small.rgb, (0..n).filter(|&i| hard[i] == 0), 1.0),
        }
        let mut labels = Vec::new();
        for it in 0..self.iterations.max(1) {
            if it > 0 {
                object = Samples::default();
                background = Samples::default();
                object.add(&small.rgb, pos_cells.iter().copied(), 1.0);
                background.add(&small.rgb, neg_cells.iter().copied(), 1.0);
                object.add(&small.rgb, (0..n).filter(|&i| labels[i] == 1), 1.0);
                background.add(&small.rgb, (0..n).filter(|&i| labels[i] == 0), 1.0);
            }
            labels = cut(&Energy {
                small: &small,
                object: &object.model(),
                background: &background.model(),
                prior: &prior,
                hard: &hard,
                smoothness: self.smoothness,
            });
        }

        // Keep the regions a positive click or the previous mask vouches for.
        let (id, count) = regions(&labels, small.width, small.height);
        let mut keep = vec![false; count as usize + 1];
        for c in clicks.iter().filter(|c| c.positive) {
            keep[id[cell(c)] as usize] = true;
        }
        if let Some(b) = &before {
            for i in 0..n {
                if b[i] >= 0.5 {
                    keep[id[i] as usize] = true;
                }
            }
        }
        keep[0] = false;
        let kept: Vec<u8> = id.iter().map(|&r| u8::from(keep[r as usize])).collect();
        Ok(grow_mask(&kept, &small, frame.width, frame.height))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 160x120 grey frame with a red box and a same-coloured one beside it, and a green patch
    /// inside the first (a wrongly included region once the click's disc is green).
    fn scene() -> (Vec<u8>, usize, usize) {
        let (w, h) = (160, 120);
        let mut data = vec![0u8; w * h * 3];
        for (i, px) in data.chunks_mut(3).enumerate() {
            let (x, y) = (i % w, i / w);
            let noise = ((x * 7 + y * 13) % 9) as u8;
            let c = if (30..90).contains(&x) && (30..80).contains(&y) {
                if (70..90).contains(&x) && (30..50).contains(&y) {
                    [40, 190, 40]
                } else {
                    [200, 40, 30]
                }
            } else if (110..140).contains(&x) && (40..70).contains(&y) {
                [200, 40, 30]
            } else {
                [120, 120, 110]
            };
            px.copy_from_slice(&c.map(|v| v + noise));
        }
        (data, w, h)
    }

    fn count(m: &Mask, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>) -> usize {
        ys.flat_map(|y| xs.clone().map(move |x| (x, y)))
            .filter(|&(x, y)| m.data[y * m.width + x] == 1)
            .count()
    }

    fn click(x: f64, y: f64, positive: bool) -> Click {
        Click { x, y, positive }
    }

    #[test]
    fn a_click_takes_its_box_but_not_a_same_coloured_one_elsewhere() {
        let (data, w, h) = scene();
        let frame = Rgb {
            width: w,
            height: h,
            data: &data,
        };
        let m = ClickSegmenter::default()
            .segment(frame, &[click(50.0, 60.0, true)], None)
            .unwrap();
        let red = 60 * 50 - 20 * 20;
        assert!(
            count(&m, 30..90, 30..80) >= red * 95 / 100,
            "{}",
            count(&m, 30..90, 30..80)
        );
        assert_eq!(count(&m, 100..160, 0..120), 0);
        assert_eq!(count(&m, 0..30, 0..120) + count(&m, 30..90, 0..28), 0);
    }

    #[test]
    fn clicks_correct_a_previous_mask_both_ways() {
        let (data, w, h) = scene();
        let frame = Rgb {
            width: w,
            height: h,
            data: &data,
        };
        let mut s = ClickSegmenter::default();
        // Clicking the green patch too takes the whole box, patch included.
        let both = [click(50.0, 60.0, true), click(80.0, 40.0, true)];
        let m = s.segment(frame, &both, None).unwrap();
        assert!(
            count(&m, 70..90, 30..50) >= 380,
            "{}",
            count(&m, 70..90, 30..50)
        );
        // A negative click on the patch takes it out again, keeping the red.
        let m2 = s
            .segment(frame, &[click(80.0, 40.0, false)], Some(&m))
            .unwrap();
        assert!(
            count(&m2, 72..88, 32..48) <= 10,
            "{}",
            count(&m2, 72..88, 32..48)
        );
        assert!(
            count(&m2, 30..70, 50..80) >= 1150,
            "{}",
            count(&m2, 30..70, 50..80)
        );
        // A positive click on the second box adds it, keeping the first.
        let m3 = s
            .segment(frame, &[click(125.0, 55.0, true)], Some(&m2))
            .unwrap();
        assert!(
            count(&m3, 110..140, 40..70) >= 850,
            "{}",
            count(&m3, 110..140, 40..70)
        );
        assert!(count(&m3, 30..70, 50..80) >= 1150);
    }

    #[test]
    fn a_click_outside_the_frame_or_a_mismatched_mask_is_an_error() {
        let (data, w, h) = scene();
        let frame = Rgb {
            width: w,
            height: h,
            data: &data,
        };
        let mut s = ClickSegmenter::default();
        let e = s
            .segment(frame, &[click(500.0, 3.0, true)], None)
            .unwrap_err();
        assert!(e.to_string().contains("outside the 160x120 frame"), "{e}");
        let small = Mask {
            width: 4,
            height: 4,
            data: vec![0; 16],
        };
        let e = s.segment(frame, &[], Some(&small)).unwrap_err();
        assert!(e.to_string().contains("previous mask is 4x4"), "{e}");
    }
}
