//! Camera frames to model input: checked against the contract and the configured camera, resized
//! with SIMD (fast_image_resize, bilinear) and normalised with ImageNet's mean and std (what
//! DINOv2 was trained with) into planar f32, channels first.

use fast_image_resize::images::{Image, ImageRef};
use fast_image_resize::{FilterType, PixelType, ResizeAlg, ResizeOptions, Resizer};
use flowrt_runtime::msg::{CONTRACT_VERSION, FrameHeader, PixelFormat};

/// ImageNet RGB mean, on a 0..1 scale.
pub const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet RGB standard deviation.
pub const STD: [f32; 3] = [0.229, 0.224, 0.225];

/// Why a frame cannot be used; the frame is skipped and counted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error(
        "frame written with contract version {found}, this service speaks {CONTRACT_VERSION}: rebuild the camera from the same flowrt version"
    )]
    Contract { found: u32 },
    #[error("frame format code {found} is not RGB8: point the camera's RGB stream at this topic")]
    Format { found: u32 },
    #[error(
        "frame is {found_w}x{found_h} but [cameras.{camera}] says {want_w}x{want_h}: fix the camera or the config"
    )]
    Size {
        camera: &'static str,
        found_w: u32,
        found_h: u32,
        want_w: u32,
        want_h: u32,
    },
    #[error(
        "frame payload holds {found} bytes, its header describes {needed} (stride {stride} < {min_stride} or rows missing)"
    )]
    Truncated {
        found: usize,
        needed: usize,
        stride: u32,
        min_stride: usize,
    },
    #[error("cannot resize the frame: {0}")]
    Resize(String),
}

/// Resizes and normalises frames of one camera to one model input size.
pub struct Preprocessor {
    camera: &'static str,
    expected_wh: (u32, u32),
    out_hw: (usize, usize),
    resizer: Resizer,
    options: ResizeOptions,
    resized: Image<'static>,
    /// Rows of a frame whose stride has padding, packed (only such frames are copied).
    packed: Vec<u8>,
}

impl Preprocessor {
    /// Frames of `expected_wh` from `[cameras.CAMERA]` to model input `out_hw` (height, width).
    pub fn new(camera: &'static str, expected_wh: (u32, u32), out_hw: (usize, usize)) -> Self {
        Self {
            camera,
            expected_wh,
            out_hw,
            resizer: Resizer::new(),
            options: ResizeOptions::new().resize_alg(ResizeAlg::Convolution(FilterType::Bilinear)),
            resized: Image::new(out_hw.1 as u32, out_hw.0 as u32, PixelType::U8x3),
            packed: Vec::new(),
        }
    }

    /// Floats one frame contributes: 3 · height · width.
    pub fn frame_len(&self) -> usize {
        3 * self.out_hw.0 * self.out_hw.1
    }

    /// A grey frame of the configured camera size, for the warm-up inference.
    pub fn grey_frame(&self) -> (FrameHeader, Vec<u8>) {
        let (width, height) = self.expected_wh;
        let header = FrameHeader {
            width,
            height,
            stride_bytes: 3 * width,
            ..Default::default()
        };
        (header, vec![128; header.payload_len()])
    }

    /// Whether `header` and a payload of `payload_len` bytes make a usable frame.
    pub fn check(&self, header: &FrameHeader, payload_len: usize) -> Result<(), FrameError> {
        if header.contract != CONTRACT_VERSION {
            return Err(FrameError::Contract {
                found: header.contract,
            });
        }
        if header.format != PixelFormat::Rgb8.code() {
            return Err(FrameError::Format {
                found: header.format,
            });
        }
        if (header.width, header.height) != self.expected_wh {
            return Err(FrameError::Size {
                camera: self.camera,
                found_w: header.width,
                found_h: header.height,
                want_w: self.expected_wh.0,
                want_h: self.expected_wh.1,
            });
        }
        let min_stride = 3 * header.width as usize;
        let needed = header.payload_len();
        if (header.stride_bytes as usize) < min_stride || payload_len < needed {
            return Err(FrameError::Truncated {
                found: payload_len,
                needed,
                stride: header.stride_bytes,
                min_stride,
            });
        }
        Ok(())
    }

    /// Appends the frame, resized and normalised, to `out` as (3, H, W).
    pub fn push_normalised(
        &mut self,
        header: &FrameHeader,
        payload: &[u8],
        out: &mut Vec<f32>,
    ) -> Result<(), FrameError> {
        self.check(header, payload.len())?;
        let (w, h) = (header.width, header.height);
        let row = 3 * w as usize;
        let pixels = if header.stride_bytes as usize == row {
            &payload[..row * h as usize]
        } else {
            self.packed.clear();
            for r in payload
                .chunks(header.stride_bytes as usize)
                .take(h as usize)
            {
                self.packed.extend_from_slice(&r[..row]);
            }
            &self.packed[..]
        };
        let src = ImageRef::new(w, h, pixels, PixelType::U8x3)
            .map_err(|e| FrameError::Resize(e.to_string()))?;
        self.resizer
            .resize(&src, &mut self.resized, &self.options)
            .map_err(|e| FrameError::Resize(e.to_string()))?;
        let rgb = self.resized.buffer();
        for c in 0..3 {
            let (scale, offset) = (1.0 / (255.0 * STD[c]), MEAN[c] / STD[c]);
            out.extend(
                rgb[c..]
                    .iter()
                    .step_by(3)
                    .map(|&v| f32::from(v) * scale - offset),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(w: u32, h: u32, stride: u32) -> FrameHeader {
        FrameHeader {
            width: w,
            height: h,
            stride_bytes: stride,
            ..Default::default()
        }
    }

    #[test]
    fn a_uniform_frame_normalises_to_the_imagenet_offsets() {
        let mut p = Preprocessor::new("agent", (8, 6), (4, 4));
        let frame = vec![255u8; 8 * 6 * 3];
        let mut out = Vec::new();
        p.push_normalised(&header(8, 6, 24), &frame, &mut out)
            .unwrap();
        assert_eq!(out.len(), p.frame_len());
        for c in 0..3 {
            let want = (1.0 - MEAN[c]) / STD[c];
            assert!(
                out[c * 16..(c + 1) * 16]
                    .iter()
                    .all(|v| (v - want).abs() < 1e-5)
            );
        }
    }

    #[test]
    fn padded_rows_are_packed_before_resizing() {
        let mut p = Preprocessor::new("hand", (2, 2), (2, 2));
        // Two RGB pixels per row then 2 bytes of padding (stride 8); red then blue.
        let frame = [255, 0, 0, 0, 0, 255, 9, 9, 255, 0, 0, 0, 0, 255, 9, 9];
        let mut out = Vec::new();
        p.push_normalised(&header(2, 2, 8), &frame, &mut out)
            .unwrap();
        let red = (1.0 - MEAN[0]) / STD[0];
        assert!((out[0] - red).abs() < 1e-5 && (out[2] - red).abs() < 1e-5);
        assert!((out[1] + MEAN[0] / STD[0]).abs() < 1e-5);
    }

    #[test]
    fn bad_frames_are_named_not_resized() {
        let p = Preprocessor::new("agent", (8, 6), (4, 4));
        let e = p.check(&header(4, 6, 12), 72).unwrap_err();
        assert!(e.to_string().contains("[cameras.agent] says 8x6"), "{e}");
        assert!(matches!(
            p.check(&header(8, 6, 24), 100),
            Err(FrameError::Truncated { .. })
        ));
        let label = FrameHeader {
            format: PixelFormat::Label8.code(),
            ..header(8, 6, 8)
        };
        assert!(matches!(
            p.check(&label, 48),
            Err(FrameError::Format { found: 1 })
        ));
        let old = FrameHeader {
            contract: 0,
            ..header(8, 6, 24)
        };
        assert!(matches!(
            p.check(&old, 144),
            Err(FrameError::Contract { found: 0 })
        ));
    }
}
