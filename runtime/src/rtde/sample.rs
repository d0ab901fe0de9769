//! The newest controller state the client keeps: the fields the servo needs, decoded in place.

use super::Value;
use super::modes::{
    RobotMode, SAFETY_BIT_EMERGENCY_STOPPED, SAFETY_BIT_PROTECTIVE_STOPPED, SafetyMode,
};
use crate::robot_program::{FEEDBACK_FIELDS, ProgramFeedback, ProgramState};

/// The client's output recipe: UR state fields, then the servo program's feedback registers.
pub const SAMPLE_FIELDS: [&str; 16] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "target_q",
    "target_TCP_pose",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "robot_status_bits",
    "safety_status_bits",
    "speed_scaling",
    FEEDBACK_FIELDS[0],
    FEEDBACK_FIELDS[1],
    FEEDBACK_FIELDS[2],
];

/// One output package of [`SAMPLE_FIELDS`]. Poses are UR's `[x, y, z, rx, ry, rz]` (m, rad).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RobotSample {
    /// The controller's clock, s since it started; advances by exactly one period per package.
    pub timestamp_s: f64,
    pub actual_q_rad: [f64; 6],
    pub actual_qd_rad_s: [f64; 6],
    pub actual_tcp_pose: [f64; 6],
    pub actual_tcp_speed: [f64; 6],
    pub target_q_rad: [f64; 6],
    pub target_tcp_pose: [f64; 6],
    pub robot_mode: i32,
    pub safety_mode: i32,
    pub runtime_state: u32,
    pub robot_status_bits: u32,
    pub safety_status_bits: u32,
    pub speed_scaling: f64,
    pub program: ProgramFeedback,
}

impl RobotSample {
    /// Stores field `field` of [`SAMPLE_FIELDS`]; a value of another type is ignored (the setup
    /// already checked the types).
    pub(crate) fn set(&mut self, field: usize, v: Value) {
        match (field, v) {
            (0, Value::Double(x)) => self.timestamp_s = x,
            (1, Value::Vector6d(x)) => self.actual_q_rad = x,
            (2, Value::Vector6d(x)) => self.actual_qd_rad_s = x,
            (3, Value::Vector6d(x)) => self.actual_tcp_pose = x,
            (4, Value::Vector6d(x)) => self.actual_tcp_speed = x,
            (5, Value::Vector6d(x)) => self.target_q_rad = x,
            (6, Value::Vector6d(x)) => self.target_tcp_pose = x,
            (7, Value::Int32(x)) => self.robot_mode = x,
            (8, Value::Int32(x)) => self.safety_mode = x,
            (9, Value::Uint32(x)) => self.runtime_state = x,
            (10, Value::Uint32(x)) => self.robot_status_bits = x,
            (11, Value::Uint32(x)) => self.safety_status_bits = x,
            (12, Value::Double(x)) => self.speed_scaling = x,
            (13, Value::Int32(x)) => self.program.state = ProgramState::from_code(x),
            (14, Value::Int32(x)) => self.program.last_seq = x,
            (15, Value::Double(x)) => self.program.gripper_width_m = x,
            _ => {}
        }
    }

    /// Whether the controller would execute motion now: running, in normal or reduced safety
    /// mode, with neither stop bit set.
    pub fn motion_allowed(&self) -> bool {
        let stopped = self.safety_status_bits
            & (SAFETY_BIT_PROTECTIVE_STOPPED | SAFETY_BIT_EMERGENCY_STOPPED);
        RobotMode::from_code(self.robot_mode) == Some(RobotMode::Running)
            && SafetyMode::from_code(self.safety_mode).is_some_and(SafetyMode::allows_motion)
            && stopped == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rtde::output_type;

    #[test]
    fn every_field_exists_and_set_accepts_its_type() {
        for (i, name) in SAMPLE_FIELDS.iter().enumerate() {
            let ty = output_type(name).unwrap_or_else(|| panic!("{name} is not an RTDE output"));
            let mut s = RobotSample::default();
            let v = match ty {
                crate::rtde::FieldType::Double => Value::Double(1.5),
                crate::rtde::FieldType::Vector6d => Value::Vector6d([1.5; 6]),
                crate::rtde::FieldType::Int32 => Value::Int32(2),
                crate::rtde::FieldType::Uint32 => Value::Uint32(2),
                other => panic!("{name}: unexpected {other:?}"),
            };
            s.set(i, v);
            assert_ne!(s, RobotSample::default(), "{name} was not stored");
        }
    }

    #[test]
    fn protective_stop_forbids_motion() {
        let mut s = RobotSample {
            robot_mode: 7,
            safety_mode: 1,
            ..RobotSample::default()
        };
        assert!(s.motion_allowed());
        s.safety_status_bits = SAFETY_BIT_PROTECTIVE_STOPPED;
        assert!(!s.motion_allowed());
        s.safety_status_bits = 0;
        s.safety_mode = 3;
        assert!(!s.motion_allowed());
    }
}
