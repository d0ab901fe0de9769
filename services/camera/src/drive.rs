//! How `robot/state` drives the synthetic world: which samples step it, by how much time, and
//! which are refused.
//!
//! The world runs on the robot's clock: each new state steps the physics once, by the time
//! between its `host_ns` and that of the state before it. The same robot motion therefore gives
//! the same frames however the camera's ticks fall between the states, and while no new state
//! arrives the tool holds its last pose and the world stands still.

use flowrt_runtime::msg::{CONTRACT_VERSION, RobotState};
use flowrt_world::TcpPose;
use flowrt_world::tool::GRIPPER_MAX_WIDTH_M;

/// Shortest and longest physics step one state may ask for, s: a robot that was silent for a
/// while resumes without one huge step, and a repeated timestamp still moves the tool.
pub const MIN_STEP_S: f64 = 1e-4;
pub const MAX_STEP_S: f64 = 0.1;

/// One step of the world for one robot state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub tcp: TcpPose,
    pub gripper_width_m: f64,
    pub dt_s: f64,
}

/// What a state sample was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// Nothing new: the tool holds.
    Hold,
    /// A new state: step the world with it.
    Step(Step),
    /// A new state that cannot drive the world (another contract, a non-finite pose or width).
    Refused,
}

/// Remembers the state that last stepped the world.
#[derive(Debug, Clone, Default)]
pub struct RobotDrive {
    last: Option<(u64, u64)>,
}

impl RobotDrive {
    /// `seq` and `host_ns` of the newest state seen (the one that last stepped the world, or
    /// was refused), if any.
    pub fn last(&self) -> Option<(u64, u64)> {
        self.last
    }

    /// What to do with the newest state, `first_dt_s` being the step of the very first one.
    pub fn next(&mut self, newest: Option<&RobotState>, first_dt_s: f64) -> Drive {
        let Some(state) = newest else {
            return Drive::Hold;
        };
        let id = (state.seq, state.host_ns);
        if self.last == Some(id) {
            return Drive::Hold;
        }
        let previous = self.last.replace(id);
        let pose = state.tcp_pose;
        let width = state.gripper_width_m;
        if state.contract != CONTRACT_VERSION
            || !pose.iter().all(|v| v.is_finite())
            || !width.is_finite()
        {
            return Drive::Refused;
        }
        let dt_s = match previous {
            None => first_dt_s,
            Some((_, host_ns)) => state.host_ns.saturating_sub(host_ns) as f64 * 1e-9,
        };
        Drive::Step(Step {
            tcp: TcpPose::from_ur(pose),
            // A gripper may report a hair beyond its nominal stroke.
            gripper_width_m: width.clamp(0.0, GRIPPER_MAX_WIDTH_M),
            dt_s: dt_s.clamp(MIN_STEP_S, MAX_STEP_S),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(seq: u64, host_ns: u64, x_m: f64) -> RobotState {
        RobotState {
            seq,
            host_ns,
            tcp_pose: [x_m, -0.5, 0.1, std::f64::consts::PI, 0.0, 0.0],
            gripper_width_m: 0.04,
            ..RobotState::default()
        }
    }

    fn step(drive: Drive) -> Step {
        match drive {
            Drive::Step(s) => s,
            other => panic!("expected a step, got {other:?}"),
        }
    }

    #[test]
    fn no_state_or_the_same_state_again_holds() {
        let mut d = RobotDrive::default();
        assert_eq!(d.next(None, 0.033), Drive::Hold);
        let s = state(1, 1_000, 0.0);
        assert!(matches!(d.next(Some(&s), 0.033), Drive::Step(_)));
        assert_eq!(d.next(Some(&s), 0.033), Drive::Hold);
        assert_eq!(d.next(None, 0.033), Drive::Hold);
    }

    #[test]
    fn steps_last_as_long_as_the_robot_time_between_states() {
        let mut d = RobotDrive::default();
        let first = step(d.next(Some(&state(1, 1_000_000_000, 0.0)), 0.033));
        assert_eq!(first.dt_s, 0.033);
        assert_eq!(first.tcp.position_m.to_array(), [0.0, -0.5, 0.1]);
        assert_eq!(first.gripper_width_m, 0.04);
        let later = step(d.next(Some(&state(9, 1_020_000_000, 0.01)), 0.033));
        assert!((later.dt_s - 0.020).abs() < 1e-12);
        assert_eq!(later.tcp.position_m[0], 0.01);
    }

    #[test]
    fn steps_are_clamped_and_widths_limited_to_the_stroke() {
        let mut d = RobotDrive::default();
        d.next(Some(&state(1, 0, 0.0)), 0.033);
        let long = step(d.next(Some(&state(2, 5_000_000_000, 0.0)), 0.033));
        assert_eq!(long.dt_s, MAX_STEP_S);
        let repeated_time = step(d.next(Some(&state(3, 5_000_000_000, 0.0)), 0.033));
        assert_eq!(repeated_time.dt_s, MIN_STEP_S);
        let mut wide = state(4, 5_010_000_000, 0.0);
        wide.gripper_width_m = 0.2;
        assert_eq!(
            step(d.next(Some(&wide), 0.033)).gripper_width_m,
            GRIPPER_MAX_WIDTH_M
        );
    }

    #[test]
    fn non_finite_or_foreign_states_are_refused_once_each() {
        let mut d = RobotDrive::default();
        let mut bad = state(1, 0, f64::NAN);
        assert_eq!(d.next(Some(&bad), 0.033), Drive::Refused);
        assert_eq!(d.next(Some(&bad), 0.033), Drive::Hold);
        bad = state(2, 10, 0.0);
        bad.gripper_width_m = f64::INFINITY;
        assert_eq!(d.next(Some(&bad), 0.033), Drive::Refused);
        let mut foreign = state(3, 20, 0.0);
        foreign.contract = CONTRACT_VERSION + 1;
        assert_eq!(d.next(Some(&foreign), 0.033), Drive::Refused);
        assert!(matches!(
            d.next(Some(&state(4, 30, 0.0)), 0.033),
            Drive::Step(_)
        ));
    }
}
