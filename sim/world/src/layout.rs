//! The initial placement of a task's objects, drawn from the seed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{Scenario, Task};
use crate::objects::{ObjectKind, ObjectState};
use crate::table::MARKERS_XY_M;

/// The rectangle "unseen" starts are drawn from: the markers' area and a margin around it.
const UNSEEN_MIN_XY_M: [f32; 2] = [-0.10, -0.65];
const UNSEEN_MAX_XY_M: [f32; 2] = [0.10, -0.45];
/// An "unseen" start is at least this far from every marker's centre.
const UNSEEN_CLEARANCE_M: f32 = 0.02;
/// Start yaw is drawn from +- this, so no two seeds look alike even on the same marker.
const YAW_JITTER_RAD: f32 = 0.15;
/// The red box in tasks 2 and 4 stands between the markers and the goal, long side across the path.
const OBSTACLE_X_M: f32 = 0.165;
const OBSTACLE_Y_M: f32 = -0.55;

/// The objects of `task` at their start poses; the first is the one the task moves.
pub fn initial_objects(task: Task, scenario: Scenario, seed: u64) -> Vec<ObjectState> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let [x_m, y_m] = start_xy(scenario, &mut rng);
    let yaw_rad = rng.random_range(-YAW_JITTER_RAD..=YAW_JITTER_RAD);
    let resting = |kind, x_m, y_m, yaw_rad| ObjectState {
        kind,
        x_m,
        y_m,
        yaw_rad,
        base_z_m: 0.0,
        on_table: true,
    };
    match task.goal_is_left() {
        Some(left) => {
            let mut objects = vec![resting(ObjectKind::BlackBox, x_m, y_m, yaw_rad)];
            if task.has_obstacle() {
                let side = if left { -1.0 } else { 1.0 };
                objects.push(resting(
                    ObjectKind::RedBox,
                    side * OBSTACLE_X_M,
                    OBSTACLE_Y_M,
                    std::f32::consts::FRAC_PI_2,
                ));
            }
            objects
        }
        None => {
            let towel = resting(ObjectKind::Towel, x_m, y_m, yaw_rad);
            // The pea lies well inside the towel, so the towel carries it from the start.
            let (dx_m, dy_m) = (
                rng.random_range(-0.04..=0.04f32),
                rng.random_range(-0.03..=0.03f32),
            );
            let (sin, cos) = yaw_rad.sin_cos();
            let pea = ObjectState {
                base_z_m: ObjectKind::Towel.height_m(),
                ..resting(
                    ObjectKind::Pea,
                    x_m + cos * dx_m - sin * dy_m,
                    y_m + sin * dx_m + cos * dy_m,
                    0.0,
                )
            };
            vec![towel, pea]
        }
    }
}

fn start_xy(scenario: Scenario, rng: &mut ChaCha8Rng) -> [f32; 2] {
    match scenario {
        Scenario::Seen => MARKERS_XY_M[rng.random_range(0..MARKERS_XY_M.len())],
        Scenario::Unseen => {
            for _ in 0..1000 {
                let xy = [
                    rng.random_range(UNSEEN_MIN_XY_M[0]..=UNSEEN_MAX_XY_M[0]),
                    rng.random_range(UNSEEN_MIN_XY_M[1]..=UNSEEN_MAX_XY_M[1]),
                ];
                if clearance_m(xy) >= UNSEEN_CLEARANCE_M {
                    return xy;
                }
            }
            // Three quarters of the area qualifies, so this is never reached in practice; the
            // point between the two rows is clear of every marker.
            [0.0, -0.55]
        }
    }
}

/// Distance from `xy` to the nearest marker centre.
fn clearance_m(xy: [f32; 2]) -> f32 {
    MARKERS_XY_M
        .iter()
        .map(|m| (m[0] - xy[0]).hypot(m[1] - xy[1]))
        .fold(f32::INFINITY, f32::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seen_starts_on_a_marker_and_unseen_clear_of_all() {
        for seed in 0..50 {
            let seen = initial_objects(Task::PushLeft, Scenario::Seen, seed)[0];
            assert!(clearance_m(seen.xy_m()) < 1e-6, "seed {seed}: {seen:?}");
            let unseen = initial_objects(Task::PushRight, Scenario::Unseen, seed)[0];
            assert!(
                clearance_m(unseen.xy_m()) >= UNSEEN_CLEARANCE_M,
                "seed {seed}: {unseen:?}"
            );
        }
    }

    #[test]
    fn seeds_vary_the_start_and_repeat_exactly() {
        let a = initial_objects(Task::PushLeft, Scenario::Unseen, 1);
        assert_eq!(a, initial_objects(Task::PushLeft, Scenario::Unseen, 1));
        assert_ne!(a, initial_objects(Task::PushLeft, Scenario::Unseen, 2));
    }

    #[test]
    fn each_task_has_its_objects() {
        let kinds = |task| {
            initial_objects(task, Scenario::Seen, 0)
                .iter()
                .map(|o| o.kind)
                .collect::<Vec<_>>()
        };
        assert_eq!(kinds(Task::PushLeft), [ObjectKind::BlackBox]);
        assert_eq!(
            kinds(Task::PushRightPastObstacle),
            [ObjectKind::BlackBox, ObjectKind::RedBox]
        );
        assert_eq!(kinds(Task::WipePea), [ObjectKind::Towel, ObjectKind::Pea]);
        let obstacle = initial_objects(Task::PushLeftPastObstacle, Scenario::Seen, 0)[1];
        assert!(
            obstacle.x_m < 0.0,
            "the obstacle of a left task stands on the left"
        );
    }
}
