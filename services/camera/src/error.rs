//! What stops a camera from opening or delivering frames; each error names the camera, the device
//! or file, and what to do.

use std::path::PathBuf;

/// A camera could not be opened, configured or read.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error(
        "cameras.{camera}: cannot open V4L2 device {device}: {io}; check the path (ls /dev/video*), that this user may open it (the video group) and that no other program holds it (fuser {device})"
    )]
    Open {
        camera: &'static str,
        device: String,
        io: std::io::Error,
    },
    #[error(
        "cameras.{camera}: {device} offers no format flowrt-camera converts (YUYV, MJPEG); it offers: {offered}"
    )]
    Format {
        camera: &'static str,
        device: String,
        offered: String,
    },
    #[error(
        "cameras.{camera}: {device} delivers {got_width}x{got_height} {fourcc} when asked for {width}x{height}; set cameras.{camera}.width and height to a size it supports (formats it offers: {offered})"
    )]
    Size {
        camera: &'static str,
        device: String,
        fourcc: String,
        width: u32,
        height: u32,
        got_width: u32,
        got_height: u32,
        offered: String,
    },
    #[error(
        "cameras.{camera}: {device}: {what} failed: {io}; if it is busy, stop the other program using it (fuser {device})"
    )]
    Device {
        camera: &'static str,
        device: String,
        what: &'static str,
        io: std::io::Error,
    },
    #[error(
        "cameras.{camera}: {device} is a V4L2 device, but this flowrt-camera was built without V4L2 support; rebuild with `cargo build --release --features flowrt-camera/v4l2` (its bindings need libclang: apt-get install libclang-dev)"
    )]
    NoV4l2 {
        camera: &'static str,
        device: String,
    },
    #[error("cameras.{camera}: replay {path}: {reason}")]
    Replay {
        camera: &'static str,
        path: PathBuf,
        reason: String,
    },
    #[error("the synthetic world ([world], [cameras]): {0}")]
    World(#[from] flowrt_world::WorldError),
    #[error(transparent)]
    Bus(#[from] flowrt_runtime::bus::BusError),
}
