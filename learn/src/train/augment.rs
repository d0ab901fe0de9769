//! The predictor's augmentations (the paper's): brightness, contrast and saturation jitter, and a
//! random translation applied to the frames and the flow masks alike, so the flow still lies on
//! the objects it belongs to. One draw per sample, shared by its h_o frames.
//!
//! Frames are ImageNet-normalised planar (3, H, W) as deployment's preprocessing gives them; the
//! jitter works on the 0..1 colours underneath and writes normalised values back.

use rand::Rng;

use flowrt_infer::preprocess::{MEAN, STD};

/// Jitter ranges: each factor is drawn from `1 ± strength`; the shift in mask pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Augment {
    pub brightness: f32,
    pub contrast: f32,
    pub saturation: f32,
    /// Largest translation, as a fraction of the side.
    pub max_shift: f32,
}

impl Default for Augment {
    /// torchvision ColorJitter(0.3, 0.3, 0.3) and shifts up to 1/12 of the side.
    fn default() -> Self {
        Self {
            brightness: 0.3,
            contrast: 0.3,
            saturation: 0.3,
            max_shift: 1.0 / 12.0,
        }
    }
}

/// One draw of the augmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Draw {
    brightness: f32,
    contrast: f32,
    saturation: f32,
    /// Shift (down, right) as a fraction of the side.
    shift: (f32, f32),
}

impl Augment {
    pub fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> Draw {
        let mut factor = |s: f32| 1.0 + rng.random_range(-s..=s);
        let (brightness, contrast, saturation) = (
            factor(self.brightness),
            factor(self.contrast),
            factor(self.saturation),
        );
        let m = self.max_shift;
        Draw {
            brightness,
            contrast,
            saturation,
            shift: (rng.random_range(-m..=m), rng.random_range(-m..=m)),
        }
    }
}

impl Draw {
    /// Jitters and shifts frames (n, 3, h, w) in place; the border a shift uncovers repeats the edge.
    pub fn frames(&self, frames: &mut [f32], (h, w): (usize, usize)) {
        let plane = h * w;
        let mut rgb = vec![0f32; 3 * plane];
        for frame in frames.chunks_exact_mut(3 * plane) {
            for c in 0..3 {
                for (o, v) in rgb[c * plane..(c + 1) * plane]
                    .iter_mut()
                    .zip(&frame[c * plane..(c + 1) * plane])
                {
                    *o = (v * STD[c] + MEAN[c]) * self.brightness;
                }
            }
            let grey = |rgb: &[f32], i: usize| {
                0.299 * rgb[i] + 0.587 * rgb[plane + i] + 0.114 * rgb[2 * plane + i]
            };
            let mean = (0..plane).map(|i| grey(&rgb, i)).sum::<f32>() / plane as f32;
            for i in 0..plane {
                let g = grey(&rgb, i);
                for c in 0..3 {
                    let v = &mut rgb[c * plane + i];
                    let contrasted = (*v - mean) * self.contrast + mean;
                    let g = (g - mean) * self.contrast + mean;
                    *v = g + (contrasted - g) * self.saturation;
                }
            }
            for c in 0..3 {
                for (o, v) in frame[c * plane..(c + 1) * plane]
                    .iter_mut()
                    .zip(&rgb[c * plane..(c + 1) * plane])
                {
                    *o = (v.clamp(0.0, 1.0) - MEAN[c]) / STD[c];
                }
            }
            for ch in frame.chunks_exact_mut(plane) {
                self.shift_plane(ch, (h, w), None);
            }
        }
    }

    /// Shifts masks (n, h, w) in place by the same fraction as the frames; uncovered pixels are 0.
    pub fn masks(&self, masks: &mut [f32], (h, w): (usize, usize)) {
        for m in masks.chunks_exact_mut(h * w) {
            self.shift_plane(m, (h, w), Some(0.0));
        }
    }

    /// Moves a plane by the draw's shift, in whole pixels of this plane's size.
    fn shift_plane(&self, plane: &mut [f32], (h, w): (usize, usize), fill: Option<f32>) {
        let (dy, dx) = (
            (self.shift.0 * h as f32).round() as isize,
            (self.shift.1 * w as f32).round() as isize,
        );
        if dy == 0 && dx == 0 {
            return;
        }
        let src = plane.to_vec();
        let clamp = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
        for y in 0..h {
            for x in 0..w {
                let (sy, sx) = (y as isize - dy, x as isize - dx);
                let inside = sy >= 0 && sy < h as isize && sx >= 0 && sx < w as isize;
                plane[y * w + x] = match fill {
                    Some(f) if !inside => f,
                    _ => src[clamp(sy, h) * w + clamp(sx, w)],
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draw(shift: (f32, f32)) -> Draw {
        Draw {
            brightness: 1.0,
            contrast: 1.0,
            saturation: 1.0,
            shift,
        }
    }

    #[test]
    fn frames_and_masks_move_by_the_same_fraction() {
        // A 4x4 frame with one bright pixel at (1, 1); its 2x2 mask marks (0, 0).
        let (h, w) = (4, 4);
        let mut frame = vec![0f32; 3 * h * w];
        for c in 0..3 {
            frame[c * h * w + w + 1] = 1.0;
        }
        let mut mask = vec![1.0, 0.0, 0.0, 0.0];
        let d = draw((0.5, 0.5));
        d.frames(&mut frame, (h, w));
        d.masks(&mut mask, (2, 2));
        let bright = (0..h * w)
            .max_by(|&a, &b| frame[a].total_cmp(&frame[b]))
            .unwrap();
        assert_eq!(bright, 3 * w + 3, "the pixel moved by half the side");
        assert_eq!(mask, vec![0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn neutral_jitter_keeps_colours_and_brightness_scales_them() {
        let (h, w) = (2, 2);
        let raw: Vec<f32> = (0..12)
            .map(|i| (i as f32 / 12.0 - MEAN[i / 4]) / STD[i / 4])
            .collect();
        let mut same = raw.clone();
        draw((0.0, 0.0)).frames(&mut same, (h, w));
        assert!(same.iter().zip(&raw).all(|(a, b)| (a - b).abs() < 1e-5));
        let mut darker = raw.clone();
        Draw {
            brightness: 0.5,
            ..draw((0.0, 0.0))
        }
        .frames(&mut darker, (h, w));
        let colour = |v: &[f32], i: usize| v[i] * STD[i / 4] + MEAN[i / 4];
        assert!((colour(&darker, 5) - 0.5 * colour(&raw, 5)).abs() < 1e-5);
    }
}
