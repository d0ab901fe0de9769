//! Why the servo could not start or had to give up.

use std::time::Duration;

use flowrt_runtime::bus::BusError;
use flowrt_runtime::motion::MotionError;
use flowrt_runtime::robot_program::UploadError;
use flowrt_runtime::rt::RtError;
use flowrt_runtime::rtde::ConnectError;
use flowrt_runtime::rtde::dashboard::DashboardError;

/// A start-up or shutdown failure of the servo, naming what to check.
#[derive(Debug, thiserror::Error)]
pub enum ServoError {
    /// `[rt.servo]` could not be applied and `required = true`.
    #[error("real-time setup of [rt.servo]: {0}")]
    Rt(#[from] RtError),
    /// The RTDE link could not be opened.
    #[error(transparent)]
    Connect(#[from] ConnectError),
    /// The dashboard refused or failed.
    #[error(transparent)]
    Dashboard(#[from] DashboardError),
    /// The `Stop` written before the upload could not be sent.
    #[error("cannot write the Stop command that precedes the servo program upload")]
    StopBeforeUpload(#[source] flowrt_runtime::rtde::SendError),
    /// The servo program could not be sent.
    #[error(transparent)]
    Upload(#[from] UploadError),
    /// A bus topic could not be opened.
    #[error("bus: {0}")]
    Bus(#[from] BusError),
    /// The motion limits of `[servo]` are unusable.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// `robot.host` and a port do not form an address.
    #[error("robot.host '{host}' with port {port} is not a socket address: {reason}")]
    Address {
        /// `robot.host`.
        host: String,
        /// The port.
        port: u16,
        /// Why it does not resolve.
        reason: String,
    },
    /// The arm did not become ready in time.
    #[error(
        "the arm was not ready within {timeout:?} (waiting for {what}); last state: robot_mode {robot_mode}, safety_mode {safety_mode}, runtime_state {runtime_state}: power it on, release the brakes, clear stops and put it in remote control"
    )]
    NotReady {
        /// What was awaited.
        what: &'static str,
        /// How long.
        timeout: Duration,
        /// RTDE `robot_mode` seen last.
        robot_mode: i32,
        /// RTDE `safety_mode` seen last.
        safety_mode: i32,
        /// RTDE `runtime_state` seen last.
        runtime_state: u32,
    },
    /// The RTDE link dropped during start-up.
    #[error("the RTDE link dropped during start-up: {0}")]
    Link(#[from] flowrt_runtime::rtde::LinkError),
    /// A servo thread could not be started.
    #[error("cannot start the {what} thread: {source}")]
    Spawn {
        /// Which thread.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The servo thread panicked (a bug: please report it with the log).
    #[error("the servo thread panicked")]
    Panicked,
}
