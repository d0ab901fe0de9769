//! The default tracker: a seed mask carried frame to frame by dense optical flow, each warped
//! mask then re-cut against the seed frame's colour models, so boundary errors do not add up.
//!
//! ```
//! use flowrt_learn::label::{Mask, Rgb, Tracker, iou, track::FlowTracker};
//! // A red square moving right 3 pixels a frame over a textured floor.
//! let (w, h) = (96, 64);
//! let frame = |t: usize| -> Vec<u8> {
//!     (0..w * h).flat_map(|i| {
//!         let (x, y) = (i % w, i / w);
//!         let inside = (20 + 3 * t..44 + 3 * t).contains(&x) && (20..40).contains(&y);
//!         if inside { [220, 30, 30] } else { [100 + ((x / 4 + y / 4) % 2 * 40) as u8, 110, 100] }
//!     }).collect()
//! };
//! let frames: Vec<Vec<u8>> = (0..6).map(frame).collect();
//! let rgb: Vec<Rgb> = frames.iter().map(|d| Rgb { width: w, height: h, data: d }).collect();
//! let truth = |t: usize| Mask {
//!     width: w,
//!     height: h,
//!     data: frames[t].chunks(3).map(|p| u8::from(p == [220, 30, 30])).collect(),
//! };
//! let masks = FlowTracker::default().propagate(&rgb, 0, &truth(0)).unwrap();
//! assert!(iou(&masks[5], &truth(5)).unwrap() > 0.9);
//! ```
//!
//! Each step: flow from the new frame back to the last labelled one ([`super::flow`]), the last
//! mask sampled through it, and a graph cut ([`super::segment`]) over a band round the warped
//! boundary, with the warped mask as a soft prior and everything beyond the band fixed to the
//! background. The colour models come from the seed frame and its mask only, so a drifting
//! mask cannot teach them its errors.
//!
//! The seed frame's background cannot know what comes up to the object later: a robot's dark
//! fingers touching a black box are, to it, box colours, and the cut took them in the frame they
//! touched and kept them. So each band cell's colour is also scored against the background next
//! to it in the frame being cut ([`FlowTracker::local_background`]): a colour that the warped
//! background a few cells away holds too is no evidence for the object, and the warped mask
//! decides there.

use super::colour::{ColourModel, Samples};
use super::cut::{Energy, cut};
use super::flow::{FlowOptions, Grey, flow, sample};
use super::raster::{Small, distance_inside, factor_for, grow_mask, regions, shrink, shrink_mask};
use super::{LabelError, Mask, Rgb, Tracker, check_propagate};

/// Optical-flow propagation with colour refinement (see the module doc).
#[derive(Debug, Clone)]
pub struct FlowTracker {
    /// Frames are box-averaged to at most this many pixels for flow and cut.
    pub max_pixels: usize,
    pub flow: FlowOptions,
    /// Half width of the band round the warped boundary that the cut may move, working-grid cells.
    pub band_cells: usize,
    /// Strength of the warped mask as a prior, nats per cell at its most certain.
    pub prior_nats: f32,
    /// Smoothness weight of the cut, nats (as [`super::segment::ClickSegmenter::smoothness`]).
    pub smoothness: f32,
    /// Half width of the window of background cells each band cell's colour is compared with,
    /// working-grid cells.
    pub local_radius_cells: usize,
    /// Only cells at least this far outside the warped mask count as its local background, so
    /// that a warp a cell or two off does not teach it the object's own colours.
    pub local_margin_cells: u32,
}

impl Default for FlowTracker {
    fn default() -> Self {
        Self {
            max_pixels: 320 * 240,
            flow: FlowOptions::default(),
            band_cells: 6,
            prior_nats: 2.0,
            smoothness: 12.0,
            local_radius_cells: 4,
            local_margin_cells: 3,
        }
    }
}

/// The seed frame's colour models: the mask, and the background near it plus the whole frame.
fn models(small: &Small, seed: &[f32]) -> (ColourModel, ColourModel) {
    let n = seed.len();
    let outside: Vec<bool> = seed.iter().map(|&v| v < 0.5).collect();
    let d_out = distance_inside(&outside, small.width, small.height);
    let mut object = Samples::default();
    let mut background = Samples::default();
    object.add(&small.rgb, (0..n).filter(|&i| !outside[i]), 1.0);
    background.add(
        &small.rgb,
        (0..n).filter(|&i| outside[i] && d_out[i] <= 12),
        1.0,
    );
    background.add(&small.rgb, (0..n).filter(|&i| outside[i]), 1.0);
    (object.model(), background.model())
}

/// Width of the local background's Gaussian kernel, grey levels per channel: at this width its
/// peak density times a colour bin's volume (16^3) is one, so its costs are on the histograms'
/// scale.
const LOCAL_SIGMA: f32 = 6.383;

impl FlowTracker {
    /// How much likelier each cell `i` of `cells` is under the colours of the background round it
    /// than under the seed frame's `background`, nats (0 where not): a kernel density over the
    /// cells of `frame` within [`Self::local_radius_cells`] that lie at least
    /// [`Self::local_margin_cells`] outside the warped mask (`d_out`, cells).
    fn local_background(
        &self,
        frame: &Small,
        d_out: &[u32],
        background: &ColourModel,
        cells: impl Iterator<Item = usize>,
    ) -> Vec<f32> {
        let (w, h, r) = (frame.width, frame.height, self.local_radius_cells);
        let inv = 1.0 / (2.0 * LOCAL_SIGMA * LOCAL_SIGMA);
        cells
            .map(|i| {
                let (x, y, c) = (i % w, i / w, frame.rgb[i]);
                let (mut density, mut n) = (0.0f32, 0usize);
                for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
                    for j in yy * w + x.saturating_sub(r)..yy * w + (x + r + 1).min(w) {
                        if d_out[j] >= self.local_margin_cells {
                            let q = frame.rgb[j];
                            let d2: f32 = (0..3).map(|k| (q[k] - c[k]).powi(2)).sum();
                            density += (-d2 * inv).exp();
                            n += 1;
                        }
                    }
                }
                if n == 0 {
                    return 0.0;
                }
                let local_cost = -(density / n as f32).max(f32::MIN_POSITIVE).ln();
                (background.cost(c) - local_cost).max(0.0)
            })
            .collect()
    }

    /// `last`'s labels (fractions, working grid) carried onto `next`'s grid and re-cut.
    fn step(
        &self,
        next: &Small,
        next_grey: &Grey,
        last_grey: &Grey,
        last: &[f32],
        (object, background): (&ColourModel, &ColourModel),
    ) -> Vec<f32> {
        let (w, h) = (next.width, next.height);
        let (u, v) = flow(next_grey, last_grey, &self.flow);
        let warped: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                sample(last, w, h, x + u[i], y + v[i])
            })
            .collect();
        let inside: Vec<bool> = warped.iter().map(|&v| v >= 0.5).collect();
        if !inside.iter().any(|&v| v) {
            return vec![0.0; w * h];
        }
        let outside: Vec<bool> = inside.iter().map(|&v| !v).collect();
        let d_out = distance_inside(&outside, w, h);
        let band = self.band_cells as u32;
        // Cut only the box round the band: the rest is background.
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        for i in (0..w * h).filter(|&i| d_out[i] <= band) {
            let (x, y) = (i % w, i / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
        }
        let (cw, ch) = (x1 - x0, y1 - y0);
        let at = |k: usize| (y0 + k / cw) * w + x0 + k % cw;
        let crop = Small {
            width: cw,
            height: ch,
            factor: next.factor,
            rgb: (0..cw * ch).map(|k| next.rgb[at(k)]).collect(),
        };
        let hard: Vec<i8> = (0..cw * ch)
            .map(|k| if d_out[at(k)] > band { -1 } else { 0 })
            .collect();
        // The local background's better account of a colour lowers the cell's object log-odds:
        // the same as taking the likelier of the two background models (hard cells ignore it).
        let local = self.local_background(next, &d_out, background, (0..cw * ch).map(at));
        let prior: Vec<f32> = (0..cw * ch)
            .map(|k| self.prior_nats * (2.0 * warped[at(k)] - 1.0) - local[k])
            .collect();
        let labels = cut(&Energy {
            small: &crop,
            object,
            background,
            prior: &prior,
            hard: &hard,
            smoothness: self.smoothness,
        });
        // Keep the regions the warped mask overlaps: stray bits of object colour in the band go.
        let (id, count) = regions(&labels, cw, ch);
        let mut keep = vec![false; count as usize + 1];
        for k in 0..cw * ch {
            if inside[at(k)] {
                keep[id[k] as usize] = true;
            }
        }
        keep[0] = false;
        let mut out = vec![0.0; w * h];
        for k in 0..cw * ch {
            if keep[id[k] as usize] {
                out[at(k)] = 1.0;
            }
        }
        out
    }
}

impl Tracker for FlowTracker {
    fn propagate(
        &mut self,
        frames: &[Rgb<'_>],
        seed: usize,
        mask: &Mask,
    ) -> Result<Vec<Mask>, LabelError> {
        let (fw, fh) = check_propagate(frames, seed, mask)?;
        let factor = factor_for(fw, fh, self.max_pixels);
        let small: Vec<Small> = frames.iter().map(|f| shrink(*f, factor)).collect();
        let grey: Vec<Grey> = small
            .iter()
            .map(|s| Grey::from_rgb(s.width, s.height, &s.rgb))
            .collect();
        let seed_labels = shrink_mask(mask, &small[seed]);
        let (object, background) = models(&small[seed], &seed_labels);
        let mut out: Vec<Option<Mask>> = vec![None; frames.len()];
        out[seed] = Some(mask.clone());
        let order = [
            (seed + 1..frames.len()).collect::<Vec<_>>(),
            (0..seed).rev().collect(),
        ];
        for (direction, targets) in order.iter().enumerate() {
            let mut last = seed_labels.clone();
            for &t in targets {
                let from = if direction == 0 { t - 1 } else { t + 1 };
                last = self.step(
                    &small[t],
                    &grey[t],
                    &grey[from],
                    &last,
                    (&object, &background),
                );
                let labels: Vec<u8> = last.iter().map(|&v| u8::from(v >= 0.5)).collect();
                out[t] = Some(grow_mask(&labels, &small[t], fw, fh));
            }
        }
        Ok(out.into_iter().flatten().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::label::iou;

    #[test]
    fn a_mismatched_seed_is_an_error_naming_it() {
        let data = vec![0u8; 8 * 8 * 3];
        let f = Rgb {
            width: 8,
            height: 8,
            data: &data,
        };
        let mask = Mask {
            width: 8,
            height: 8,
            data: vec![0; 64],
        };
        let mut t = FlowTracker::default();
        let e = t.propagate(&[f, f], 2, &mask).unwrap_err().to_string();
        assert!(e.contains("seed frame 2"), "{e}");
        let bad = Mask {
            width: 4,
            height: 8,
            data: vec![0; 32],
        };
        let e = t.propagate(&[f, f], 0, &bad).unwrap_err().to_string();
        assert!(e.contains("seed mask is 4x8"), "{e}");
    }

    #[test]
    fn a_box_coloured_finger_that_comes_to_touch_the_box_is_left_out() {
        // A dark box on a textured table; a bar of nearly its colour comes down onto it.
        let (w, h) = (96, 64);
        let (dark, finger) = ([30, 30, 35], [26, 26, 30]);
        let frames: Vec<Vec<u8>> = (0..10)
            .map(|t| {
                (0..w * h)
                    .flat_map(|i| {
                        let (x, y) = (i % w, i / w);
                        if (30..54).contains(&x) && (24..44).contains(&y) {
                            dark
                        } else if (38..46).contains(&x) && y < (6 + 3 * t).min(24) {
                            finger
                        } else {
                            [150 + ((x / 4 + y / 4) % 2 * 30) as u8, 120, 90]
                        }
                    })
                    .collect()
            })
            .collect();
        let rgb: Vec<Rgb> = frames
            .iter()
            .map(|d| Rgb {
                width: w,
                height: h,
                data: d,
            })
            .collect();
        let truth = Mask {
            width: w,
            height: h,
            data: frames[0].chunks(3).map(|p| u8::from(p == dark)).collect(),
        };
        let masks = FlowTracker::default().propagate(&rgb, 0, &truth).unwrap();
        let score = iou(&masks[9], &truth).unwrap();
        assert!(score > 0.9, "IoU {score}");
    }

    #[test]
    fn backwards_from_a_middle_seed_follows_the_object_too() {
        // A blue disc moving diagonally over a checkerboard, 2.5 pixels a frame.
        let (w, h) = (128, 96);
        let centre = |t: usize| (30.0 + 2.5 * t as f32, 25.0 + 1.5 * t as f32);
        let frames: Vec<Vec<u8>> = (0..12)
            .map(|t| {
                let (cx, cy) = centre(t);
                (0..w * h)
                    .flat_map(|i| {
                        let (x, y) = ((i % w) as f32, (i / w) as f32);
                        if (x - cx).powi(2) + (y - cy).powi(2) < 144.0 {
                            [30, 40, 210]
                        } else {
                            let c = (((i % w) / 6 + (i / w) / 6) % 2 * 50) as u8;
                            [110 + c, 105 + c, 95]
                        }
                    })
                    .collect()
            })
            .collect();
        let rgb: Vec<Rgb> = frames
            .iter()
            .map(|d| Rgb {
                width: w,
                height: h,
                data: d,
            })
            .collect();
        let truth = |t: usize| Mask {
            width: w,
            height: h,
            data: frames[t]
                .chunks(3)
                .map(|p| u8::from(p == [30, 40, 210]))
                .collect(),
        };
        let masks = FlowTracker::default()
            .propagate(&rgb, 6, &truth(6))
            .unwrap();
        assert_eq!(masks.len(), 12);
        assert_eq!(masks[6], truth(6));
        for t in [0, 3, 9, 11] {
            let score = iou(&masks[t], &truth(t)).unwrap();
            assert!(score > 0.85, "frame {t}: IoU {score}");
        }
    }
}
