//! `[servo]`: the 500 Hz loop, its motion limits and its safety envelope.

use serde::Serialize;
use std::f64::consts::TAU;

use crate::reader::{Choice, Reader, Section};

/// What paces the servo loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// An absolute-deadline timer on the host's CLOCK_MONOTONIC.
    Local,
    /// The robot's RTDE packages: one tick per received state.
    Robot,
}
impl Choice for Clock {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("local", Clock::Local), ("robot", Clock::Robot)];
}

/// Jerk-limited motion limits of one kind of motion (translation or rotation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Velocity limit (m/s or rad/s).
    pub velocity: f64,
    /// Acceleration limit (m/s² or rad/s²).
    pub acceleration: f64,
    /// Jerk limit (m/s³ or rad/s³).
    pub jerk: f64,
}

/// `[servo]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Servo {
    /// Loop rate, Hz: 500 for e-Series, 125 for CB3.
    pub rate_hz: u32,
    /// servoL/servoJ lookahead time, s (UR range 0.03..=0.2).
    pub lookahead_time_s: f64,
    /// servoL/servoJ gain (UR range 100..=2000).
    pub gain: f64,
    /// Timer or robot packages.
    pub clock: Clock,
    /// Translational velocity limit of the interpolated TCP trajectory, m/s.
    pub max_lin_vel_m_s: f64,
    /// Translational acceleration limit, m/s².
    pub max_lin_acc_m_s2: f64,
    /// Translational jerk limit, m/s³.
    pub max_lin_jerk_m_s3: f64,
    /// Rotational velocity limit, rad/s.
    pub max_rot_vel_rad_s: f64,
    /// Rotational acceleration limit, rad/s².
    pub max_rot_acc_rad_s2: f64,
    /// Rotational jerk limit, rad/s³.
    pub max_rot_jerk_rad_s3: f64,
    /// Largest translation one action may ask for, m.
    pub max_step_m: f64,
    /// Largest rotation one action may ask for, rad.
    pub max_step_rad: f64,
    /// Lower corner of the box every waypoint must stay in (base frame), m.
    pub workspace_min_m: [f64; 3],
    /// Upper corner of that box, m.
    pub workspace_max_m: [f64; 3],
    /// The direction (base frame) the tool's z axis points at the reference pose: down at the
    /// table for a gripper pointing down. A unit vector (the servo normalises it).
    pub tool_axis: [f64; 3],
    /// How far every waypoint's tool z axis may tilt away from `tool_axis`, rad: the orientation
    /// half of the envelope (turning about the axis is free; the joint limits bound it).
    pub max_tilt_rad: f64,
    /// Joint range every waypoint's inverse kinematics must stay in, rad (UR5/UR5e: +-2 pi; set
    /// the controller's safety limits here).
    pub joint_min_rad: [f64; 6],
    pub joint_max_rad: [f64; 6],
    /// Least distance of the elbow (joint 3) and the wrist (joint 5) from their singular angle
    /// (0 or pi) at every waypoint, rad: near it a small TCP step asks for a huge joint speed.
    pub singularity_margin_rad: f64,
    /// Largest allowed distance between commanded and actual TCP position, m.
    pub following_error_m: f64,
    /// Largest allowed angle between commanded and actual TCP orientation, rad.
    pub following_error_rad: f64,
    /// The robot program stops the arm when commands stop for this long, ms.
    pub watchdog_ms: f64,
    /// Gripper range: smallest width, m.
    pub gripper_min_m: f64,
    /// Gripper range: largest width, m.
    pub gripper_max_m: f64,
}

impl Section for Servo {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            rate_hz: r.uint("rate_hz", 500, 1..=1000) as u32,
            lookahead_time_s: r.float("lookahead_time_s", 0.1, 0.03..=0.2),
            gain: r.float("gain", 300.0, 100.0..=2000.0),
            clock: r.choice("clock", Clock::Local),
            // Limits of the norms (each Ruckig axis gets 1/sqrt 3 of them). The paper states none.
            // Velocity: Diffusion Policy's UR deployment caps the TCP at 0.25 m/s. Acceleration
            // and jerk: a chunk from rest must catch up with waypoints already due (the first is
            // due ~40 ms after a 60 ms inference) within its h_e window, or the next chunk,
            // anchored where the arm lags, inherits the catch-up and overshoots. 3 m/s^2 and
            // 200 m/s^3 (a 15 ms jerk phase) do that for streams up to 10 mm per 100 ms action
            // (0.1 m/s); 1.5 and 15 lagged for ~6 chunks at 5 mm. Still far below the
            // piecewise-linear (unbounded) command Diffusion Policy sends through servoL.
            max_lin_vel_m_s: r.float("max_lin_vel_m_s", 0.25, 1e-3..=3.0),
            max_lin_acc_m_s2: r.float("max_lin_acc_m_s2", 3.0, 1e-3..=15.0),
            max_lin_jerk_m_s3: r.float("max_lin_jerk_m_s3", 200.0, 1e-2..=1000.0),
            // Rotation alike: 200 rad/s^3 catches up from rest for 0.02 rad per action.
            max_rot_vel_rad_s: r.float("max_rot_vel_rad_s", 1.0, 1e-3..=3.2),
            max_rot_acc_rad_s2: r.float("max_rot_acc_rad_s2", 4.0, 1e-3..=40.0),
            max_rot_jerk_rad_s3: r.float("max_rot_jerk_rad_s3", 200.0, 1e-2..=4000.0),
            max_step_m: r.float("max_step_m", 0.03, 1e-4..=0.5),
            max_step_rad: r.float("max_step_rad", 0.2, 1e-4..=3.2),
            workspace_min_m: r.floats("workspace_min_m", [-0.5, -0.9, 0.0], -2.0..=2.0),
            workspace_max_m: r.floats("workspace_max_m", [0.5, -0.2, 0.6], -2.0..=2.0),
            tool_axis: r.floats("tool_axis", [0.0, 0.0, -1.0], -1.0..=1.0),
            // 0.8 rad: pushing and grasping from above tilt the paper's tools far less; 16 actions
            // of servo.max_step_rad would otherwise turn the tool 3.2 rad within one chunk.
            max_tilt_rad: r.float("max_tilt_rad", 0.8, 0.0..=3.2),
            joint_min_rad: r.floats("joint_min_rad", [-TAU; 6], -TAU..=TAU),
            joint_max_rad: r.floats("joint_max_rad", [TAU; 6], -TAU..=TAU),
            singularity_margin_rad: r.float("singularity_margin_rad", 0.1, 0.0..=1.0),
            following_error_m: r.float("following_error_m", 0.05, 1e-4..=1.0),
            following_error_rad: r.float("following_error_rad", 0.3, 1e-4..=3.2),
            watchdog_ms: r.float("watchdog_ms", 50.0, 4.0..=1000.0),
            gripper_min_m: r.float("gripper_min_m", 0.0, 0.0..=0.3),
            gripper_max_m: r.float("gripper_max_m", 0.085, 0.0..=0.3),
        }
    }
}

impl Servo {
    /// Translational limits (m/s, m/s², m/s³).
    pub fn translation(&self) -> Limits {
        Limits {
            velocity: self.max_lin_vel_m_s,
            acceleration: self.max_lin_acc_m_s2,
            jerk: self.max_lin_jerk_m_s3,
        }
    }

    /// Rotational limits (rad/s, rad/s², rad/s³).
    pub fn rotation(&self) -> Limits {
        Limits {
            velocity: self.max_rot_vel_rad_s,
            acceleration: self.max_rot_acc_rad_s2,
            jerk: self.max_rot_jerk_rad_s3,
        }
    }

    /// The loop period in ns.
    pub fn period_ns(&self) -> u64 {
        1_000_000_000 / u64::from(self.rate_hz.max(1))
    }
}
