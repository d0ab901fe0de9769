//! Proprioception at a frame's capture time: the servo publishes `robot/state` at 500 Hz, the
//! cameras capture at their own times, so the policy interpolates the state history to each
//! observation step (position and gripper linearly, orientation by slerp).
//!
//! The policy's proprioception is `[x, y, z, rx, ry, rz, gripper]`: TCP position in the base
//! frame (m), its orientation as Euler angles (glam's intrinsic XYZ, rad, as the paper's
//! observation), and the measured gripper width (m).

use std::collections::VecDeque;

use flowrt_runtime::kinematics::Pose;
use flowrt_runtime::msg::RobotState;
use glam::{DQuat, DVec3, EulerRot};

/// Values of one proprioception vector.
pub const PROPRIO_DIM: usize = 7;

/// The TCP pose a proprioception vector holds.
pub fn tcp_pose(p: &[f64; PROPRIO_DIM]) -> flowrt_runtime::motion::TcpPose {
    flowrt_runtime::motion::TcpPose {
        position_m: DVec3::new(p[0], p[1], p[2]),
        orientation: DQuat::from_euler(EulerRot::XYZ, p[3], p[4], p[5]),
    }
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    t_ns: u64,
    position_m: DVec3,
    rotation: DQuat,
    gripper_m: f64,
}

/// The newest robot states, oldest first.
#[derive(Debug)]
pub struct StateHistory {
    samples: VecDeque<Sample>,
    capacity: usize,
}

impl StateHistory {
    /// Keeps the last `capacity` states (500 per second of history at 500 Hz).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            samples: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    /// Adds a state (by its `host_ns`); one older than the newest held restarts the history.
    pub fn push(&mut self, state: &RobotState) {
        if self.samples.back().is_some_and(|b| state.host_ns < b.t_ns) {
            self.samples.clear();
        }
        if self.samples.len() == self.capacity {
            self.samples.pop_front();
        }
        let pose = Pose::from_ur(&state.tcp_pose);
        self.samples.push_back(Sample {
            t_ns: state.host_ns,
            position_m: pose.position_m,
            rotation: pose.rotation,
            gripper_m: state.gripper_width_m,
        });
    }

    /// Whether no state arrived yet.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The proprioception at `t_ns`, interpolated between the states around it; held at the
    /// oldest or newest state outside the history. None without any state.
    pub fn at(&self, t_ns: u64) -> Option<[f64; PROPRIO_DIM]> {
        let after = self.samples.partition_point(|s| s.t_ns < t_ns);
        let (a, b) = match after {
            0 => (self.samples.front()?, self.samples.front()?),
            i if i == self.samples.len() => (self.samples.back()?, self.samples.back()?),
            i => (&self.samples[i - 1], &self.samples[i]),
        };
        let span = b.t_ns.saturating_sub(a.t_ns);
        let u = if span == 0 {
            0.0
        } else {
            (t_ns.saturating_sub(a.t_ns) as f64 / span as f64).clamp(0.0, 1.0)
        };
        let p = a.position_m.lerp(b.position_m, u);
        let (rx, ry, rz) = a.rotation.slerp(b.rotation, u).to_euler(EulerRot::XYZ);
        let g = a.gripper_m + (b.gripper_m - a.gripper_m) * u;
        Some([p.x, p.y, p.z, rx, ry, rz, g])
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
        let mut h = StateHistory::new(8);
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
        let mut h = StateHistory::new(2);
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
