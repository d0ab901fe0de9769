//! The cadence end to end over plain values: a scripted producer answers requests after a fixed
//! latency, the arm's measured pose is fed back, and every tick's output is checked.

use std::collections::BTreeMap;

use glam::{DQuat, DVec3};
use rt_config::{ActionFrame, Mode, Rotation};

use super::*;
use crate::motion::{TcpPose, rotation};
use crate::msg::{ActionChunk, EventKind, MAX_ACTIONS, Reason, RobotState, ServoEvent};

const PERIOD_NS: u64 = 2_000_000;
const DT_NS: u64 = 100_000_000;
const MS: u64 = 1_000_000;
const HOME: [f64; 6] = [0.1, -0.5, 0.3, 0.0, 3.1, 0.0];
const STEP: [f64; 7] = [0.002, 0.0, -0.001, 0.0, 0.0, 0.01, 0.04];

fn cfg(mode: Mode) -> ScheduleConfig {
    ScheduleConfig {
        mode,
        h_e: 4,
        h_a: 16,
        action_dt_ns: DT_NS,
        exec_latency_ns: 20 * MS,
        max_obs_age_ns: 500 * MS,
        request_margin_ns: 30 * MS,
        action_frame: ActionFrame::Base,
        rotation: Rotation::Rotvec,
        max_step_m: 0.03,
        max_step_rad: 0.2,
        workspace_min_m: DVec3::new(-0.5, -0.9, 0.0),
        workspace_max_m: DVec3::new(0.5, -0.2, 0.6),
        tool_axis: DVec3::NEG_Z,
        max_tilt_rad: 0.8,
        gripper_min_m: 0.0,
        gripper_max_m: 0.085,
        period_ns: PERIOD_NS,
        // A UR5e with the default TCP and joint limits.
        ..ScheduleConfig::from_config(&rt_config::Config::embedded())
    }
}

fn chunk(id: u64, t_obs_ns: u64, action: [f64; 7]) -> ActionChunk {
    let mut c = ActionChunk {
        chunk_id: id,
        t_obs_ns,
        dt_ns: DT_NS,
        ..Default::default()
    };
    for _ in 0..16 {
        c.push(action).unwrap();
    }
    c
}

/// A scheduler ticking every period with the arm held at `HOME`, and what it said.
struct Sim {
    sched: Scheduler,
    state: RobotState,
    now_ns: u64,
    events: Vec<ServoEvent>,
    commands: Vec<(u64, Command)>,
    requests: Vec<crate::msg::InferRequest>,
    /// The producer's answers on their way, with when they arrive.
    in_flight: Vec<(u64, ActionChunk)>,
    next_id: u64,
}

impl Sim {
    fn new(cfg: ScheduleConfig) -> Self {
        Self {
            sched: Scheduler::new(cfg),
            state: RobotState {
                tcp_pose: HOME,
                ..Default::default()
            },
            now_ns: 1_000 * MS,
            events: Vec::new(),
            commands: Vec::new(),
            requests: Vec::new(),
            in_flight: Vec::new(),
            next_id: 1,
        }
    }

    fn tick(&mut self, chunk: Option<&ActionChunk>) -> TickOutput {
        self.now_ns += PERIOD_NS;
        self.state.host_ns = self.now_ns;
        let out = self.sched.tick(self.now_ns, &self.state, chunk).clone();
        self.events.extend_from_slice(out.events());
        self.commands.push((self.now_ns, out.command));
        self.requests.extend(out.infer_request);
        out
    }

    /// Runs `ticks`, a producer answering each request `latency_ns(chunk id)` later with a chunk
    /// observed at the request; after chunk `silent_after` it stops answering. Answers still on
    /// their way at the end arrive in the next run.
    fn run_with_producer(
        &mut self,
        ticks: usize,
        latency_ns: impl Fn(u64) -> u64,
        silent_after: u64,
    ) {
        for _ in 0..ticks {
            let ready = self
                .in_flight
                .iter()
                .position(|(at, _)| *at <= self.now_ns + PERIOD_NS);
            let delivery = ready.map(|i| self.in_flight.remove(i).1);
            let out = self.tick(delivery.as_ref());
            if let Some(req) = out.infer_request
                && self.next_id <= silent_after
            {
                let mut c = chunk(self.next_id, req.request_ns, STEP);
                c.timing.request_seq = req.seq;
                let arrives_ns = req.request_ns + latency_ns(self.next_id);
                self.in_flight.push((arrives_ns, c));
                self.next_id += 1;
            }
        }
    }

    fn kinds(&self) -> Vec<EventKind> {
        self.events
            .iter()
            .map(|e| EventKind::try_from(e.kind).unwrap())
            .collect()
    }

    /// Distinct action indices each chunk had active, by chunk id.
    fn executed(&self) -> BTreeMap<u64, Vec<u32>> {
        let mut map: BTreeMap<u64, Vec<u32>> = BTreeMap::new();
        for (_, c) in &self.commands {
            if let Command::Track(w) = c {
                let v = map.entry(w.chunk_id).or_default();
                if v.last() != Some(&w.action_index) {
                    v.push(w.action_index);
                }
            }
        }
        map
    }
}

fn count(kinds: &[EventKind], kind: EventKind) -> usize {
    kinds.iter().filter(|k| **k == kind).count()
}

#[test]
fn pipelined_executes_exactly_h_e_actions_per_chunk() {
    let mut sim = Sim::new(cfg(Mode::Pipelined));
    sim.run_with_producer(5_000, |_| 150 * MS, u64::MAX);
    let executed = sim.executed();
    assert!(executed.len() >= 20, "only {} chunks ran", executed.len());
    let last = *executed.keys().last().unwrap();
    for (id, idx) in &executed {
        if *id != last {
            assert_eq!(idx.len(), 4, "chunk {id} ran {idx:?}");
            assert!(
                idx.windows(2).all(|w| w[1] == w[0] + 1),
                "chunk {id} ran {idx:?}"
            );
        }
    }
    let kinds = sim.kinds();
    assert_eq!(count(&kinds, EventKind::Late), 0);
    assert_eq!(count(&kinds, EventKind::Starved), 0);
    assert_eq!(count(&kinds, EventKind::Rejected), 0);
    assert!(
        sim.commands
            .iter()
            .skip(200)
            .all(|(_, c)| matches!(c, Command::Track(_)))
    );
    // Every successor was asked for ahead of need by the estimate plus the margin.
    assert_eq!(sim.sched.latency_estimate_ns(), 150 * MS);
    for r in sim.requests.iter().skip(1) {
        assert!(
            r.needed_by_ns - r.request_ns >= 180 * MS - PERIOD_NS,
            "{r:?}"
        );
        assert!(
            r.needed_by_ns - r.request_ns <= 180 * MS + PERIOD_NS,
            "{r:?}"
        );
    }
}

/// When each action became active, with its chunk's id `[ns]`.
fn activations(sim: &Sim) -> Vec<(u64, u64)> {
    let mut at = Vec::new();
    let mut last = None;
    for (t, c) in &sim.commands {
        if let Command::Track(w) = c
            && last != Some((w.chunk_id, w.action_index))
        {
            last = Some((w.chunk_id, w.action_index));
            at.push((*t, w.chunk_id));
        }
    }
    at
}

#[test]
fn at_half_speed_actions_fall_due_half_as_fast_and_the_cadence_holds() {
    let mut sim = Sim::new(cfg(Mode::Pipelined));
    sim.state.speed_scaling = 0.5;
    sim.run_with_producer(5_000, |_| 150 * MS, u64::MAX);
    let executed = sim.executed();
    let last = *executed.keys().last().unwrap();
    assert!(executed.len() >= 10, "only {} chunks ran", executed.len());
    for (id, idx) in executed.iter().filter(|(id, _)| **id != last) {
        assert_eq!(idx.len(), 4, "chunk {id} ran {idx:?}");
    }
    let kinds = sim.kinds();
    for kind in [EventKind::Late, EventKind::Starved, EventKind::Rejected] {
        assert_eq!(count(&kinds, kind), 0, "{kind:?}");
    }
    // Inside a chunk each action lasts 2 dt of real time (a successor starts on its own grid).
    let at = activations(&sim);
    // (A chunk's first action runs only from the exec latency on: its length is left out.)
    for w in at.windows(3).filter(|w| w[0].1 == w[2].1) {
        assert!(w[2].0.abs_diff(w[1].0 + 2 * DT_NS) <= PERIOD_NS, "{at:?}");
    }
    // The command passes each waypoint at half the chunk's velocity, due within 2 dt.
    for (t, c) in sim.commands.iter().skip(500) {
        let Command::Track(w) = c else {
            panic!("not tracking at {t}: {c:?}")
        };
        assert!(w.due_ns > *t && w.due_ns <= t + 2 * DT_NS, "{w:?} at {t}");
        let v = w.twist.linear_m_s;
        assert!(
            (v.x - 0.01).abs() < 1e-9 && (v.z + 0.005).abs() < 1e-9,
            "{v:?}"
        );
    }
    // Requests still lead by the real latency estimate plus the margin.
    for r in sim.requests.iter().skip(1) {
        let lead = r.needed_by_ns - r.request_ns;
        assert!(lead.abs_diff(180 * MS) <= PERIOD_NS, "{r:?}");
    }
}

#[test]
fn a_paused_robot_stops_the_timeline_and_nothing_runs_late() {
    let mut sim = Sim::new(cfg(Mode::Pipelined));
    sim.run_with_producer(1_000, |_| 150 * MS, u64::MAX);
    let Command::Track(before) = sim.commands.last().unwrap().1 else {
        panic!("not tracking")
    };
    // Speed slider at zero for 2 s: four times a window, eight times the oldest observation age.
    sim.state.speed_scaling = 0.0;
    let paused_from = sim.commands.len();
    sim.run_with_producer(1_000, |_| 150 * MS, u64::MAX);
    assert!(
        sim.commands[paused_from..]
            .iter()
            .all(|(_, c)| *c == Command::Stop)
    );
    sim.state.speed_scaling = 1.0;
    let out = sim.tick(None);
    let Command::Track(after) = out.command else {
        panic!("not tracking after the pause: {:?}", out.command)
    };
    // The tick that resumed may pass one due waypoint; a running timeline would have passed 20.
    assert_eq!(
        after.chunk_id, before.chunk_id,
        "the pause moved the timeline"
    );
    assert!(
        after.action_index - before.action_index <= 1,
        "{before:?} -> {after:?}"
    );
    sim.run_with_producer(1_000, |_| 150 * MS, u64::MAX);
    let kinds = sim.kinds();
    for kind in [EventKind::Late, EventKind::Starved, EventKind::Rejected] {
        assert_eq!(count(&kinds, kind), 0, "{kind:?}");
    }
}

#[test]
fn one_slow_inference_is_late_once_then_requests_come_earlier() {
    let mut sim = Sim::new(cfg(Mode::Pipelined));
    // Chunk 6 takes 400 ms instead of 150: its predecessor's window runs out first.
    sim.run_with_producer(
        4_000,
        |id| if id == 6 { 400 * MS } else { 150 * MS },
        u64::MAX,
    );
    let kinds = sim.kinds();
    assert_eq!(count(&kinds, EventKind::Late), 1);
    assert_eq!(count(&kinds, EventKind::Starved), 0);
    // The late successor still ran h_e actions; Late ran the predecessor's beyond its window.
    let executed = sim.executed();
    assert_eq!(executed[&6].len(), 4, "{:?}", executed[&6]);
    assert!(executed[&5].len() > 4, "{:?}", executed[&5]);
    // The estimate jumped to the slow latency: the next request goes out at once, 400 ms ahead
    // of need (not 180 ms as before); later leads decay towards 180 ms.
    let accepted_6 = sim
        .events
        .iter()
        .find(|e| e.kind == EventKind::Accepted.code() && e.chunk_id == 6)
        .unwrap()
        .t_ns;
    let leads: Vec<u64> = sim
        .requests
        .iter()
        .filter(|r| r.request_ns > accepted_6)
        .map(|r| r.needed_by_ns - r.request_ns)
        .collect();
    assert!(leads[0] >= 390 * MS, "{leads:?}");
    assert!(
        leads.windows(2).all(|w| w[1] <= w[0] + PERIOD_NS),
        "{leads:?}"
    );
    assert!(*leads.last().unwrap() >= 180 * MS - PERIOD_NS, "{leads:?}");
}

#[test]
fn pipelined_skips_actions_due_before_now_plus_exec_latency() {
    for (latency_ms, age_ms, first) in [(20, 250, 2), (60, 250, 3), (20, 50, 0)] {
        let mut c = cfg(Mode::Pipelined);
        c.exec_latency_ns = latency_ms * MS;
        let mut sim = Sim::new(c);
        for _ in 0..200 {
            sim.tick(None);
        }
        let t_obs = sim.now_ns + PERIOD_NS - age_ms * MS;
        let out = sim.tick(Some(&chunk(1, t_obs, STEP)));
        let Command::Track(w) = out.command else {
            panic!("not tracking: {:?}", out.command)
        };
        assert_eq!(
            w.action_index, first,
            "exec latency {latency_ms} ms, age {age_ms} ms"
        );
        for _ in 0..1_000 {
            sim.tick(None);
        }
        let idx = &sim.executed()[&1];
        assert_eq!(idx[..4], [first, first + 1, first + 2, first + 3]);
    }
}

#[test]
fn sync_executes_h_e_then_stops_while_waiting() {
    let mut sim = Sim::new(cfg(Mode::Sync));
    sim.run_with_producer(5_000, |_| 150 * MS, u64::MAX);
    let executed = sim.executed();
    assert!(executed.len() >= 15, "only {} chunks ran", executed.len());
    let last = *executed.keys().last().unwrap();
    for (id, idx) in &executed {
        if *id != last {
            assert_eq!(idx, &vec![0, 1, 2, 3], "chunk {id}");
        }
    }
    let kinds = sim.kinds();
    assert_eq!(
        count(&kinds, EventKind::Late) + count(&kinds, EventKind::Starved),
        0
    );
    // Between windows the arm stops for the inference latency, and the last waypoint of each
    // window is reached at rest.
    let stops = sim
        .commands
        .iter()
        .filter(|(_, c)| *c == Command::Stop)
        .count();
    assert!(stops >= 15 * 70, "{stops} stop ticks");
    for (_, c) in &sim.commands {
        if let Command::Track(w) = c
            && w.action_index == 3
        {
            assert_eq!(w.twist, Default::default());
        }
    }
}

#[test]
fn late_then_starved_then_resumed_without_a_jump() {
    let mut sim = Sim::new(cfg(Mode::Pipelined));
    sim.run_with_producer(1_500, |_| 150 * MS, 1);
    let kinds = sim.kinds();
    assert_eq!(
        kinds
            .iter()
            .filter(|k| !matches!(k, EventKind::Requested))
            .collect::<Vec<_>>(),
        [&EventKind::Accepted, &EventKind::Late, &EventKind::Starved]
    );
    // Late ran the chunk's remaining actions, starved stopped.
    // (Action 0 was due before the chunk arrived, 150 ms after its observation.)
    assert_eq!(sim.executed()[&1], (1..16).collect::<Vec<u32>>());
    assert_eq!(sim.commands.last().unwrap().1, Command::Stop);
    // Silent producer: the request is repeated once an answer would be too old.
    assert!(sim.requests.len() >= 2);

    let out = sim.tick(Some(&chunk(7, sim.now_ns, STEP)));
    let kinds: Vec<_> = out.events().iter().map(|e| e.kind).collect();
    assert_eq!(
        kinds,
        [EventKind::Accepted.code(), EventKind::Resumed.code()]
    );
    let Command::Track(w) = out.command else {
        panic!("not resumed")
    };
    // Anchored at the measured pose: the first waypoint is one step from where the arm is.
    let home = TcpPose::from_ur(HOME);
    assert!((w.pose.position_m - home.position_m).length() < 0.003);
}

#[test]
fn reset_drops_the_chunks_and_resumes_on_a_fresh_one() {
    let mut sim = Sim::new(cfg(Mode::Pipelined));
    sim.tick(None);
    sim.tick(Some(&chunk(1, sim.now_ns, STEP)));
    let successor = chunk(2, sim.now_ns, STEP);
    sim.tick(Some(&successor));
    sim.sched.reset();
    let out = sim.tick(None);
    assert_eq!(out.command, Command::Stop);
    assert_eq!(out.events()[0].kind, EventKind::Requested.code());
    assert_eq!(out.events().len(), 1);
    assert!(out.infer_request.is_some(), "asks for a fresh chunk");
    // The old successor is gone and stays gone: the order outlives the reset.
    assert_eq!(rejected(&mut sim, &successor).0, Reason::OutOfOrder);
    let out = sim.tick(Some(&chunk(3, sim.now_ns, STEP)));
    let kinds: Vec<_> = out.events().iter().map(|e| e.kind).collect();
    assert_eq!(
        kinds,
        [EventKind::Accepted.code(), EventKind::Resumed.code()]
    );
    assert!(matches!(out.command, Command::Track(w) if w.chunk_id == 3));
}

fn rejected(sim: &mut Sim, c: &ActionChunk) -> (Reason, f64) {
    let out = sim.tick(Some(c));
    let e = out.events()[0];
    assert_eq!(
        EventKind::try_from(e.kind).unwrap(),
        EventKind::Rejected,
        "{e:?}"
    );
    (Reason::try_from(e.reason).unwrap(), e.value)
}

#[test]
fn each_rejection_names_its_reason_and_motion_continues() {
    let mut sim = Sim::new(cfg(Mode::Pipelined));
    for _ in 0..300 {
        sim.tick(None);
    }
    let t10 = sim.now_ns;
    sim.tick(Some(&chunk(10, t10, STEP)));
    let t = sim.now_ns;
    let with = |k: usize, i: usize, v: f64| {
        let mut c = chunk(11, t, STEP);
        c.actions[k][i] = v;
        c
    };
    let cases: Vec<(ActionChunk, Reason)> = vec![
        (with(3, 1, f64::NAN), Reason::NonFinite),
        (with(0, 6, f64::INFINITY), Reason::NonFinite),
        (with(5, 0, 0.031), Reason::StepTooLarge),
        (with(5, 4, 0.21), Reason::StepTooLarge),
        (with(2, 6, 0.09), Reason::GripperOutOfRange),
        (with(1, 6, -0.01), Reason::GripperOutOfRange),
        (
            chunk(11, t, [0.028, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            Reason::OutsideWorkspace,
        ),
        // Tilting the tool 0.1 rad per action about base x leaves the 0.8 rad cone by the 8th.
        (
            chunk(11, t, [0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.04]),
            Reason::OutsideOrientation,
        ),
        // Not newer than chunk 10: its own observation with no higher id, or an older one.
        (chunk(10, t10, STEP), Reason::OutOfOrder),
        (chunk(9, t10, STEP), Reason::OutOfOrder),
        (chunk(11, t10 - PERIOD_NS, STEP), Reason::OutOfOrder),
        (chunk(11, t - 501 * MS, STEP), Reason::TooOld),
        (chunk(11, t + 1_000 * MS, STEP), Reason::NoStateAtObs),
        (
            ActionChunk {
                contract: 99,
                ..chunk(11, t, STEP)
            },
            Reason::ContractMismatch,
        ),
        (
            ActionChunk {
                len: 3,
                ..chunk(11, t, STEP)
            },
            Reason::BadLength,
        ),
        (
            ActionChunk {
                len: MAX_ACTIONS as u32 + 1,
                ..chunk(11, t, STEP)
            },
            Reason::BadLength,
        ),
        // Longer than h_a: once late it would run past the horizon the policy predicted for.
        (
            ActionChunk {
                len: 17,
                ..chunk(11, t, STEP)
            },
            Reason::BadLength,
        ),
        (
            ActionChunk {
                dt_ns: DT_NS / 2,
                ..chunk(11, t, STEP)
            },
            Reason::WrongPeriod,
        ),
    ];
    for (c, reason) in cases {
        let (got, value) = rejected(&mut sim, &c);
        assert_eq!(got, reason, "{c:?}");
        assert!(!value.is_nan() || reason == Reason::NonFinite);
        let Command::Track(w) = sim.commands.last().unwrap().1 else {
            panic!("motion stopped after a rejection")
        };
        assert_eq!(w.chunk_id, 10);
    }
    // The values say what was wrong.
    assert_eq!(rejected(&mut sim, &with(3, 1, f64::NAN)).1, 3.0);
    assert!(
        (rejected(&mut sim, &with(5, 0, 0.031)).1 - DVec3::new(0.031, 0.0, -0.001).length()).abs()
            < 1e-12
    );
    // A valid successor is still taken.
    let out = sim.tick(Some(&chunk(11, sim.now_ns, STEP)));
    assert_eq!(out.events()[0].kind, EventKind::Accepted.code());
}

#[test]
fn stale_for_pipelined_and_no_history_at_t_obs_are_rejected() {
    let mut c = cfg(Mode::Pipelined);
    c.max_obs_age_ns = 5_000 * MS;
    let mut sim = Sim::new(c);
    for _ in 0..2_000 {
        sim.tick(None);
    }
    // Last action due 1.6 s after t_obs, already past: every action would be skipped.
    let stale = chunk(1, sim.now_ns - 1_700 * MS, STEP);
    let (reason, _) = rejected(&mut sim, &stale);
    assert_eq!(reason, Reason::TooOld);
    // Older than the history reaches (it holds max_obs_age plus slack).
    let mut sim = Sim::new(cfg(Mode::Sync));
    for _ in 0..10 {
        sim.tick(None);
    }
    let before_history = chunk(1, sim.now_ns - 100 * MS, STEP);
    let (reason, _) = rejected(&mut sim, &before_history);
    assert_eq!(reason, Reason::NoStateAtObs);
}

#[test]
fn waypoints_compose_deltas_from_the_pose_at_t_obs() {
    let mut c = cfg(Mode::Sync);
    c.rotation = Rotation::EulerXyz;
    let mut history = StateHistory::new(16, PERIOD_NS);
    let q0 = DQuat::from_rotation_x(std::f64::consts::PI);
    let at = |x: f64| TcpPose {
        position_m: DVec3::new(x, -0.5, 0.3),
        orientation: q0,
    };
    history.push(0, at(0.0).into());
    history.push(10 * MS, at(0.1).into());
    let mut ch = chunk(1, 5 * MS, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04]);
    ch.actions[0] = [0.01, 0.0, 0.02, 0.0, 0.0, 0.1, 0.04];
    ch.actions[1] = [0.0, 0.01, 0.0, 0.1, 0.0, 0.0, 0.05];
    for frame in [ActionFrame::Base, ActionFrame::Tool] {
        c.action_frame = frame;
        let mut plan = Plan::default();
        plan_chunk(
            &ch,
            &history,
            Now::full_speed(10 * MS),
            &ChunkOrder::default(),
            &[0.0; 6],
            &c,
            &mut plan,
        )
        .unwrap();
        let w = plan.waypoints();
        let anchor = at(0.05);
        let dz = DQuat::from_rotation_z(0.1);
        let dx = DQuat::from_rotation_x(0.1);
        let (p0, q1) = match frame {
            ActionFrame::Base => (DVec3::new(0.06, -0.5, 0.32), dx * dz * q0),
            // Tool frame of q0: tool z is base -z, tool y is base -y.
            ActionFrame::Tool => (DVec3::new(0.06, -0.5, 0.28), q0 * dz * dx),
        };
        assert!((w[0].pose.position_m - p0).length() < 1e-12, "{frame:?}");
        assert!(
            rotation::log(w[1].pose.orientation * q1.inverse()).length() < 1e-12,
            "{frame:?}"
        );
        let p1 = match frame {
            ActionFrame::Base => p0 + DVec3::new(0.0, 0.01, 0.0),
            ActionFrame::Tool => p0 + (q0 * dz) * DVec3::new(0.0, 0.01, 0.0),
        };
        assert!((w[1].pose.position_m - p1).length() < 1e-12, "{frame:?}");
        assert_eq!((w[0].due_ns, w[1].due_ns), (105 * MS, 205 * MS));
        assert_eq!(w[1].gripper_m, 0.05);
        // Pass-through velocity: central difference of the neighbours over 2 dt.
        let v0 = (w[1].pose.position_m - anchor.position_m) / 0.2;
        assert!((w[0].twist.linear_m_s - v0).length() < 1e-9);
        assert_eq!(w[15].twist, Default::default());
        let r = rotation::log(w[1].pose.orientation * anchor.orientation.inverse());
        assert!((w[0].twist.angular_rad_s - r / 0.2).length() < 1e-9);
    }
}

#[test]
fn joint_space_checks_refuse_joint_limits_singularities_and_the_unreachable() {
    let mut c = cfg(Mode::Sync);
    c.workspace_min_m = DVec3::splat(-2.0);
    c.workspace_max_m = DVec3::splat(2.0);
    c.max_tilt_rad = std::f64::consts::PI;
    let kin = c.kinematics;
    let verdict = |c: &ScheduleConfig, q: [f64; 6], action: [f64; 7]| {
        let mut history = StateHistory::new(16, PERIOD_NS);
        history.push(0, kin.forward(&q).into());
        history.push(10 * MS, kin.forward(&q).into());
        let ch = chunk(1, 5 * MS, action);
        let mut plan = Plan::default();
        plan_chunk(
            &ch,
            &history,
            Now::full_speed(10 * MS),
            &ChunkOrder::default(),
            &q,
            c,
            &mut plan,
        )
        .map(|()| ())
        .map_err(|r| (r.reason, r.value))
    };
    let hold = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04];
    // A working pose: wrist pointing down, elbow bent.
    let good = [0.3, -1.2, 1.4, -1.8, -1.57, 0.2];
    assert_eq!(verdict(&c, good, hold), Ok(()));
    // Wrist 3 limited to +-0.5 rad: a yaw of 0.02 rad per action from 0.2 leaves it by the 16th.
    let mut tight = c;
    tight.joint_max_rad[5] = 0.5;
    let (reason, q6) = verdict(&tight, good, [0.0, 0.0, 0.0, 0.0, 0.0, -0.02, 0.04]).unwrap_err();
    assert_eq!(reason, Reason::OutsideJointLimits);
    assert!(q6 > 0.5 && q6 < 0.6, "{q6}");
    // Wrist 2 at 0.05 rad from aligned, elbow at 0.05 rad from stretched: 0.1 rad margin.
    let (reason, s) = verdict(&c, [0.3, -1.2, 1.4, -1.8, 0.05, 0.2], hold).unwrap_err();
    assert_eq!(reason, Reason::NearSingularity);
    assert!((s - 0.05f64.sin()).abs() < 1e-6, "{s}");
    let (reason, _) = verdict(&c, [0.3, -1.2, 0.05, -1.8, -1.57, 0.2], hold).unwrap_err();
    assert_eq!(reason, Reason::NearSingularity);
    // A pose 1.5 m out, beyond the UR5e's 0.85 m reach: no branch reaches it.
    let mut history = StateHistory::new(16, PERIOD_NS);
    let far = TcpPose {
        position_m: DVec3::new(1.5, 0.0, 0.3),
        orientation: DQuat::from_rotation_x(std::f64::consts::PI),
    };
    history.push(0, far.into());
    history.push(10 * MS, far.into());
    let mut plan = Plan::default();
    let r = plan_chunk(
        &chunk(1, 5 * MS, hold),
        &history,
        Now::full_speed(10 * MS),
        &ChunkOrder::default(),
        &good,
        &c,
        &mut plan,
    )
    .unwrap_err();
    assert_eq!((r.reason, r.value), (Reason::Unreachable, 0.0));
}
