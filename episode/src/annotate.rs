//! The predicted flow as `foxglove.ImageAnnotations` over the agent view: the outline of each
//! future mask, coloured from green (the next step) to red (the last), scaled from the mask's
//! size to the camera frame's (the predictor resizes the whole frame, no crop).
//!
//! Foxglove's Image panel draws annotation topics over its image topic, so `/flow/annotations`
//! shows on `/frames/agent` whatever that camera's encoding; a second image cannot be layered.

use std::borrow::Cow;

use foxglove::messages::{Color, ImageAnnotations, Point2, PointsAnnotation, Timestamp};

use super::proto;

/// At most this many of the h_f masks are outlined (evenly spread, always the first and last).
pub const MAX_MASKS: usize = 8;
/// At most this many outline segments per mask (a noisy mask of untrained weights is thinned
/// evenly), so a message stays below ~100 KB.
pub const MAX_SEGMENTS: usize = 256;

/// The schema record of `foxglove.ImageAnnotations`: (name, encoding, descriptor bytes).
pub fn schema() -> (String, String, Cow<'static, [u8]>) {
    proto::schema_of::<ImageAnnotations>()
}

/// One flow message to outline.
#[derive(Debug, Clone, Copy)]
pub struct Flow<'a> {
    /// Observation time, ns since the Unix epoch.
    pub stamp_unix_ns: u64,
    /// Future masks.
    pub h_f: u32,
    /// Mask width, px.
    pub width: u32,
    /// Mask height, px.
    pub height: u32,
    /// The h_f masks one after another; a pixel is set when its value is at least `threshold`.
    pub masks: &'a [u8],
    /// 1 for binary masks, 128 for probabilities scaled to 0..=255.
    pub threshold: u8,
    /// The frame the outlines are drawn on, px.
    pub frame: (u32, u32),
}

/// The masks outlined: evenly spread over 0..h_f, first and last included.
fn picked(h_f: usize) -> Vec<usize> {
    if h_f <= MAX_MASKS {
        return (0..h_f).collect();
    }
    let mut v: Vec<usize> = (0..MAX_MASKS)
        .map(|i| i * (h_f - 1) / (MAX_MASKS - 1))
        .collect();
    v.dedup();
    v
}

/// Replaces `out` with the annotations of `flow`.
pub fn encode(out: &mut Vec<u8>, flow: &Flow<'_>) {
    use foxglove::Encode;
    let (w, h) = (flow.width as usize, flow.height as usize);
    let n = w * h;
    let sx = f64::from(flow.frame.0) / flow.width.max(1) as f64;
    let sy = f64::from(flow.frame.1) / flow.height.max(1) as f64;
    let stamp = Timestamp::new(
        (flow.stamp_unix_ns / 1_000_000_000) as u32,
        (flow.stamp_unix_ns % 1_000_000_000) as u32,
    );
    let h_f = (flow.h_f as usize).min(flow.masks.len() / n.max(1));
    let mut annotations = ImageAnnotations {
        timestamp: Some(stamp),
        ..Default::default()
    };
    for k in picked(h_f) {
        let mask = &flow.masks[k * n..(k + 1) * n];
        let on = |x: isize, y: isize| {
            x >= 0
                && y >= 0
                && (x as usize) < w
                && (y as usize) < h
                && mask[y as usize * w + x as usize] >= flow.threshold
        };
        // Every edge between a set pixel and an unset one (or the border), as a segment.
        let mut segments: Vec<[(f64, f64); 2]> = Vec::new();
        for y in 0..h as isize {
            for x in 0..w as isize {
                if !on(x, y) {
                    continue;
                }
                let (x0, y0, x1, y1) = (x as f64, y as f64, x as f64 + 1.0, y as f64 + 1.0);
                if !on(x, y - 1) {
                    segments.push([(x0, y0), (x1, y0)]);
                }
                if !on(x, y + 1) {
                    segments.push([(x0, y1), (x1, y1)]);
                }
                if !on(x - 1, y) {
                    segments.push([(x0, y0), (x0, y1)]);
                }
                if !on(x + 1, y) {
                    segments.push([(x1, y0), (x1, y1)]);
                }
            }
        }
        if segments.is_empty() {
            continue;
        }
        let stride = segments.len().div_ceil(MAX_SEGMENTS);
        let points = segments
            .iter()
            .step_by(stride)
            .flatten()
            .map(|&(x, y)| Point2 {
                x: x * sx,
                y: y * sy,
            })
            .collect();
        let t = if h_f > 1 {
            k as f64 / (h_f - 1) as f64
        } else {
            0.0
        };
        annotations.points.push(PointsAnnotation {
            timestamp: Some(stamp),
            r#type: foxglove::messages::points_annotation::Type::LineList as i32,
            points,
            outline_color: Some(Color {
                r: t,
                g: 1.0 - t,
                b: 0.2,
                a: 0.9,
            }),
            thickness: 2.0,
            ..Default::default()
        });
    }
    out.clear();
    // Encoding into a Vec cannot run out of space.
    let _ = annotations.encode(out);
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn a_square_mask_is_outlined_at_the_frame_scale() {
        // Two 4x4 masks: a 2x2 square, then nothing.
        let mut masks = vec![0u8; 32];
        for (x, y) in [(1, 1), (2, 1), (1, 2), (2, 2)] {
            masks[y * 4 + x] = 1;
        }
        let flow = Flow {
            stamp_unix_ns: 1_765_000_000_000_000_000,
            h_f: 2,
            width: 4,
            height: 4,
            masks: &masks,
            threshold: 1,
            frame: (40, 80),
        };
        let mut buf = Vec::new();
        encode(&mut buf, &flow);
        let m = ImageAnnotations::decode(buf.as_slice()).unwrap();
        assert_eq!(m.points.len(), 1, "the empty mask draws nothing");
        let p = &m.points[0];
        assert_eq!(p.points.len(), 8 * 2, "a 2x2 square has 8 unit edges");
        let xs: Vec<f64> = p.points.iter().map(|q| q.x).collect();
        let ys: Vec<f64> = p.points.iter().map(|q| q.y).collect();
        let span = |v: &[f64]| {
            (
                v.iter().cloned().fold(f64::MAX, f64::min),
                v.iter().cloned().fold(f64::MIN, f64::max),
            )
        };
        assert_eq!((span(&xs), span(&ys)), ((10.0, 30.0), (20.0, 60.0)));
        assert_eq!(schema().0, "foxglove.ImageAnnotations");
    }

    #[test]
    fn many_masks_and_noise_stay_bounded() {
        assert_eq!(picked(16), [0, 2, 4, 6, 8, 10, 12, 15]);
        let masks: Vec<u8> = (0..16 * 64 * 64)
            .map(|i| ((i * 7919) % 3 == 0) as u8)
            .collect();
        let flow = Flow {
            stamp_unix_ns: 0,
            h_f: 16,
            width: 64,
            height: 64,
            masks: &masks,
            threshold: 1,
            frame: (640, 480),
        };
        let mut buf = Vec::new();
        encode(&mut buf, &flow);
        assert!(buf.len() < 100_000, "{} bytes", buf.len());
    }
}
