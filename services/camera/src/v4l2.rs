//! The V4L2 backend: a UVC device streaming YUYV or MJPEG through mmap buffers, converted to RGB8
//! straight from the driver's buffer into the loan (the conversion is the one copy).
//!
//! The device paces itself; at each tick the newest buffer it has filled is taken and older ones
//! are requeued unread (counted as dropped). Buffer timestamps are CLOCK_MONOTONIC when the
//! driver says so (UVC does); otherwise the dequeue time stands in.

use std::sync::Arc;
use std::time::Duration;

use flowrt_runtime::time::now_ns;
use v4l::buffer::{Flags, Type};
use v4l::device::Handle;
use v4l::format::FourCC;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::video::capture::Parameters;
use v4l::{Device, Format};

use super::convert::{ConvertError, mjpeg_to_rgb8, yuyv_to_rgb8};
use super::error::CameraError;
use super::grab::Grab;

/// Driver buffers in the ring: one being converted, the rest filling.
const BUFFERS: u32 = 4;

/// The wire formats converted, in order of preference (YUYV needs no decoding).
const YUYV: [u8; 4] = *b"YUYV";
const MJPEG: [u8; 4] = *b"MJPG";

/// A UVC device of `[cameras.<name>]`, streaming unless a failure closed it.
pub struct V4l2Camera {
    camera: &'static str,
    config: rt_config::Camera,
    open: Option<Streaming>,
}

/// An open, streaming device.
struct Streaming {
    fourcc: [u8; 4],
    stride_bytes: usize,
    handle: Arc<Handle>,
    stream: Stream<'static>,
}

fn offered_formats(device: &Device) -> String {
    match device.enum_formats() {
        Ok(formats) if !formats.is_empty() => formats
            .iter()
            .map(|d| format!("{} ({})", d.fourcc, d.description))
            .collect::<Vec<_>>()
            .join(", "),
        Ok(_) => "no capture formats".to_owned(),
        Err(e) => format!("none listed ({e})"),
    }
}

impl V4l2Camera {
    /// Opens `config.device`, sets its size, format and rate, and starts streaming (waiting up
    /// to `stall_ms` for the first frame); errors name the device and what it offers.
    pub fn open(camera: &'static str, config: &rt_config::Camera) -> Result<Self, CameraError> {
        Ok(Self {
            camera,
            config: config.clone(),
            open: Some(Streaming::open(camera, config)?),
        })
    }

    /// Converts the newest filled buffer into `rgb`. A failing device is closed and reported as
    /// having no frame, so the stall watch reopens it.
    pub fn grab(&mut self, rgb: &mut [u8]) -> Grab {
        let Some(open) = &mut self.open else {
            return Grab::Pending;
        };
        let (w, h) = (self.config.width as usize, self.config.height as usize);
        match open.grab(w, h, rgb) {
            Ok(Ok(grab)) => grab,
            Ok(Err(e)) => {
                tracing::warn!(camera = self.camera, device = %self.config.device, "dropping a frame: {e}");
                Grab::Corrupt
            }
            Err(io) => {
                let e = CameraError::Device {
                    camera: self.camera,
                    device: self.config.device.clone(),
                    what: "dequeuing a frame",
                    io,
                };
                tracing::warn!("{e}; closing it until it is reopened");
                self.open = None;
                Grab::Pending
            }
        }
    }

    /// Closes the device and opens it again (after a stall); on failure it stays closed.
    pub fn reopen(&mut self) -> Result<(), CameraError> {
        self.open = None;
        self.open = Some(Streaming::open(self.camera, &self.config)?);
        Ok(())
    }
}

impl Streaming {
    fn open(camera: &'static str, config: &rt_config::Camera) -> Result<Self, CameraError> {
        let path = config.device.clone();
        let device_error = |what, io| CameraError::Device {
            camera,
            device: path.clone(),
            what,
            io,
        };
        let device = Device::with_path(&path).map_err(|io| CameraError::Open {
            camera,
            device: path.clone(),
            io,
        })?;
        device.query_caps().map_err(|e| {
            device_error(
                "querying its capabilities (VIDIOC_QUERYCAP; is it a V4L2 capture device?)",
                e,
            )
        })?;
        let offered = device
            .enum_formats()
            .map_err(|e| device_error("listing its formats (VIDIOC_ENUM_FMT)", e))?;
        let fourcc = [YUYV, MJPEG]
            .into_iter()
            .find(|f| offered.iter().any(|d| d.fourcc == FourCC::new(f)))
            .ok_or_else(|| CameraError::Format {
                camera,
                device: path.clone(),
                offered: offered_formats(&device),
            })?;
        let wanted = Format::new(config.width, config.height, FourCC::new(&fourcc));
        let got = device
            .set_format(&wanted)
            .map_err(|e| device_error("setting the format (VIDIOC_S_FMT)", e))?;
        if (got.width, got.height, got.fourcc) != (config.width, config.height, wanted.fourcc) {
            return Err(CameraError::Size {
                camera,
                device: path.clone(),
                fourcc: got.fourcc.to_string(),
                width: config.width,
                height: config.height,
                got_width: got.width,
                got_height: got.height,
                offered: offered_formats(&device),
            });
        }
        device
            .set_params(&Parameters::with_fps(config.fps))
            .map_err(|e| device_error("setting the frame rate (VIDIOC_S_PARM)", e))?;
        let mut stream = Stream::with_buffers(&device, Type::VideoCapture, BUFFERS)
            .map_err(|e| device_error("mapping its buffers (VIDIOC_REQBUFS)", e))?;
        stream.set_timeout(Duration::from_secs_f64(config.stall_ms / 1000.0));
        // The first `next` queues every buffer and starts streaming.
        stream
            .next()
            .map_err(|e| device_error("starting the stream (first frame)", e))?;
        Ok(Self {
            fourcc,
            stride_bytes: got.stride as usize,
            handle: stream.handle(),
            stream,
        })
    }

    /// The newest filled buffer converted into `rgb` (the inner error: it did not convert), or
    /// the device's error.
    fn grab(
        &mut self,
        width: usize,
        height: usize,
        rgb: &mut [u8],
    ) -> std::io::Result<Result<Grab, ConvertError>> {
        let mut skipped = 0;
        loop {
            if self.handle.poll(libc::POLLIN, 0)? == 0 {
                return Ok(Ok(Grab::Pending));
            }
            let (bytes, meta) = self.stream.next()?;
            // A newer buffer is waiting: requeue this one unread.
            if self.handle.poll(libc::POLLIN, 0)? > 0 {
                skipped += 1;
                continue;
            }
            let capture_ns = if meta.flags & Flags::TIMESTAMP_MASK == Flags::TIMESTAMP_MONOTONIC {
                meta.timestamp.sec as u64 * 1_000_000_000 + meta.timestamp.usec as u64 * 1_000
            } else {
                now_ns()
            };
            let used = &bytes[..(meta.bytesused as usize).min(bytes.len())];
            let converted = if self.fourcc == YUYV {
                yuyv_to_rgb8(used, width, height, self.stride_bytes, rgb)
            } else {
                mjpeg_to_rgb8(used, width, height, rgb)
            };
            return Ok(converted.map(|()| Grab::Frame {
                capture_ns,
                skipped,
            }));
        }
    }
}
