//! H.264 video: packed RGB8 frames to Annex-B access units and back, on Cisco's OpenH264 (built
//! from the source bundled in the `openh264` crate, so a build needs only a C++ compiler).
//!
//! Every keyframe is an IDR that carries SPS and PPS in-band, so each decodes on its own, as
//! `foxglove.CompressedVideo` requires. Colours are BT.601 limited range (OpenH264's own
//! conversion), signalled in the SPS's VUI so ffmpeg and PyAV convert back the same way.
//!
//! ```
//! use flowrt_episode::h264::{Decoder, Encoder};
//!
//! let (w, h) = (32, 16);
//! let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
//! let mut enc = Encoder::new(w, h, 30.0, 500_000)?;
//! let mut au = Vec::new();
//! assert!(enc.encode(&rgb, false, &mut au)?, "the first frame is a keyframe");
//! let frame = Decoder::new()?.decode(&au)?.expect("an IDR decodes on its own");
//! assert_eq!((frame.width, frame.height, frame.data.len()), (w, h, rgb.len()));
//! # Ok::<(), flowrt_episode::h264::VideoError>(())
//! ```

use openh264::OpenH264API;
use openh264::decoder::{DecodedYUV, Decoder as RawDecoder, DecoderConfig, Flush};
use openh264::encoder::{
    BitRate, Complexity, Encoder as RawEncoder, EncoderConfig, FrameRate, FrameType,
    IntraFramePeriod, RateControlMode, UsageType, VuiConfig,
};
use openh264::formats::{RgbSliceU8, YUVBuffer, YUVSource};

/// The largest frame OpenH264 encodes (level 5.2), px; either orientation.
const MAX_LONG_SIDE_PX: u32 = 3840;
const MAX_SHORT_SIDE_PX: u32 = 2160;

/// What went wrong, named with the thing and the fix.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// The frame size is not one H.264 in yuv420 can hold.
    #[error(
        "video size {width}x{height} px: {reason} (crop or pad the camera image to an even size of at most 3840x2160)"
    )]
    Size {
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// Why it is refused.
        reason: &'static str,
    },
    /// A setting out of range.
    #[error("video encoder setting {name} = {value}: {fix}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value, as given.
        value: String,
        /// What would be accepted.
        fix: &'static str,
    },
    /// The RGB buffer does not hold one frame of the encoder's size.
    #[error(
        "RGB frame of {got} bytes for a {width}x{height} encoder: expected width*height*3 = {expected} bytes of packed RGB8"
    )]
    FrameLength {
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// OpenH264 refused to encode.
    #[error("H.264 encoder (OpenH264): {0}")]
    Encode(String),
    /// OpenH264 could not decode the access unit: corrupt, truncated, or a profile it lacks.
    #[error(
        "H.264 decoder (OpenH264): {0} (the stream is corrupt or truncated, or starts without a keyframe; decoding must start at an IDR that carries SPS/PPS)"
    )]
    Decode(String),
}

/// One decoded picture.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RgbFrame {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Packed RGB8, row-major, `width * height * 3` bytes.
    pub data: Vec<u8>,
}

/// An H.264 encoder of fixed size: RGB8 in, Annex-B access units out.
pub struct Encoder {
    raw: RawEncoder,
    yuv: YUVBuffer,
    width: u32,
    height: u32,
    gop: u32,
    /// Frames since the last IDR (0 = the next frame must be one).
    since_keyframe: u32,
}

impl Encoder {
    /// An encoder for `width` x `height` px frames (both even, for yuv420) at `fps` frames per
    /// second and at most about `bitrate_bps` bits per second (a ceiling: OpenH264's rate control
    /// raises the quantizer to hold it, but easy content comes out below it), with a keyframe at
    /// least every second ([`Encoder::set_gop`] changes that). No frame is ever skipped.
    pub fn new(width: u32, height: u32, fps: f64, bitrate_bps: u32) -> Result<Self, VideoError> {
        check_size(width, height)?;
        if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
            return Err(VideoError::Setting {
                name: "fps",
                value: fps.to_string(),
                fix: "give a frame rate in (0, 1000] frames per second",
            });
        }
        if bitrate_bps < 1000 {
            return Err(VideoError::Setting {
                name: "bitrate_bps",
                value: bitrate_bps.to_string(),
                fix: "give at least 1000 bit/s (typically 1-8 Mbit/s for 640x480 at 30 fps)",
            });
        }
        let config = EncoderConfig::new()
            .bitrate(BitRate::from_bps(bitrate_bps))
            .max_frame_rate(FrameRate::from_hz(fps as f32))
            .rate_control_mode(RateControlMode::Bitrate)
            // Every pushed frame must come out: a skipped frame would break frame counts and timestamps.
            .skip_frames(false)
            .usage_type(UsageType::CameraVideoRealTime)
            .complexity(Complexity::Medium)
            // Keyframes are placed by `encode` (it counts frames), not by OpenH264's period.
            .intra_frame_period(IntraFramePeriod::from_num_frames(0))
            .num_threads(1)
            .vui(VuiConfig::bt601());
        let raw = RawEncoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| VideoError::Encode(e.to_string()))?;
        Ok(Self {
            raw,
            yuv: YUVBuffer::new(width as usize, height as usize),
            width,
            height,
            gop: (fps.round() as u32).max(1),
            since_keyframe: 0,
        })
    }

    /// Sets the longest run of frames between keyframes: a keyframe at least every `frames`
    /// frames (1 = every frame a keyframe).
    pub fn set_gop(&mut self, frames: u32) -> Result<(), VideoError> {
        if frames == 0 {
            return Err(VideoError::Setting {
                name: "gop",
                value: "0".into(),
                fix: "give at least 1 frame between keyframes",
            });
        }
        self.gop = frames;
        Ok(())
    }

    /// The longest run of frames between keyframes.
    pub fn gop(&self) -> u32 {
        self.gop
    }

    /// Frame width, px.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Frame height, px.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Encodes one packed RGB8 frame (`width * height * 3` bytes) into Annex-B NAL units (with
    /// start codes) in `out`, which is cleared first; returns whether it is a keyframe (an IDR,
    /// with SPS and PPS before it). `force_keyframe` makes it one.
    pub fn encode(
        &mut self,
        rgb: &[u8],
        force_keyframe: bool,
        out: &mut Vec<u8>,
    ) -> Result<bool, VideoError> {
        out.clear();
        let expected = self.width as usize * self.height as usize * 3;
        if rgb.len() != expected {
            return Err(VideoError::FrameLength {
                width: self.width,
                height: self.height,
                expected,
                got: rgb.len(),
            });
        }
        self.yuv.read_rgb8(RgbSliceU8::new(
            rgb,
            (self.width as usize, self.height as usize),
        ));
        if force_keyframe || self.since_keyframe == 0 || self.since_keyframe >= self.gop {
            self.raw.force_intra_frame();
        }
        let stream = self
            .raw
            .encode(&self.yuv)
            .map_err(|e| VideoError::Encode(e.to_string()))?;
        let frame_type = stream.frame_type();
        stream.write_vec(out);
        let keyframe = frame_type == FrameType::IDR;
        if frame_type == FrameType::Skip || out.is_empty() {
            return Err(VideoError::Encode(
                "OpenH264 skipped the frame although frame skipping is off".into(),
            ));
        }
        self.since_keyframe = if keyframe { 1 } else { self.since_keyframe + 1 };
        Ok(keyframe)
    }
}

/// An H.264 decoder: Annex-B access units in, RGB8 frames out.
pub struct Decoder {
    raw: RawDecoder,
}

impl Decoder {
    /// A decoder; the stream's first access unit must be a keyframe with SPS and PPS.
    pub fn new() -> Result<Self, VideoError> {
        let config = DecoderConfig::new().flush_after_decode(Flush::NoFlush);
        let raw = RawDecoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| VideoError::Decode(e.to_string()))?;
        Ok(Self { raw })
    }

    /// Decodes one access unit (Annex B); returns the frame as packed RGB8 when one is complete.
    pub fn decode(&mut self, annexb: &[u8]) -> Result<Option<RgbFrame>, VideoError> {
        let mut frame = RgbFrame::default();
        Ok(self.decode_into(annexb, &mut frame)?.then_some(frame))
    }

    /// [`Decoder::decode`] into a frame whose buffer is reused; returns whether `frame` now
    /// holds a new picture (otherwise it is left as it was).
    pub fn decode_into(&mut self, annexb: &[u8], frame: &mut RgbFrame) -> Result<bool, VideoError> {
        let decoded = self
            .raw
            .decode(annexb)
            .map_err(|e| VideoError::Decode(e.to_string()))?;
        Ok(match decoded {
            Some(yuv) => {
                write_rgb(&yuv, frame);
                true
            }
            None => false,
        })
    }

    /// The pictures still held by the decoder once the stream has ended, in presentation order
    /// (a stream with B-frames keeps some back).
    pub fn flush(&mut self) -> Result<Vec<RgbFrame>, VideoError> {
        let frames = self
            .raw
            .flush_remaining()
            .map_err(|e| VideoError::Decode(e.to_string()))?;
        Ok(frames
            .iter()
            .map(|yuv| {
                let mut frame = RgbFrame::default();
                write_rgb(yuv, &mut frame);
                frame
            })
            .collect())
    }
}

fn write_rgb(yuv: &DecodedYUV<'_>, frame: &mut RgbFrame) {
    let (w, h) = yuv.dimensions();
    frame.width = w as u32;
    frame.height = h as u32;
    frame.data.resize(w * h * 3, 0);
    yuv.write_rgb8(&mut frame.data);
}

fn check_size(width: u32, height: u32) -> Result<(), VideoError> {
    let reason = if width == 0 || height == 0 {
        "a side is zero"
    } else if !width.is_multiple_of(2) || !height.is_multiple_of(2) {
        "width and height must be even for yuv420"
    } else if width.max(height) > MAX_LONG_SIDE_PX || width.min(height) > MAX_SHORT_SIDE_PX {
        "larger than OpenH264's 3840x2160 (level 5.2)"
    } else {
        return Ok(());
    };
    Err(VideoError::Size {
        width,
        height,
        reason,
    })
}

/// The NAL units of an Annex-B stream, without their start codes (3 or 4 bytes).
pub fn nal_units(annexb: &[u8]) -> impl Iterator<Item = &[u8]> {
    let mut rest = match find_start_code(annexb) {
        Some((at, len)) => &annexb[at + len..],
        None => &annexb[annexb.len()..],
    };
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        let (nal, next) = match find_start_code(rest) {
            Some((at, len)) => (&rest[..at], &rest[at + len..]),
            None => (rest, &rest[rest.len()..]),
        };
        rest = next;
        Some(nal)
    })
}

/// The first start code in `b`: (offset, length 3 or 4).
fn find_start_code(b: &[u8]) -> Option<(usize, usize)> {
    let i = b.windows(3).position(|w| w == [0, 0, 1])?;
    Some(if i > 0 && b[i - 1] == 0 {
        (i - 1, 4)
    } else {
        (i, 3)
    })
}

/// The NAL unit type (the low five bits of its first byte): 5 IDR slice, 1 other slice, 7 SPS, 8 PPS.
pub fn nal_type(nal: &[u8]) -> u8 {
    nal.first().map_or(0, |b| b & 0x1f)
}

/// The peak signal-to-noise ratio of two 8-bit images of one size, dB (infinite when equal): how
/// the codec's loss is measured and reported.
pub fn psnr_db(a: &[u8], b: &[u8]) -> f64 {
    let n = a.len().min(b.len()).max(1);
    let se: f64 = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum();
    let mse = se / n as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A gradient with a square that moves 2 px right and 2 px down per frame (on the even
    /// grid, so yuv420's chroma subsampling alone does not cap the PSNR at its edges).
    fn scene(w: u32, h: u32, k: u32) -> Vec<u8> {
        let mut rgb = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                let inside =
                    (x.wrapping_sub(4 + 2 * k) % w) < 12 && (y.wrapping_sub(2 + 2 * k) % h) < 10;
                if inside {
                    rgb.extend_from_slice(&[200, 70, 60]);
                } else {
                    rgb.extend_from_slice(&[
                        (x * 255 / w) as u8,
                        (y * 255 / h) as u8,
                        ((x + y) * 127 / (w + h)) as u8 + 64,
                    ]);
                }
            }
        }
        rgb
    }

    #[test]
    fn round_trip_keeps_the_picture() {
        let (w, h) = (64, 48);
        let mut enc = Encoder::new(w, h, 30.0, 2_000_000).unwrap();
        let mut dec = Decoder::new().unwrap();
        let mut au = Vec::new();
        let mut frame = RgbFrame::default();
        let mut worst = f64::INFINITY;
        let mut mean = 0.0;
        for k in 0..30 {
            let rgb = scene(w, h, k);
            let key = enc.encode(&rgb, false, &mut au).unwrap();
            assert_eq!(
                key,
                k == 0,
                "frame {k}: only the first is a keyframe within 1 s at 30 fps"
            );
            assert!(
                dec.decode_into(&au, &mut frame).unwrap(),
                "frame {k} decodes at once"
            );
            assert_eq!((frame.width, frame.height), (w, h));
            let p = psnr_db(&rgb, &frame.data);
            worst = worst.min(p);
            mean += p / 30.0;
        }
        eprintln!("64x48 round trip: mean PSNR {mean:.1} dB, worst {worst:.1} dB");
        assert!(worst > 30.0, "worst PSNR {worst:.1} dB");
    }

    #[test]
    fn keyframes_carry_sps_pps_and_decode_alone() {
        let (w, h) = (64, 48);
        let mut enc = Encoder::new(w, h, 30.0, 1_000_000).unwrap();
        enc.set_gop(10).unwrap();
        let mut au = Vec::new();
        let mut keys = Vec::new();
        for k in 0..25 {
            let rgb = scene(w, h, k);
            let key = enc.encode(&rgb, k == 4, &mut au).unwrap();
            let types: Vec<u8> = nal_units(&au).map(nal_type).collect();
            assert_eq!(key, types.contains(&5), "frame {k}: {types:?}");
            if key {
                keys.push(k);
                assert!(
                    types.contains(&7) && types.contains(&8),
                    "frame {k}: {types:?}"
                );
                // A fresh decoder decodes a keyframe on its own.
                let frame = Decoder::new().unwrap().decode(&au).unwrap().unwrap();
                assert!(psnr_db(&rgb, &frame.data) > 30.0);
            }
        }
        // 0, the forced 4, then at least every 10 frames from the last one.
        assert_eq!(keys, [0, 4, 14, 24]);
    }

    #[test]
    fn bad_sizes_and_buffers_are_errors() {
        let e = Encoder::new(63, 48, 30.0, 1_000_000).err().unwrap();
        assert!(e.to_string().contains("even"), "{e}");
        assert!(Encoder::new(0, 48, 30.0, 1_000_000).is_err());
        assert!(Encoder::new(4000, 48, 30.0, 1_000_000).is_err());
        assert!(Encoder::new(64, 48, 0.0, 1_000_000).is_err());
        assert!(Encoder::new(64, 48, f64::NAN, 1_000_000).is_err());
        let mut enc = Encoder::new(64, 48, 30.0, 1_000_000).unwrap();
        assert!(enc.set_gop(0).is_err());
        let mut au = vec![1, 2, 3];
        for len in [0, 64 * 48 * 3 - 1, 64 * 48 * 3 + 3, 64 * 48] {
            let e = enc.encode(&vec![0; len], false, &mut au).err().unwrap();
            assert!(matches!(e, VideoError::FrameLength { .. }), "{e}");
            assert!(au.is_empty());
        }
        // Still usable afterwards, and the first good frame is the keyframe.
        assert!(enc.encode(&scene(64, 48, 0), false, &mut au).unwrap());
    }

    #[test]
    fn garbage_does_not_panic_the_decoder() {
        let (w, h) = (64, 48);
        let mut enc = Encoder::new(w, h, 30.0, 1_000_000).unwrap();
        let mut au = Vec::new();
        enc.encode(&scene(w, h, 0), false, &mut au).unwrap();
        let mut dec = Decoder::new().unwrap();
        assert!(matches!(dec.decode(&[]), Ok(None) | Err(_)));
        assert!(matches!(
            dec.decode(&[0, 0, 0, 1, 0x65, 0xff, 0x00, 0x12]),
            Ok(None) | Err(_)
        ));
        for cut in (0..au.len()).step_by(7) {
            let _ = Decoder::new().unwrap().decode(&au[..cut]);
        }
        let mut flipped = au.clone();
        for i in (40..flipped.len()).step_by(13) {
            flipped[i] ^= 0x5a;
        }
        let _ = Decoder::new().unwrap().decode(&flipped);
    }

    #[test]
    fn splits_annex_b() {
        let s = [
            0, 0, 0, 1, 0x67, 1, 2, 0, 0, 1, 0x68, 3, 0, 0, 0, 1, 0x65, 4, 5,
        ];
        let nals: Vec<&[u8]> = nal_units(&s).collect();
        assert_eq!(nals, [&[0x67, 1, 2][..], &[0x68, 3], &[0x65, 4, 5]]);
        assert_eq!(nal_units(&[]).count(), 0);
        assert_eq!(nal_units(&[1, 2, 3]).count(), 0);
    }

    /// `cargo test --release -p flowrt-episode --lib h264 -- --ignored --nocapture`
    #[test]
    #[ignore = "timing printout"]
    fn encode_cost_640x480() {
        let (w, h) = (640, 480);
        let frames: Vec<Vec<u8>> = (0..100).map(|k| scene(w, h, k)).collect();
        let mut enc = Encoder::new(w, h, 30.0, 4_000_000).unwrap();
        let mut dec = Decoder::new().unwrap();
        let mut au = Vec::new();
        let mut bytes = 0;
        let mut psnr = 0.0;
        let t = std::time::Instant::now();
        let mut decoded = Vec::new();
        for f in &frames {
            enc.encode(f, false, &mut au).unwrap();
            bytes += au.len();
            decoded.push(au.clone());
        }
        let enc_ms = t.elapsed().as_secs_f64() * 1e3 / 100.0;
        let t = std::time::Instant::now();
        let mut frame = RgbFrame::default();
        for (f, au) in frames.iter().zip(&decoded) {
            dec.decode_into(au, &mut frame).unwrap();
            psnr += psnr_db(f, &frame.data) / 100.0;
        }
        let dec_ms = t.elapsed().as_secs_f64() * 1e3 / 100.0;
        eprintln!(
            "640x480 @ 4 Mbit/s: encode {enc_ms:.2} ms/frame, decode {dec_ms:.2} ms/frame, {} bytes/frame, PSNR {psnr:.1} dB",
            bytes / 100
        );
    }
}
