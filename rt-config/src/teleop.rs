//! `[teleop]`: how a 6-DoF input device (a SpaceMouse, the keyboard) drives the arm under
//! `flowrt teleop`, and how the episodes it records are trimmed.

use serde::Serialize;

use crate::reader::{Reader, Section};
use crate::robot::ActionFrame;

/// `[teleop]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Teleop {
    /// `auto` (the first 3Dconnexion event device), `spacenav` (spacenavd's socket),
    /// `keyboard` (the terminal), or the path of an event device (or a pipe carrying its
    /// records).
    pub device: String,
    /// spacenavd's socket, for `device = "spacenav"`.
    pub spacenav_socket: String,
    /// Frame the device's axes move the tool in: `base` (translations along the base axes, as
    /// seen from where the operator stands: see `yaw_deg`) or `tool`.
    pub frame: ActionFrame,
    /// Where the operator faces: the device's forward axis turned this far about the base z
    /// axis from the base x axis, degrees (`frame = "base"` only).
    pub yaw_deg: f64,
    /// Deflections below this fraction of full scale count as zero (a SpaceMouse at rest reads
    /// a few percent).
    pub deadband: f64,
    /// Tool speed at full deflection, m/s (at most `servo.max_lin_vel_m_s`).
    pub max_lin_m_s: f64,
    /// Tool turn rate at full deflection, rad/s (at most `servo.max_rot_vel_rad_s`).
    pub max_rot_rad_s: f64,
    /// Gain per axis (x, y, z, rx, ry, rz), -1..=1: 0 turns an axis off (`[1, 1, 1, 0, 0, 0]`
    /// is translation only), a negative gain inverts it.
    pub axis_gain: [f64; 6],
    /// Actions each chunk contributes while teleoperating: 1 answers every action period with
    /// a fresh chunk (the device's newest deflection), the cadence a hand on the device wants.
    pub h_e: u32,
    /// An episode's head and tail where the tool moved less than this from its first (last)
    /// pose are trimmed, m.
    pub trim_m: f64,
    /// The same for the tool's rotation, rad.
    pub trim_rad: f64,
    /// Human demos (no robot): a frame counts as static while less than this fraction of its
    /// pixels differs from the first (last) frame by more than 10 % of full scale.
    pub trim_pixels: f64,
    /// Kept on either side of the motion, s.
    pub trim_margin_s: f64,
}

impl Section for Teleop {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            device: r.string("device", "auto", true),
            spacenav_socket: r.string("spacenav_socket", "/var/run/spnav.sock", true),
            frame: r.choice("frame", ActionFrame::Base),
            yaw_deg: r.float("yaw_deg", 0.0, -180.0..=180.0),
            deadband: r.float("deadband", 0.1, 0.0..=0.9),
            // Slower than the servo's 0.25 m/s: a person places a tool by eye.
            max_lin_m_s: r.float("max_lin_m_s", 0.1, 1e-3..=3.0),
            max_rot_rad_s: r.float("max_rot_rad_s", 0.5, 1e-3..=3.2),
            axis_gain: r.floats("axis_gain", [1.0; 6], -1.0..=1.0),
            h_e: r.uint("h_e", 1, 1..=crate::MAX_ACTIONS as u64) as u32,
            trim_m: r.float("trim_m", 0.002, 0.0..=0.1),
            trim_rad: r.float("trim_rad", 0.01, 0.0..=1.0),
            trim_pixels: r.float("trim_pixels", 0.002, 0.0..=1.0),
            trim_margin_s: r.float("trim_margin_s", 0.2, 0.0..=10.0),
        }
    }
}
