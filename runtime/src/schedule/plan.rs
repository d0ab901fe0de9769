//! Validating a chunk whole and turning its deltas into absolute, timed waypoints.

use glam::DVec3;
use rt_config::Mode;

use super::compose::{compose, delta_rotation};
use super::history::StateHistory;
use super::{ChunkOrder, Now, ScheduleConfig};
use crate::motion::{TcpPose, TcpTwist, rotation};
use crate::msg::{ActionChunk, CONTRACT_VERSION, MAX_ACTIONS, Reason};

/// One absolute target of the TCP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint {
    /// Pose to reach, base frame.
    pub pose: TcpPose,
    /// Velocity to pass it with: the central difference of its neighbours (zero at a last one).
    pub twist: TcpTwist,
    /// Gripper width target `[m]`.
    pub gripper_m: f64,
    /// When it is due: on the chunk timeline in a [`Plan`] (see [`Now`]), CLOCK_MONOTONIC in a
    /// [`super::Command::Track`] `[ns]`.
    pub due_ns: u64,
    /// The chunk it comes from.
    pub chunk_id: u64,
    /// Its index in that chunk.
    pub action_index: u32,
}

impl Waypoint {
    const ZERO: Self = Self {
        pose: TcpPose {
            position_m: DVec3::ZERO,
            orientation: glam::DQuat::IDENTITY,
        },
        twist: TcpTwist {
            linear_m_s: DVec3::ZERO,
            angular_rad_s: DVec3::ZERO,
        },
        gripper_m: 0.0,
        due_ns: 0,
        chunk_id: 0,
        action_index: 0,
    };
}

/// The waypoints of one accepted chunk.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The chunk's id.
    pub chunk_id: u64,
    /// The [`crate::msg::InferRequest`] it answers (0 when none).
    pub request_seq: u64,
    len: usize,
    waypoints: [Waypoint; MAX_ACTIONS],
}

impl Default for Plan {
    fn default() -> Self {
        Self {
            chunk_id: 0,
            request_seq: 0,
            len: 0,
            waypoints: [Waypoint::ZERO; MAX_ACTIONS],
        }
    }
}

impl Plan {
    /// The waypoints, in order.
    pub fn waypoints(&self) -> &[Waypoint] {
        &self.waypoints[..self.len]
    }

    /// Moves the whole timeline so that waypoint `k` is due at `start_ns + (k + 1) * dt_ns`.
    pub(crate) fn retime(&mut self, start_ns: u64, dt_ns: u64) {
        for (k, w) in self.waypoints[..self.len].iter_mut().enumerate() {
            w.due_ns = start_ns + (k as u64 + 1) * dt_ns;
        }
    }
}

/// Why a chunk was rejected, with the offending value.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("chunk rejected: {reason:?} (value {value})")]
pub struct Rejection {
    /// The reason code of the `Rejected` event.
    pub reason: Reason,
    /// The offending value: length, period `[ns]`, action index, the request answered (chunk id
    /// when free-running) for `OutOfOrder`, age `[s]`, tilt `[rad]`, joint angle `[rad]`, |sin| of
    /// the near-singular joint, action index for `Unreachable`, step `[m]` or
    /// `[rad]`, coordinate `[m]`, gripper width `[m]`.
    pub value: f64,
}

fn reject(reason: Reason, value: f64) -> Rejection {
    Rejection { reason, value }
}

/// Checks `chunk` whole and, when it passes, writes its waypoints into `plan`: the deltas composed
/// in order from the pose the history holds at `t_obs`, action k due `(k + 1) * dt` after `t_obs`
/// on the chunk timeline. `order` says which chunks are newer than the accepted ones; `q_now_rad`
/// (the measured joints) seeds the inverse kinematics of the joint-space checks. Allocates
/// nothing.
pub fn plan_chunk(
    chunk: &ActionChunk,
    history: &StateHistory,
    now: Now,
    order: &ChunkOrder,
    q_now_rad: &[f64; 6],
    cfg: &ScheduleConfig,
    plan: &mut Plan,
) -> Result<(), Rejection> {
    if chunk.contract != CONTRACT_VERSION {
        return Err(reject(Reason::ContractMismatch, f64::from(chunk.contract)));
    }
    let len = chunk.len as usize;
    if len == 0 || len > MAX_ACTIONS.min(cfg.h_a) || len < cfg.h_e {
        return Err(reject(Reason::BadLength, f64::from(chunk.len)));
    }
    if chunk.dt_ns != cfg.action_dt_ns {
        return Err(reject(Reason::WrongPeriod, chunk.dt_ns as f64));
    }
    let actions = chunk.actions();
    if let Some(k) = actions
        .iter()
        .position(|a| a.iter().any(|v| !v.is_finite()))
    {
        return Err(reject(Reason::NonFinite, k as f64));
    }
    if chunk.t_obs_ns > now.real_ns {
        return Err(reject(Reason::NoStateAtObs, chunk.t_obs_ns as f64 * 1e-9));
    }
    let age_ns = now.real_ns - chunk.t_obs_ns;
    if age_ns > cfg.max_obs_age_ns {
        return Err(reject(Reason::TooOld, age_ns as f64 * 1e-9));
    }
    // t_obs on the timeline; the nearest state says where it stood for a chunk past the history.
    let obs_ns = history
        .at_or_nearest(chunk.t_obs_ns)
        .map_or(chunk.t_obs_ns, |a| a.scaled_ns(chunk.t_obs_ns));
    let due_ns = |k: usize| obs_ns + (k as u64 + 1) * chunk.dt_ns;
    let earliest_ns = now.scaled_at(now.real_ns + cfg.exec_latency_ns);
    if cfg.mode == Mode::Pipelined && due_ns(len - 1) < earliest_ns {
        // Every action would be skipped.
        return Err(reject(Reason::TooOld, age_ns as f64 * 1e-9));
    }
    let Some(anchor) = history.at(chunk.t_obs_ns).map(|a| a.pose) else {
        return Err(reject(Reason::NoStateAtObs, chunk.t_obs_ns as f64 * 1e-9));
    };
    // After the staleness checks: a stale chunk is reported as such, whoever sent it.
    if !order.admits(chunk) {
        let request = chunk.timing.request_seq;
        let value = if request == 0 {
            chunk.chunk_id
        } else {
            request
        };
        return Err(reject(Reason::OutOfOrder, value as f64));
    }

    let mut pose = anchor;
    let mut q = *q_now_rad;
    for (k, a) in actions.iter().enumerate() {
        let d_m = DVec3::new(a[0], a[1], a[2]);
        if d_m.length() > cfg.max_step_m {
            return Err(reject(Reason::StepTooLarge, d_m.length()));
        }
        let dq = delta_rotation([a[3], a[4], a[5]], cfg.rotation);
        let step_rad = rotation::log(dq).length();
        if step_rad > cfg.max_step_rad {
            return Err(reject(Reason::StepTooLarge, step_rad));
        }
        let gripper_m = a[6];
        if !(cfg.gripper_min_m..=cfg.gripper_max_m).contains(&gripper_m) {
            return Err(reject(Reason::GripperOutOfRange, gripper_m));
        }
        pose = compose(&pose, d_m, dq, cfg.action_frame);
        let p = pose.position_m;
        let (lo, hi) = (cfg.workspace_min_m, cfg.workspace_max_m);
        if let Some(i) = (0..3).find(|&i| p[i] < lo[i] || p[i] > hi[i]) {
            return Err(reject(Reason::OutsideWorkspace, p[i]));
        }
        let tilt_rad = (pose.orientation * DVec3::Z).angle_between(cfg.tool_axis);
        if tilt_rad > cfg.max_tilt_rad {
            return Err(reject(Reason::OutsideOrientation, tilt_rad));
        }
        // Joint space, as the controller will servo it: each waypoint's joints nearest the last.
        q = cfg
            .kinematics
            .inverse_nearest(&pose, &q)
            .ok_or_else(|| reject(Reason::Unreachable, k as f64))?;
        if let Some(j) =
            (0..6).find(|&j| !(cfg.joint_min_rad[j]..=cfg.joint_max_rad[j]).contains(&q[j]))
        {
            return Err(reject(Reason::OutsideJointLimits, q[j]));
        }
        // Elbow (joint 3) stretched or folded, wrist (joint 5) aligned: |sin| near 0.
        if let Some(s) = [q[2], q[4]]
            .map(|a| a.sin().abs())
            .into_iter()
            .find(|s| *s < cfg.min_singular_sin)
        {
            return Err(reject(Reason::NearSingularity, s));
        }
        plan.waypoints[k] = Waypoint {
            pose,
            twist: TcpTwist::default(),
            gripper_m,
            due_ns: due_ns(k),
            chunk_id: chunk.chunk_id,
            action_index: k as u32,
        };
    }
    plan.chunk_id = chunk.chunk_id;
    plan.request_seq = chunk.timing.request_seq;
    plan.len = len;
    set_pass_through_twists(plan, &anchor, chunk.dt_ns);
    Ok(())
}

/// Central differences over `2 dt` (the anchor stands before the first waypoint); the last waypoint
/// is passed at rest.
fn set_pass_through_twists(plan: &mut Plan, anchor: &TcpPose, dt_ns: u64) {
    let two_dt_s = 2.0 * dt_ns as f64 * 1e-9;
    let mut prev = *anchor;
    for k in 0..plan.len {
        let here = plan.waypoints[k].pose;
        if k + 1 < plan.len {
            let next = plan.waypoints[k + 1].pose;
            plan.waypoints[k].twist = TcpTwist {
                linear_m_s: (next.position_m - prev.position_m) / two_dt_s,
                angular_rad_s: rotation::log(next.orientation * prev.orientation.inverse())
                    / two_dt_s,
            };
        }
        prev = here;
    }
}
