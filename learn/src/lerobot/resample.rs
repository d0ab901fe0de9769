//! A recorded episode onto a fixed frame rate: the frame grid on the recording's clock, the
//! recorded frame nearest each grid time, and the commanded path (the servo's executed
//! waypoints) read at any time, from which each frame's action is the waypoint one frame period
//! ahead, as a delta from the measured pose.

use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::msg::ACTION_DIM;
use flowrt_runtime::schedule::Interpolate;
use flowrt_runtime::schedule::action::delta_action;
use rt_config::{ActionFrame, Rotation};

/// Times `t0_ns`, `t0_ns + 1/fps`, ... up to `t1_ns` (both included), rounded to the ns.
pub fn grid_ns(t0_ns: u64, t1_ns: u64, fps: u32) -> Vec<u64> {
    let period = 1e9 / f64::from(fps.max(1));
    (0u64..)
        .map(|k| t0_ns + (k as f64 * period).round() as u64)
        .take_while(|t| *t <= t1_ns)
        .collect()
}

/// Index of the element of sorted `times` nearest `t` (the earlier one on a tie); None when
/// empty.
pub fn nearest(times: &[u64], t: u64) -> Option<usize> {
    if times.is_empty() {
        return None;
    }
    let j = times.partition_point(|x| *x < t).min(times.len() - 1);
    if j > 0 && t.abs_diff(times[j - 1]) <= t.abs_diff(times[j]) {
        Some(j - 1)
    } else {
        Some(j)
    }
}

/// The commanded path: waypoints (due time, pose, gripper width) in time order, read between
/// them linearly in position and gripper and by slerp in orientation, held before the first
/// and after the last.
#[derive(Debug, Clone, Default)]
pub struct CommandPath {
    points: Vec<(u64, TcpPose, f64)>,
}

impl CommandPath {
    /// A path through `points` (sorted here by time; of equal times the later one stays).
    pub fn new(mut points: Vec<(u64, TcpPose, f64)>) -> Self {
        points.sort_by_key(|p| p.0);
        let mut kept: Vec<(u64, TcpPose, f64)> = Vec::with_capacity(points.len());
        for p in points {
            match kept.last_mut() {
                Some(last) if last.0 == p.0 => *last = p,
                _ => kept.push(p),
            }
        }
        Self { points: kept }
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The commanded pose and gripper at `t_ns`; None for an empty path.
    pub fn at(&self, t_ns: u64) -> Option<(TcpPose, f64)> {
        let k = self.points.partition_point(|p| p.0 <= t_ns);
        let (a, b) = match (k.checked_sub(1), self.points.get(k)) {
            (None, Some(b)) => return Some((b.1, b.2)),
            (Some(i), None) => {
                let a = self.points[i];
                return Some((a.1, a.2));
            }
            (Some(i), Some(b)) => (self.points[i], *b),
            (None, None) => return None,
        };
        let s = (t_ns - a.0) as f64 / (b.0 - a.0) as f64;
        Some((a.1.blend(&b.1, s), a.2 + (b.2 - a.2) * s))
    }
}

/// The action of a frame at `t_ns` with the tool measured at `pose`: the delta to the commanded
/// pose one frame period (`period_ns`) later, in convention `conv`, with that time's gripper.
pub fn frame_action(
    path: &CommandPath,
    t_ns: u64,
    period_ns: u64,
    pose: &TcpPose,
    conv: (ActionFrame, Rotation),
) -> Option<[f64; ACTION_DIM]> {
    let (target, gripper) = path.at(t_ns + period_ns)?;
    Some(delta_action(pose, &target, gripper, conv.0, conv.1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use flowrt_runtime::schedule::action::apply;

    #[test]
    fn the_grid_covers_the_span_at_the_rate() {
        assert_eq!(grid_ns(5, 5, 10), [5]);
        let g = grid_ns(1_000, 1_000 + 999_999_999, 30);
        assert_eq!(g.len(), 30);
        assert_eq!(g[1] - g[0], 33_333_333);
        assert_eq!(g[3] - g[0], 100_000_000);
    }

    #[test]
    fn nearest_takes_the_closer_neighbour() {
        let t = [0, 33, 66, 100];
        assert_eq!(nearest(&t, 40), Some(1));
        assert_eq!(nearest(&t, 60), Some(2));
        assert_eq!(nearest(&t, 500), Some(3));
        assert_eq!(nearest(&[], 5), None);
    }

    #[test]
    fn a_frames_action_applied_to_its_pose_is_the_command_one_period_later() {
        let p = |x: f64| TcpPose::pointing_down([x, 0.0, 0.2]);
        let path = CommandPath::new(vec![
            (0, p(0.0), 0.0),
            (100, p(0.01), 0.02),
            (200, p(0.03), 0.04),
        ]);
        // Held before and after, interpolated between.
        assert_eq!(path.at(0).unwrap().1, 0.0);
        assert!((path.at(150).unwrap().0.position_m.x - 0.02).abs() < 1e-12);
        assert_eq!(path.at(900).unwrap().1, 0.04);
        let conv = (ActionFrame::Tool, Rotation::Rotvec);
        let measured = TcpPose::pointing_down_yawed([0.004, 0.001, 0.2], 0.1);
        let a = frame_action(&path, 50, 100, &measured, conv).unwrap();
        let reached = apply(&a, &measured, conv);
        assert!((reached.position_m - path.at(150).unwrap().0.position_m).length() < 1e-12);
        assert!((a[6] - 0.03).abs() < 1e-12);
    }
}
