//! `[robot]`: which arm, where it is, and how actions are expressed.

use serde::Serialize;

use crate::reader::{Choice, Reader, Section};

/// A real controller or flowrt-ursim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RobotKind {
    /// flowrt-ursim on this host, started by `flowrt up`.
    Sim,
    /// A real UR controller at `robot.host`.
    Ur,
}
impl Choice for RobotKind {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("sim", RobotKind::Sim), ("ur", RobotKind::Ur)];
}

/// The arm's model (its DH parameters and controller generation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// e-Series UR5e (RTDE at 500 Hz).
    Ur5e,
    /// CB3 UR5 (RTDE at 125 Hz).
    Ur5,
}
impl Choice for Model {
    const CHOICES: &'static [(&'static str, Self)] = &[("ur5e", Model::Ur5e), ("ur5", Model::Ur5)];
}

/// Frame the translation deltas of an action are expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionFrame {
    /// The robot's base frame.
    Base,
    /// The current tool (TCP) frame.
    Tool,
}
impl Choice for ActionFrame {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("base", ActionFrame::Base), ("tool", ActionFrame::Tool)];
}

/// How the three rotation values of an action are to be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rotation {
    /// Euler angles, extrinsic X then Y then Z (the paper's convention).
    EulerXyz,
    /// A rotation vector (axis times angle, UR's convention).
    Rotvec,
}
impl Choice for Rotation {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("euler_xyz", Rotation::EulerXyz),
        ("rotvec", Rotation::Rotvec),
    ];
}

/// How the robot program drives the gripper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Gripper {
    /// A Robotiq-style gripper over its socket.
    Robotiq,
    /// Tool digital outputs (open/closed).
    ToolOutputs,
    /// No gripper (a pusher).
    None,
}
impl Choice for Gripper {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("robotiq", Gripper::Robotiq),
        ("tool_outputs", Gripper::ToolOutputs),
        ("none", Gripper::None),
    ];
}

/// `[robot]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Robot {
    /// Real or simulated.
    pub kind: RobotKind,
    /// UR5e or UR5.
    pub model: Model,
    /// Controller address.
    pub host: String,
    /// RTDE port (30004).
    pub rtde_port: u16,
    /// Dashboard port (29999).
    pub dashboard_port: u16,
    /// Port the servo program is uploaded to (secondary interface, 30002).
    pub script_port: u16,
    /// TCP offset from the flange: x, y, z in m, then a rotation vector in rad.
    pub tcp_offset: [f64; 6],
    /// Frame of the action deltas.
    pub action_frame: ActionFrame,
    /// Rotation convention of the action deltas.
    pub rotation: Rotation,
    /// Gripper drive.
    pub gripper: Gripper,
}

impl Section for Robot {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            kind: r.choice("kind", RobotKind::Sim),
            model: r.choice("model", Model::Ur5e),
            host: r.string("host", "127.0.0.1", true),
            rtde_port: r.uint("rtde_port", 30004, 1..=65535) as u16,
            dashboard_port: r.uint("dashboard_port", 29999, 1..=65535) as u16,
            script_port: r.uint("script_port", 30002, 1..=65535) as u16,
            tcp_offset: r.floats("tcp_offset", [0.0, 0.0, 0.1, 0.0, 0.0, 0.0], -7.0..=7.0),
            action_frame: r.choice("action_frame", ActionFrame::Base),
            rotation: r.choice("rotation", Rotation::EulerXyz),
            gripper: r.choice("gripper", Gripper::Robotiq),
        }
    }
}
