//! flowrt-camera: the agent and hand views at the cameras' rate (see `flowrt_camera`).
//!
//! `flowrt-camera [--config flowrt.toml]`: prints `flowrt-camera ready` once both cameras and
//! their topics are open, and `flowrt-camera summary key=value ...` (frames, empty ticks,
//! dropped frames and stalls per camera, masks, late and dropped ticks) when SIGTERM or SIGINT
//! stops it.

use std::process::ExitCode;

use flowrt_runtime::lifecycle::{self, Service};

fn main() -> ExitCode {
    let service = Service::new("flowrt-camera", "camera")
        .about("flowrt's cameras: synthetic world, V4L2 or replay, zero-copy on the bus");
    lifecycle::main(service, flowrt_camera::service::run)
}
