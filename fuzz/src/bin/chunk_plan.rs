//! The servo's chunk validator: `plan_chunk` on an `ActionChunk` made of fuzz bytes (layout in
//! `flowrt_fuzz::chunk_input`) against the embedded deployment's `ScheduleConfig`, with a state
//! history of the home pose (or a pose from the input) over the last 600 ms. A rejected chunk
//! leaves the plan empty; an accepted one has one waypoint per action, every waypoint finite,
//! inside the workspace box, within the tilt and step limits, the gripper within its range, due
//! one action period after the other from `t_obs`, and reached by joints (the inverse kinematics
//! nearest the previous waypoint's, from the measured ones) within the joint limits, away from the
//! singularities, whose forward kinematics is the waypoint.

use flowrt_fuzz::Bytes;
use flowrt_fuzz::chunk_input::{
    ACCEPTED_BEFORE, RAW_ACTIONS, RAW_ANCHOR, RAW_CONTRACT, RAW_DT, RAW_Q, RAW_T_OBS, SCALE,
    limit_of,
};
use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::msg::{ActionChunk, CONTRACT_VERSION, MAX_ACTIONS};
use flowrt_runtime::schedule::{ChunkOrder, Now, Plan, ScheduleConfig, StateHistory, plan_chunk};
use glam::DVec3;

/// The newest state in the history, CLOCK_MONOTONIC ns (an uptime of 100 s).
const NEWEST_NS: u64 = 100_000_000_000;
/// How far back the history reaches.
const SPAN_NS: u64 = 600_000_000;

fn main() {
    let config = rt_config::Config::embedded();
    let cfg = ScheduleConfig::from_config(&config);
    let (p, r) = (
        config.world.home_tcp_m,
        config.world.home_rotation_vector_rad,
    );
    let home = [p[0], p[1], p[2], r[0], r[1], r[2]];
    let home_history = history_at(home, &cfg);
    let home_q = joints_at(&TcpPose::from_ur(home), &cfg);
    let mut plan = Box::new(Plan::default());
    // FLOWRT_FUZZ_VERBOSE=1 prints what a run of the binary on one input (on stdin) decided.
    let verbose = std::env::var_os("FLOWRT_FUZZ_VERBOSE").is_some();
    afl::fuzz!(|data: &[u8]| {
        let mut b = Bytes::new(data);
        let flags = b.u8();
        let now_ns = NEWEST_NS + u64::from(b.u32());
        let ur: [f64; 6] = if flags & RAW_ANCHOR != 0 {
            std::array::from_fn(|_| b.f64())
        } else {
            home
        };
        let q_now: [f64; 6] = if flags & RAW_Q != 0 {
            std::array::from_fn(|_| b.f64())
        } else if flags & RAW_ANCHOR != 0 {
            joints_at(&TcpPose::from_ur(ur), &cfg)
        } else {
            home_q
        };

        let raw_history;
        let history = if flags & RAW_ANCHOR != 0 {
            raw_history = history_at(ur, &cfg);
            &raw_history
        } else {
            &home_history
        };

        let mut chunk = ActionChunk {
            len: b.u32(),
            ..ActionChunk::default()
        };
        chunk.dt_ns = if flags & RAW_DT != 0 {
            b.u64()
        } else {
            cfg.action_dt_ns
        };
        let t_obs = b.u64();
        chunk.t_obs_ns = if flags & RAW_T_OBS != 0 {
            t_obs
        } else {
            now_ns.saturating_sub(t_obs % (2 * cfg.max_obs_age_ns))
        };
        chunk.contract = if flags & RAW_CONTRACT != 0 {
            b.u32()
        } else {
            CONTRACT_VERSION
        };
        chunk.chunk_id = b.u64();
        chunk.timing.request_seq = b.u64();
        let mut order = ChunkOrder::default();
        order.issued = b.u64();
        if flags & ACCEPTED_BEFORE != 0 {
            let mut before = ActionChunk::default();
            before.timing.request_seq = b.u64();
            before.t_obs_ns = now_ns.saturating_sub(b.u64());
            before.chunk_id = b.u64();
            order.accept(&before);
        }
        for row in chunk.actions.iter_mut() {
            for (k, v) in row.iter_mut().enumerate() {
                *v = if flags & RAW_ACTIONS != 0 {
                    b.f64()
                } else {
                    let limit = limit_of(k, cfg.max_step_m, cfg.max_step_rad, cfg.gripper_max_m);
                    f64::from(b.i16()) / f64::from(i16::MAX) * limit * SCALE
                };
            }
        }

        *plan = Plan::default();
        let result = plan_chunk(
            &chunk,
            history,
            Now::full_speed(now_ns),
            &order,
            &q_now,
            &cfg,
            &mut plan,
        );
        if verbose {
            eprintln!(
                "len {} t_obs {} now {now_ns}: {result:?}",
                chunk.len, chunk.t_obs_ns
            );
        }
        match result {
            Err(_) => assert!(plan.waypoints().is_empty(), "a rejected chunk left a plan"),
            Ok(()) => check_plan(&chunk, &plan, history, &q_now, &cfg),
        }
    });
}

/// The arm at `ur` now, having drifted 1 mm/s along x for the last [`SPAN_NS`], one state per
/// servo period.
fn history_at(ur: [f64; 6], cfg: &ScheduleConfig) -> StateHistory {
    let mut history = StateHistory::new(cfg.history_len(), cfg.period_ns);
    let mut t = NEWEST_NS - SPAN_NS;
    while t <= NEWEST_NS {
        let back_s = (NEWEST_NS - t) as f64 * 1e-9;
        let mut pose = ur;
        pose[0] -= 1e-3 * back_s;
        history.push(t, TcpPose::from_ur(pose).into());
        t += cfg.period_ns;
    }
    history
}

/// The measured joints of an arm at `pose`: its inverse kinematics nearest a usual UR posture
/// (all zero where it has none).
fn joints_at(pose: &TcpPose, cfg: &ScheduleConfig) -> [f64; 6] {
    const USUAL: [f64; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
    cfg.kinematics
        .inverse_nearest(pose, &USUAL)
        .unwrap_or([0.0; 6])
}

fn check_plan(
    chunk: &ActionChunk,
    plan: &Plan,
    history: &StateHistory,
    q_now: &[f64; 6],
    cfg: &ScheduleConfig,
) {
    let len = chunk.len as usize;
    assert!(
        len >= cfg.h_e && len <= cfg.h_a.min(MAX_ACTIONS),
        "len {len}"
    );
    assert_eq!(chunk.contract, CONTRACT_VERSION);
    assert_eq!(chunk.dt_ns, cfg.action_dt_ns);
    assert_eq!(plan.waypoints().len(), len);
    assert_eq!(plan.chunk_id, chunk.chunk_id);
    assert_eq!(plan.request_seq, chunk.timing.request_seq);
    let anchor = history
        .at(chunk.t_obs_ns)
        .expect("an accepted chunk has an anchor")
        .pose;
    let mut prev = anchor;
    let mut q = *q_now;
    for (k, w) in plan.waypoints().iter().enumerate() {
        let p = w.pose.position_m;
        assert!(
            p.is_finite() && w.pose.orientation.is_finite(),
            "waypoint {k} not finite: {w:?}"
        );
        assert!(
            w.twist.linear_m_s.is_finite() && w.twist.angular_rad_s.is_finite(),
            "waypoint {k} twist not finite: {w:?}"
        );
        assert!(
            w.gripper_m.is_finite()
                && (cfg.gripper_min_m..=cfg.gripper_max_m).contains(&w.gripper_m),
            "waypoint {k} gripper {}",
            w.gripper_m
        );
        for i in 0..3 {
            assert!(
                p[i] >= cfg.workspace_min_m[i] && p[i] <= cfg.workspace_max_m[i],
                "waypoint {k} outside the workspace on axis {i}: {p:?}"
            );
        }
        let tilt = (w.pose.orientation * DVec3::Z).angle_between(cfg.tool_axis);
        assert!(tilt <= cfg.max_tilt_rad + 1e-9, "waypoint {k} tilt {tilt}");
        let step = (p - prev.position_m).length();
        assert!(step <= cfg.max_step_m + 1e-9, "waypoint {k} steps {step} m");
        assert_eq!(w.due_ns, chunk.t_obs_ns + (k as u64 + 1) * chunk.dt_ns);
        assert_eq!((w.chunk_id, w.action_index as usize), (chunk.chunk_id, k));
        assert!(chunk.actions[k].iter().all(|v| v.is_finite()));
        // Joint space: the joints the servo will reach it with exist, are within the limits and
        // away from the elbow and wrist singularities, and do reach it.
        q = cfg
            .kinematics
            .inverse_nearest(&w.pose, &q)
            .unwrap_or_else(|| panic!("waypoint {k} has no inverse kinematics: {w:?}"));
        for j in 0..6 {
            assert!(
                q[j] >= cfg.joint_min_rad[j] && q[j] <= cfg.joint_max_rad[j],
                "waypoint {k} joint {j} at {} rad: {q:?}",
                q[j]
            );
        }
        for j in [2, 4] {
            assert!(
                q[j].sin().abs() >= cfg.min_singular_sin,
                "waypoint {k} joint {j} singular: {q:?}"
            );
        }
        let fk = cfg.kinematics.forward(&q);
        let dp = (fk.position_m - p).length();
        let dr = fk.orientation.angle_between(w.pose.orientation);
        assert!(
            dp < 1e-6 && dr < 1e-6,
            "waypoint {k}: its joints {q:?} reach {fk:?}, {dp} m and {dr} rad off {w:?}"
        );
        prev = w.pose;
    }
    let last = plan.waypoints()[len - 1];
    assert_eq!(
        last.twist.linear_m_s,
        DVec3::ZERO,
        "the last waypoint is passed at rest"
    );
}
