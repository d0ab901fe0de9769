//! Keeps a sampled chunk's waypoints inside the servo's workspace box, as UMI clips its targets
//! to the workspace before it sends them. The servo rejects a chunk whole when any of its
//! waypoints leaves the box, and a policy pushing a box 12 mm above the table (the demos' tool
//! height) needs only a millimetre of drift per step for its 16th waypoint to dip below it: the
//! whole chunk would be lost for a tail that never executes. For the same reason a step longer
//! than the servo's `max_step_m` is shortened: the policy's normalizer bounds each axis, not the
//! step's length, so a sample at the corner of its range (sqrt(3) times an axis' limit) got
//! chunks rejected `StepTooLarge` a few times an episode. The servo's checks stay the safety net
//! for every other producer.

use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::msg::ACTION_DIM;
use glam::DVec3;
use rt_config::{ActionFrame, Rotation};

use flowrt_runtime::schedule::action::{apply, delta_action};

/// Inside the box by this much, so that the servo's anchor (its own history at `t_obs`) may
/// differ from ours a little `[m]`.
const MARGIN_M: f64 = 0.002;

/// Steps are shortened to this much under `max_step_m` (rounding of the delta's re-expression;
/// the servo checks the delta itself, not a pose) `[m]`.
const STEP_MARGIN_M: f64 = 1e-4;

/// The workspace box and the action convention of a deployment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    pub min_m: [f64; 3],
    pub max_m: [f64; 3],
    /// The servo's longest step `[m]`.
    pub max_step_m: f64,
    pub convention: (ActionFrame, Rotation),
}

impl Workspace {
    pub fn new(cfg: &rt_config::Config) -> Self {
        Self {
            min_m: cfg.servo.workspace_min_m,
            max_m: cfg.servo.workspace_max_m,
            max_step_m: cfg.servo.max_step_m,
            convention: (cfg.robot.action_frame, cfg.robot.rotation),
        }
    }

    /// Rewrites `chunk`, anchored at `pose`, so that every waypoint lies at least [`MARGIN_M`]
    /// inside the box (each coordinate clamped, orientation and gripper kept) and no step is
    /// longer than `max_step_m` (shortened along itself; later waypoints still aim at the
    /// sampled ones, so a shortened step is caught up when the chunk allows); returns how many
    /// waypoints moved.
    pub fn keep_inside(&self, chunk: &mut [[f64; ACTION_DIM]], pose: &TcpPose) -> usize {
        let lo = DVec3::from(self.min_m) + MARGIN_M;
        let hi = DVec3::from(self.max_m) - MARGIN_M;
        let (frame, rotation) = self.convention;
        let (mut commanded, mut kept) = (*pose, *pose);
        let mut moved = 0;
        for a in chunk.iter_mut() {
            commanded = apply(a, &commanded, self.convention);
            let mut target = commanded;
            target.position_m = target.position_m.clamp(lo, hi);
            let step = target.position_m - kept.position_m;
            let longest = self.max_step_m - STEP_MARGIN_M;
            if step.length() > longest {
                // Both ends inside the box: so is every point between.
                target.position_m = kept.position_m + step * (longest / step.length());
            }
            if target.position_m != commanded.position_m {
                moved += 1;
            }
            *a = delta_action(&kept, &target, a[6], frame, rotation);
            kept = target;
        }
        moved
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    fn workspace(convention: (ActionFrame, Rotation)) -> Workspace {
        Workspace {
            min_m: [-0.5, -0.9, 0.0],
            max_m: [0.5, -0.2, 0.6],
            max_step_m: 0.03,
            convention,
        }
    }

    #[test]
    fn a_chunk_dipping_below_the_floor_slides_along_it() {
        let pose = TcpPose {
            position_m: DVec3::new(0.0, -0.5, 0.0125),
            orientation: DQuat::from_rotation_x(std::f64::consts::PI),
        };
        for convention in [
            (ActionFrame::Base, Rotation::EulerXyz),
            (ActionFrame::Tool, Rotation::Rotvec),
        ] {
            let ws = workspace(convention);
            // 5 mm along x and 2 mm down per step, in the base frame.
            let base = [[0.005, 0.0, -0.002, 0.0, 0.0, 0.0, 0.02]; 16];
            let mut chunk = flowrt_runtime::schedule::action::convert_chunk(
                &base,
                &pose,
                (ActionFrame::Base, Rotation::EulerXyz),
                convention,
            );
            let moved = ws.keep_inside(&mut chunk, &pose);
            assert_eq!(moved, 11, "{convention:?}: waypoints 6.. are below 2 mm");
            let mut at = pose;
            for (k, a) in chunk.iter().enumerate() {
                at = apply(a, &at, convention);
                let expected_z = (0.0125 - 0.002 * (k + 1) as f64).max(MARGIN_M);
                assert!((at.position_m.z - expected_z).abs() < 1e-12, "{k}: {at:?}");
                assert!((at.position_m.x - 0.005 * (k + 1) as f64).abs() < 1e-12);
                assert_eq!(a[6], 0.02);
            }
        }
    }

    #[test]
    fn a_step_longer_than_the_servos_is_shortened_and_caught_up() {
        let pose = TcpPose {
            position_m: DVec3::new(0.0, -0.5, 0.1),
            orientation: DQuat::from_rotation_x(std::f64::consts::PI),
        };
        let ws = workspace((ActionFrame::Base, Rotation::EulerXyz));
        // A 4.3 cm step (2.5 cm on each axis), then steps of 1 mm.
        let mut chunk = [[0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 0.02]; 16];
        chunk[0] = [0.025, 0.025, -0.025, 0.0, 0.0, 0.0, 0.02];
        let sampled_end = DVec3::new(0.025 + 0.015, -0.475, 0.075);
        assert!(ws.keep_inside(&mut chunk, &pose) > 0);
        let mut at = pose;
        for a in &chunk {
            let len = DVec3::new(a[0], a[1], a[2]).length();
            assert!(len <= 0.03 - STEP_MARGIN_M + 1e-12, "{len}");
            at = apply(a, &at, ws.convention);
        }
        assert!((at.position_m - sampled_end).length() < 1e-9, "{at:?}");
    }

    #[test]
    fn a_chunk_inside_is_left_as_it_is() {
        let pose = TcpPose {
            position_m: DVec3::new(0.1, -0.4, 0.1),
            orientation: DQuat::IDENTITY,
        };
        let ws = workspace((ActionFrame::Base, Rotation::EulerXyz));
        let original = [[0.003, -0.001, 0.002, 0.0, 0.0, 0.01, 0.03]; 16];
        let mut chunk = original;
        assert_eq!(ws.keep_inside(&mut chunk, &pose), 0);
        for (a, b) in chunk.iter().zip(&original) {
            assert!(
                (0..ACTION_DIM).all(|k| (a[k] - b[k]).abs() < 1e-12),
                "{a:?}"
            );
        }
    }
}
