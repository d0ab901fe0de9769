//! The shaped velocity into the chunk that answers one of the servo's requests: the tool
//! carried on at that velocity from where it is commanded to be for the `h_e` actions the chunk
//! executes, then braked to rest, as deltas in the deployment's action convention, anchored (as
//! the servo anchors every chunk) at the pose measured at `t_obs`.
//!
//! The braking tail is what runs when no successor comes (the teleop process died or hung): the
//! servo executes a late chunk's remaining actions, and a tail at full speed would carry the
//! tool on for the whole horizon.

use glam::DVec3;

use flowrt_runtime::motion::{TcpPose, TcpTwist, rotation};
use flowrt_runtime::msg::{ACTION_DIM, RobotState};
use flowrt_runtime::schedule::action::delta_action;
use rt_config::{ActionFrame, Config, Rotation};

/// What shapes every teleoperated chunk.
#[derive(Debug, Clone, PartialEq)]
pub struct ChunkShape {
    dt_s: f64,
    h_a: usize,
    /// Actions at the commanded speed before the braking tail.
    h_e: usize,
    /// Deceleration of the tail, m/s² and rad/s².
    brake_m_s2: f64,
    brake_rad_s2: f64,
    convention: (ActionFrame, Rotation),
    /// The servo's workspace box, less a margin: the tool slides along its walls instead of a
    /// chunk being rejected.
    box_min_m: DVec3,
    box_max_m: DVec3,
    /// A chunk continues from the commanded pose, at most this far ahead of the measured one,
    /// m: the first action (from the measured anchor) must stay inside the servo's step limit
    /// while the arm trails its command (flowrt-ursim by about 2 cm at 0.1 m/s).
    lead_m: f64,
}

/// Kept between the waypoints and the workspace box's walls, m.
const BOX_MARGIN_M: f64 = 0.005;

impl ChunkShape {
    pub fn new(cfg: &Config) -> Self {
        let s = &cfg.servo;
        let margin = DVec3::splat(BOX_MARGIN_M);
        Self {
            dt_s: cfg.cadence.action_dt_ms * 1e-3,
            h_a: cfg.cadence.h_a as usize,
            h_e: cfg.teleop.h_e as usize,
            // Half the servo's limit, so its jerk-limited trajectory follows the tail.
            brake_m_s2: 0.5 * s.max_lin_acc_m_s2,
            brake_rad_s2: 0.5 * s.max_rot_acc_rad_s2,
            convention: (cfg.robot.action_frame, cfg.robot.rotation),
            box_min_m: DVec3::from_array(s.workspace_min_m) + margin,
            box_max_m: DVec3::from_array(s.workspace_max_m) - margin,
            lead_m: 0.8
                * (s.max_step_m - cfg.teleop.max_lin_m_s * cfg.cadence.action_dt_ms * 1e-3)
                    .max(0.0),
        }
    }

    /// The `h_a` actions of a chunk observed at `state`: `twist` held for the whole chunk, the
    /// gripper at `gripper_m`. Starting from the commanded pose (not the measured one, which
    /// trails it) makes a chunk of a device at rest hold the tool where it was sent, instead of
    /// pulling it back by the arm's lag.
    pub fn actions(
        &self,
        state: &RobotState,
        twist: &TcpTwist,
        gripper_m: f64,
    ) -> Vec<[f64; ACTION_DIM]> {
        self.shaped(state, twist, gripper_m, self.dt_s * self.h_e as f64)
    }

    /// A chunk that brakes from `twist` at once: the last one when the device is gone.
    pub fn braking(
        &self,
        state: &RobotState,
        twist: &TcpTwist,
        gripper_m: f64,
    ) -> Vec<[f64; ACTION_DIM]> {
        self.shaped(state, twist, gripper_m, 0.0)
    }

    /// `twist` held for `cruise_s`, then braked to rest.
    fn shaped(
        &self,
        state: &RobotState,
        twist: &TcpTwist,
        gripper_m: f64,
        cruise_s: f64,
    ) -> Vec<[f64; ACTION_DIM]> {
        let measured = TcpPose::from_ur(state.tcp_pose);
        let start = if state.target_pose.iter().any(|v| *v != 0.0) {
            let commanded = TcpPose::from_ur(state.target_pose);
            let lead = (commanded.position_m - measured.position_m).clamp_length_max(self.lead_m);
            TcpPose {
                position_m: measured.position_m + lead,
                orientation: commanded.orientation,
            }
        } else {
            measured
        };
        let mut at = measured;
        (1..=self.h_a)
            .map(|k| {
                let t_s = self.dt_s * k as f64;
                let lin = travelled(twist.linear_m_s, t_s, cruise_s, self.brake_m_s2);
                let rot = travelled(twist.angular_rad_s, t_s, cruise_s, self.brake_rad_s2);
                let next = TcpPose {
                    position_m: (start.position_m + lin).clamp(self.box_min_m, self.box_max_m),
                    orientation: (rotation::exp(rot) * start.orientation).normalize(),
                };
                let a = delta_action(&at, &next, gripper_m, self.convention.0, self.convention.1);
                at = next;
                a
            })
            .collect()
    }
}

/// How far `velocity` carries in `t_s`: at full speed for `cruise_s`, then braking at
/// `brake` to rest.
fn travelled(velocity: DVec3, t_s: f64, cruise_s: f64, brake: f64) -> DVec3 {
    let speed = velocity.length();
    if speed == 0.0 {
        return DVec3::ZERO;
    }
    let tail_s = (t_s - cruise_s).clamp(0.0, speed / brake);
    let distance = speed * t_s.min(cruise_s) + speed * tail_s - 0.5 * brake * tail_s * tail_s;
    velocity / speed * distance
}

#[cfg(test)]
mod tests {
    use super::*;
    use flowrt_runtime::schedule::action::apply;

    fn state(measured: [f64; 3], commanded: [f64; 3]) -> RobotState {
        let pose = |p: [f64; 3]| TcpPose::pointing_down(p).to_ur();
        RobotState {
            tcp_pose: pose(measured),
            target_pose: pose(commanded),
            ..RobotState::default()
        }
    }

    /// The chunk's waypoints, composed from the measured pose as the servo does.
    fn waypoints(shape: &ChunkShape, s: &RobotState, chunk: &[[f64; ACTION_DIM]]) -> Vec<DVec3> {
        let mut at = TcpPose::from_ur(s.tcp_pose);
        chunk
            .iter()
            .map(|a| {
                at = apply(a, &at, shape.convention);
                at.position_m
            })
            .collect()
    }

    #[test]
    fn a_chunk_carries_the_tool_on_from_its_commanded_pose_at_the_twists_speed() {
        let cfg = Config::default();
        let shape = ChunkShape::new(&cfg);
        let s = state([0.0, -0.5, 0.2], [0.01, -0.5, 0.2]);
        let twist = TcpTwist {
            linear_m_s: DVec3::new(0.05, 0.0, 0.0),
            angular_rad_s: DVec3::ZERO,
        };
        let chunk = shape.actions(&s, &twist, 0.02);
        assert_eq!(chunk.len(), cfg.cadence.h_a as usize);
        let w = waypoints(&shape, &s, &chunk);
        // The first waypoint (the one h_e = 1 executes) is one period past the commanded pose,
        // not the measured one.
        assert!((w[0].x - 0.015).abs() < 1e-9, "{:?}", w[0]);
        assert!(chunk.iter().all(|a| a[6] == 0.02));
        // Then the tail brakes to rest at half the servo's acceleration limit: 0.05 m/s at
        // 1.5 m/s² stops within 33 ms, 0.83 mm.
        let brake = 0.5 * cfg.servo.max_lin_acc_m_s2;
        let rest = 0.015 + 0.05 * 0.05 / (2.0 * brake);
        assert!((w[1].x - rest).abs() < 1e-9, "{w:?}");
        assert!(w[2..].iter().all(|p| (p.x - rest).abs() < 1e-9));
    }

    #[test]
    fn the_lead_over_a_trailing_arm_is_capped_inside_the_step_limit() {
        let cfg = Config::default();
        let shape = ChunkShape::new(&cfg);
        // Commanded 5 cm ahead of where the arm is.
        let s = state([0.0, -0.5, 0.2], [0.05, -0.5, 0.2]);
        let twist = TcpTwist {
            linear_m_s: DVec3::new(cfg.teleop.max_lin_m_s, 0.0, 0.0),
            angular_rad_s: DVec3::ZERO,
        };
        let chunk = shape.actions(&s, &twist, 0.02);
        let first = DVec3::new(chunk[0][0], chunk[0][1], chunk[0][2]).length();
        assert!(first < cfg.servo.max_step_m, "{first} m");
        assert!(
            first > 0.8 * cfg.servo.max_step_m,
            "{first} m: the lead was kept"
        );
    }

    #[test]
    fn a_braking_chunk_brakes_from_its_first_action() {
        let cfg = Config::default();
        let shape = ChunkShape::new(&cfg);
        let s = state([0.0, -0.5, 0.2], [0.0, -0.5, 0.2]);
        let twist = TcpTwist {
            linear_m_s: DVec3::new(0.1, 0.0, 0.0),
            angular_rad_s: DVec3::ZERO,
        };
        let w = waypoints(&shape, &s, &shape.braking(&s, &twist, 0.02));
        // 0.1 m/s at 1.5 m/s² stops after 3.3 mm, within the first period.
        let rest = 0.1 * 0.1 / (2.0 * 0.5 * cfg.servo.max_lin_acc_m_s2);
        assert!(w.iter().all(|p| (p.x - rest).abs() < 1e-9), "{w:?}");
    }

    #[test]
    fn a_longer_cruise_carries_on_for_its_actions_before_braking() {
        let mut cfg = Config::default();
        cfg.teleop.h_e = 4;
        let shape = ChunkShape::new(&cfg);
        let s = state([0.0, -0.5, 0.2], [0.0, -0.5, 0.2]);
        let twist = TcpTwist {
            linear_m_s: DVec3::new(0.05, 0.0, 0.0),
            angular_rad_s: DVec3::ZERO,
        };
        let w = waypoints(&shape, &s, &shape.actions(&s, &twist, 0.02));
        assert!((w[3].x - 0.02).abs() < 1e-9, "{w:?}");
        assert!(w[4].x > w[3].x && w[15].x < 0.0215);
    }

    #[test]
    fn a_device_at_rest_holds_the_commanded_pose() {
        let shape = ChunkShape::new(&Config::default());
        let s = state([0.0, -0.5, 0.2], [0.004, -0.5, 0.2]);
        let w = waypoints(&shape, &s, &shape.actions(&s, &TcpTwist::default(), 0.02));
        assert!(w.iter().all(|p| (p.x - 0.004).abs() < 1e-9));
    }

    #[test]
    fn the_waypoints_stop_short_of_the_workspace_wall() {
        let cfg = Config::default();
        let shape = ChunkShape::new(&cfg);
        let z_min = cfg.servo.workspace_min_m[2];
        let s = state([0.0, -0.5, z_min + 0.01], [0.0, -0.5, z_min + 0.01]);
        let down = TcpTwist {
            linear_m_s: DVec3::new(0.0, 0.0, -0.1),
            angular_rad_s: DVec3::ZERO,
        };
        let w = waypoints(&shape, &s, &shape.actions(&s, &down, 0.02));
        let lowest = w.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        assert!((lowest - (z_min + BOX_MARGIN_M)).abs() < 1e-9, "{lowest}");
    }

    #[test]
    fn in_the_tool_convention_the_same_waypoints_come_out() {
        let mut cfg = Config::default();
        cfg.robot.action_frame = ActionFrame::Tool;
        cfg.robot.rotation = Rotation::Rotvec;
        let tool = ChunkShape::new(&cfg);
        let base = ChunkShape::new(&Config::default());
        let s = state([0.0, -0.5, 0.2], [0.0, -0.5, 0.2]);
        let twist = TcpTwist {
            linear_m_s: DVec3::new(0.02, 0.03, -0.01),
            angular_rad_s: DVec3::new(0.0, 0.0, 0.3),
        };
        let a = waypoints(&tool, &s, &tool.actions(&s, &twist, 0.02));
        let b = waypoints(&base, &s, &base.actions(&s, &twist, 0.02));
        for (a, b) in a.iter().zip(&b) {
            assert!((*a - *b).length() < 1e-9);
        }
    }
}
