//! The settings the scheduler runs on, taken from `[cadence]`, `[servo]` and `[robot]`.

use glam::DVec3;
use rt_config::{ActionFrame, Config, Mode, Model, Rotation};

use crate::kinematics::{Kinematics, UrModel};
use crate::motion::TcpPose;

/// Cadence, validation limits and action conventions, in the units the scheduler computes with.
#[derive(Clone, Copy, Debug)]
pub struct ScheduleConfig {
    /// Pipelined or sync.
    pub mode: Mode,
    /// Actions executed per chunk.
    pub h_e: usize,
    /// Actions a chunk holds at most: a longer one would run past its horizon once late.
    pub h_a: usize,
    /// Period between actions `[ns]`.
    pub action_dt_ns: u64,
    /// Pipelined: actions due sooner than this are skipped `[ns]`.
    pub exec_latency_ns: u64,
    /// A chunk whose observation is older than this is rejected `[ns]`.
    pub max_obs_age_ns: u64,
    /// Lead on top of the inference latency estimate when requesting a successor `[ns]`.
    pub request_margin_ns: u64,
    /// Frame the translation deltas are expressed in.
    pub action_frame: ActionFrame,
    /// How the three rotation values of an action are read.
    pub rotation: Rotation,
    /// Largest translation of one action `[m]`.
    pub max_step_m: f64,
    /// Largest rotation of one action `[rad]`.
    pub max_step_rad: f64,
    /// Lower corner of the workspace box, base frame `[m]`.
    pub workspace_min_m: DVec3,
    /// Upper corner of the workspace box, base frame `[m]`.
    pub workspace_max_m: DVec3,
    /// The tool's z axis at the reference orientation, base frame (unit length).
    pub tool_axis: DVec3,
    /// Largest tilt of a waypoint's tool z axis away from `tool_axis` `[rad]`.
    pub max_tilt_rad: f64,
    /// The arm's kinematics with its TCP offset, for the joint-space checks.
    pub kinematics: Kinematics,
    /// Joint range `[rad]`.
    pub joint_min_rad: [f64; 6],
    pub joint_max_rad: [f64; 6],
    /// Least |sin| of the elbow and wrist joints (the sine of the singularity margin).
    pub min_singular_sin: f64,
    /// Smallest gripper target `[m]`.
    pub gripper_min_m: f64,
    /// Largest gripper target `[m]`.
    pub gripper_max_m: f64,
    /// Servo period, the spacing of the state history `[ns]`.
    pub period_ns: u64,
}

impl ScheduleConfig {
    /// From a loaded deployment.
    pub fn from_config(cfg: &Config) -> Self {
        let ms = |v: f64| (v * 1e6).round() as u64;
        let (c, s) = (&cfg.cadence, &cfg.servo);
        Self {
            mode: c.mode,
            h_e: c.h_e as usize,
            h_a: c.h_a as usize,
            action_dt_ns: c.action_dt_ns(),
            exec_latency_ns: ms(c.exec_latency_ms),
            max_obs_age_ns: ms(c.max_obs_age_ms),
            request_margin_ns: ms(c.request_margin_ms),
            action_frame: cfg.robot.action_frame,
            rotation: cfg.robot.rotation,
            max_step_m: s.max_step_m,
            max_step_rad: s.max_step_rad,
            workspace_min_m: DVec3::from_array(s.workspace_min_m),
            workspace_max_m: DVec3::from_array(s.workspace_max_m),
            tool_axis: DVec3::from_array(s.tool_axis).normalize_or(DVec3::NEG_Z),
            max_tilt_rad: s.max_tilt_rad,
            kinematics: Kinematics::new(
                match cfg.robot.model {
                    Model::Ur5e => UrModel::Ur5e,
                    Model::Ur5 => UrModel::Ur5,
                },
                TcpPose::from_ur(cfg.robot.tcp_offset),
            ),
            joint_min_rad: s.joint_min_rad,
            joint_max_rad: s.joint_max_rad,
            min_singular_sin: s.singularity_margin_rad.sin(),
            gripper_min_m: s.gripper_min_m,
            gripper_max_m: s.gripper_max_m,
            period_ns: s.period_ns(),
        }
    }

    /// States the history must hold to anchor a chunk of the largest allowed age, plus slack.
    pub fn history_len(&self) -> usize {
        (self.max_obs_age_ns / self.period_ns.max(1)) as usize + 64
    }
}
