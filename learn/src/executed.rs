//! Training labels from what the servo executed ([`crate::Labels::Executed`]): for each
//! observation, the actions that followed it, strung together from the chunks they came from.
//!
//! A teleoperated chunk holds the operator's velocity of that moment for the whole horizon; only
//! its first action is theirs, and the ones after it are whatever they did next. The recorded
//! robot states name the chunk and the action each tick executed, which is enough to rebuild
//! every executed waypoint exactly as the servo composed it.

use flowrt_episode::json;
use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::msg::ACTION_DIM;
use flowrt_runtime::schedule::action::{apply, delta_action};
use rt_config::{ActionFrame, Rotation};

/// One executed waypoint: when it was due (Unix ns), the pose it commanded and the gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Executed {
    pub due_unix_ns: u64,
    pub pose: TcpPose,
    pub gripper_m: f64,
}

/// A recorded chunk: its id, `t_obs` (Unix ns), action period and actions.
pub struct RecordedChunk<'a> {
    pub id: u64,
    pub t_obs_unix_ns: u64,
    pub dt_ns: u64,
    pub actions: &'a [[f64; ACTION_DIM]],
}

impl<'a> RecordedChunk<'a> {
    /// A recorded chunk with its `t_obs` moved onto the recording's Unix axis (`offset`: Unix
    /// minus monotonic time, see [`crate::dataset`]).
    pub fn of(c: &'a json::ActionChunk, offset: i128) -> Self {
        Self {
            id: c.chunk_id,
            t_obs_unix_ns: crate::dataset::unix_ns(c.t_obs_ns, offset),
            dt_ns: c.dt_ns,
            actions: &c.actions,
        }
    }
}

/// The waypoints the servo executed, in order: `ticks` are the `(chunk_id, action_index)` of
/// each recorded state, `pose_at` the measured pose at a time (the servo's anchor), `from` the
/// chunks' convention.
pub fn executed(
    chunks: &[RecordedChunk<'_>],
    ticks: impl IntoIterator<Item = (u64, u32)>,
    pose_at: impl Fn(u64) -> Option<TcpPose>,
    from: (ActionFrame, Rotation),
) -> Vec<Executed> {
    let mut out: Vec<Executed> = Vec::new();
    let mut last = None;
    for (id, index) in ticks {
        if last == Some((id, index)) {
            continue;
        }
        last = Some((id, index));
        let Some(c) = chunks.iter().find(|c| c.id == id) else {
            continue;
        };
        let (Some(anchor), Some(upto)) =
            (pose_at(c.t_obs_unix_ns), c.actions.get(..=index as usize))
        else {
            continue;
        };
        let pose = upto.iter().fold(anchor, |at, a| apply(a, &at, from));
        out.push(Executed {
            due_unix_ns: c.t_obs_unix_ns + (u64::from(index) + 1) * c.dt_ns,
            pose,
            gripper_m: upto[upto.len() - 1][6],
        });
    }
    out
}

/// The label of an observation at `t_unix_ns` with the tool at `pose`: the `h_a` executed
/// waypoints due after it, as actions in convention `to`; past the episode's end the last one
/// is held. None when nothing was executed after it.
pub fn label(
    executed: &[Executed],
    t_unix_ns: u64,
    pose: &TcpPose,
    h_a: usize,
    to: (ActionFrame, Rotation),
) -> Option<Vec<[f64; ACTION_DIM]>> {
    let first = executed.partition_point(|e| e.due_unix_ns <= t_unix_ns);
    let next = &executed[first..];
    let last = *next.last()?;
    let mut at = *pose;
    Some(
        (0..h_a)
            .map(|k| {
                let e = next.get(k).copied().unwrap_or(last);
                let a = delta_action(&at, &e.pose, e.gripper_m, to.0, to.1);
                at = e.pose;
                a
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    const CONV: (ActionFrame, Rotation) = (ActionFrame::Base, Rotation::EulerXyz);

    #[test]
    fn the_label_strings_together_the_actions_each_chunk_executed() {
        // Chunks of 4 actions, 1 cm along x each; each executes only its first action (h_e =
        // 1) before the next, observed one period later, takes over.
        let steps = [[0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.02]; 4];
        let turn = [[0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]; 4];
        let chunks: Vec<RecordedChunk<'_>> = (0..4u64)
            .map(|i| RecordedChunk {
                id: i + 1,
                t_obs_unix_ns: i * 100,
                dt_ns: 100,
                actions: if i < 2 { &steps } else { &turn },
            })
            .collect();
        // The arm is where the previous chunk's first waypoint sent it.
        let pose_at = |t: u64| {
            let p = match t {
                0 => [0.0, 0.0, 0.0],
                100 => [0.01, 0.0, 0.0],
                200 => [0.02, 0.0, 0.0],
                _ => [0.02, 0.01, 0.0],
            };
            Some(TcpPose::pointing_down(p))
        };
        let ticks = [(1, 0), (1, 0), (2, 0), (3, 0), (4, 0)];
        let done = executed(&chunks, ticks, pose_at, CONV);
        assert_eq!(done.len(), 4);
        let label = label(&done, 0, &TcpPose::pointing_down([0.0; 3]), 6, CONV).unwrap();
        // Two steps along x, then along y as the operator turned, then the last one held.
        let d: Vec<DVec3> = label.iter().map(|a| DVec3::new(a[0], a[1], a[2])).collect();
        let expect = [
            [0.01, 0.0, 0.0],
            [0.01, 0.0, 0.0],
            [0.0, 0.01, 0.0],
            [0.0, 0.01, 0.0],
            [0.0; 3],
            [0.0; 3],
        ];
        for (d, e) in d.iter().zip(expect) {
            assert!((*d - DVec3::from_array(e)).length() < 1e-9, "{label:?}");
        }
        assert_eq!(label[0][6], 0.02);
        assert_eq!(label[2][6], 0.0);
    }

    #[test]
    fn nothing_executed_after_an_observation_is_no_label() {
        let done = [Executed {
            due_unix_ns: 100,
            pose: TcpPose::IDENTITY,
            gripper_m: 0.0,
        }];
        assert!(label(&done, 100, &TcpPose::IDENTITY, 4, CONV).is_none());
        assert!(label(&done, 99, &TcpPose::IDENTITY, 4, CONV).is_some());
    }
}
