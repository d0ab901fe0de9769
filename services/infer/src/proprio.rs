//! Proprioception at a frame's capture time: the servo publishes `robot/state` at 500 Hz, the
//! cameras capture at their own times, so the policy interpolates the state history to each
//! observation step (position and gripper linearly, orientation by slerp).
//!
//! The policy's proprioception is `[x, y, z, rx, ry, rz, gripper]`: TCP position in the base
//! frame (m), its orientation as Euler angles (glam's intrinsic XYZ, rad, as the paper's
//! observation), and the measured gripper width (m).

use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::msg::RobotState;
use flowrt_runtime::schedule::{History, Interpolate};
use glam::{DQuat, DVec3, EulerRot};

/// Values of one proprioception vector.
pub const PROPRIO_DIM: usize = 7;

/// The TCP pose a proprioception vector holds.
pub fn tcp_pose(p: &[f64; PROPRIO_DIM]) -> TcpPose {
    TcpPose {
        position_m: DVec3::new(p[0], p[1], p[2]),
        orientation: DQuat::from_euler(EulerRot::XYZ, p[3], p[4], p[5]),
    }
}

/// One proprioception sample: the TCP pose and the gripper's width.
#[derive(Debug, Clone, Copy)]
struct Proprio {
    pose: TcpPose,
    gripper_m: f64,
}

impl Interpolate for Proprio {
    /// The pose as [`TcpPose`] blends, the gripper linearly.
    fn blend(&self, later: &Self, s: f64) -> Self {
        Proprio {
            pose: self.pose.blend(&later.pose, s),
            gripper_m: self.gripper_m + (later.gripper_m - self.gripper_m) * s,
        }
    }

    fn is_finite(&self) -> bool {
        self.pose.is_finite() && self.gripper_m.is_finite()
    }
}

/// The newest robot states, as proprioception.
#[derive(Debug)]
pub struct ProprioHistory {
    states: History<Proprio>,
}

impl ProprioHistory {
    /// Keeps the last `capacity` states (500 per second of history at 500 Hz).
    pub fn new(capacity: usize) -> Self {
        Self {
            states: History::new(capacity, 0),
        }
    }

    /// Adds a state (by its `host_ns`); one older than the newest held restarts the history.
    pub fn push(&mut self, state: &RobotState) {
        if self.states.newest().is_some_and(|(t, _)| state.host_ns < t) {
            self.states.clear();
        }
        self.states.push(
            state.host_ns,
            Proprio {
                pose: TcpPose::from_ur(state.tcp_pose),
                gripper_m: state.gripper_width_m,
            },
        );
    }

    /// Whether no state arrived yet.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The proprioception at `t_ns`, interpolated between the states around it; held at the
    /// oldest or newest state outside the history. None without any state.
    pub fn at(&self, t_ns: u64) -> Option<[f64; PROPRIO_DIM]> {
        let Proprio { pose, gripper_m } = self.states.at_or_nearest(t_ns)?;
        let p = pose.position_m;
        let (rx, ry, rz) = pose.orientation.to_euler(EulerRot::XYZ);
        Some([p.x, p.y, p.z, rx, ry, rz, gripper_m])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(t_ns: u64, x: f64, rz: f64, gripper: f64) -> RobotState {
        RobotState {
            host_ns: t_ns,
            tcp_pose: [x, -0.5, 0.2, 0.0, 0.0, rz],
            gripper_width_m: gripper,
            ..Default::default()
        }
    }

    #[test]
    fn interpolates_between_the_states_around_the_capture_time() {
        let mut h = ProprioHistory::new(8);
        assert_eq!(h.at(5), None);
        h.push(&state(1_000, 0.1, 0.0, 0.02));
        h.push(&state(3_000, 0.3, 0.4, 0.04));
        let p = h.at(1_500).unwrap();
        assert!((p[0] - 0.15).abs() < 1e-12, "{p:?}");
        assert!((p[1] + 0.5).abs() < 1e-12 && (p[2] - 0.2).abs() < 1e-12);
        assert!(
            p[3].abs() < 1e-12 && p[4].abs() < 1e-12 && (p[5] - 0.1).abs() < 1e-9,
            "{p:?}"
        );
        assert!((p[6] - 0.025).abs() < 1e-12);
    }

    #[test]
    fn holds_the_ends_outside_the_history() {
        let mut h = ProprioHistory::new(2);
        for (t, x) in [(10, 0.1), (20, 0.2), (30, 0.3)] {
            h.push(&state(t, x, 0.0, 0.0));
        }
        assert!(
            (h.at(0).unwrap()[0] - 0.2).abs() < 1e-12,
            "the oldest state was dropped"
        );
        assert!((h.at(99).unwrap()[0] - 0.3).abs() < 1e-12);
    }
}
