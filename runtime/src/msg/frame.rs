//! Headers of the slice-valued topics: camera frames and predicted flow masks.

use iceoryx2::prelude::ZeroCopySend;

use super::{CONTRACT_VERSION, wire_enum};

/// Which camera a frame comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CameraId {
    /// The fixed camera looking over the table (the predictor's input).
    Agent = 0,
    /// The camera mounted on the tool.
    Hand = 1,
}
wire_enum!(CameraId, "FrameHeader.camera", [Agent, Hand]);

/// Pixel layout of a frame's bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PixelFormat {
    /// 3 bytes per pixel, R, G, B, rows top to bottom.
    Rgb8 = 0,
    /// 1 byte per pixel: an object label (0 = background), for ground-truth masks.
    Label8 = 1,
}
wire_enum!(PixelFormat, "FrameHeader.format", [Rgb8, Label8]);

impl PixelFormat {
    /// Bytes per pixel.
    pub const fn bytes_per_pixel(self) -> u32 {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Label8 => 1,
        }
    }
}

/// User header of a frame: the payload is a `[u8]` slice of `stride_bytes * height` bytes.
///
/// The camera writes the pixels straight into the loaned sample and this header next to them, so
/// a frame is never copied between capture and inference.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flowrt::FrameHeader")]
#[repr(C)]
pub struct FrameHeader {
    /// [`CONTRACT_VERSION`] of the writer.
    pub contract: u32,
    /// [`CameraId`] code.
    pub camera: u32,
    /// [`PixelFormat`] code.
    pub format: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes from one row to the next (>= width * bytes per pixel).
    pub stride_bytes: u32,
    /// +1 per published frame of this camera, set by the bus (a gap seen by a subscriber is a
    /// frame it lost).
    pub seq: u64,
    /// When the exposure happened, CLOCK_MONOTONIC ns (driver timestamp where there is one).
    pub capture_ns: u64,
    /// When the frame was handed to the bus, CLOCK_MONOTONIC ns.
    pub publish_ns: u64,
}
const _: () = assert!(size_of::<FrameHeader>() == 48 && align_of::<FrameHeader>() == 8);

impl Default for FrameHeader {
    fn default() -> Self {
        Self {
            contract: CONTRACT_VERSION,
            camera: CameraId::Agent.code(),
            format: PixelFormat::Rgb8.code(),
            width: 0,
            height: 0,
            stride_bytes: 0,
            seq: 0,
            capture_ns: 0,
            publish_ns: 0,
        }
    }
}

impl FrameHeader {
    /// Number of payload bytes this header describes.
    pub const fn payload_len(&self) -> usize {
        self.stride_bytes as usize * self.height as usize
    }
}

/// How the values of a flow slice are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum FlowEncoding {
    /// One byte per pixel, 0 or 1 (thresholded masks).
    Binary = 0,
    /// One byte per pixel, probability scaled to 0..=255.
    Probability8 = 1,
}
wire_enum!(FlowEncoding, "FlowHeader.encoding", [Binary, Probability8]);

/// User header of the predicted object flow: a `[u8]` slice of `h_f * height * width` bytes, the
/// h_f future masks one after another, rows top to bottom.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("flowrt::FlowHeader")]
#[repr(C)]
pub struct FlowHeader {
    /// [`CONTRACT_VERSION`] of the writer.
    pub contract: u32,
    /// [`FlowEncoding`] code.
    pub encoding: u32,
    /// Number of future masks.
    pub h_f: u32,
    /// Mask height in pixels.
    pub height: u32,
    /// Mask width in pixels.
    pub width: u32,
    #[doc(hidden)]
    pub _pad: u32,
    /// +1 per published flow, set by the bus.
    pub seq: u64,
    /// `seq` of the newest agent-view frame the prediction used.
    pub obs_seq: u64,
    /// Capture time of that frame, CLOCK_MONOTONIC ns.
    pub t_obs_ns: u64,
    /// `seq` of the [`super::InferRequest`] this answers (0 when free-running).
    pub request_seq: u64,
    /// When inference started, CLOCK_MONOTONIC ns.
    pub infer_start_ns: u64,
    /// When inference finished, CLOCK_MONOTONIC ns.
    pub infer_end_ns: u64,
}
const _: () = assert!(size_of::<FlowHeader>() == 72 && align_of::<FlowHeader>() == 8);

impl Default for FlowHeader {
    fn default() -> Self {
        Self {
            contract: CONTRACT_VERSION,
            encoding: FlowEncoding::Binary.code(),
            h_f: 0,
            height: 0,
            width: 0,
            _pad: 0,
            seq: 0,
            obs_seq: 0,
            t_obs_ns: 0,
            request_seq: 0,
            infer_start_ns: 0,
            infer_end_ns: 0,
        }
    }
}

impl FlowHeader {
    /// Number of payload bytes this header describes.
    pub const fn payload_len(&self) -> usize {
        self.h_f as usize * self.height as usize * self.width as usize
    }
}
