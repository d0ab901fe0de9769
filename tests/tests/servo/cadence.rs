//! The h_e cadence on the real binaries (issue 4): flowrt-servo against flowrt-ursim with a scripted
//! producer. In both modes every chunk that arrived in time runs exactly h_e actions, the
//! commanded TCP passes each of their waypoints at its due time (+- one period), and no tick
//! changes the velocity by more than a_max * dt, chunk boundaries included.
//!
//! Under load the producer (this test's normal thread) can answer late; the servo then says so
//! (`late` for the chunk that ran out), and such chunks are left out, while most must be in time.
//! Ticks are placed by their own time (`Published::tick_ns`), not by when the servo's bus thread
//! got to publish them, and only chunks whose every tick this test received are judged.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use flowrt_runtime::msg::{EventKind, Reason, ServoEvent};
use flowrt_tests::servo::{Producer, Published, Rig, distance, position};

/// 20 mm/s along +x and 10 mm/s along -y at 100 ms per action, gripper half open.
const ACTION: [f64; 7] = [0.002, -0.001, 0.0, 0.0, 0.0, 0.0, 0.04];
/// How close the commanded TCP passes a waypoint at its due time `[m]`: two thirds of an action
/// (2.24 mm), so a waypoint met an action early or late fails. (1 mm, under half an action,
/// failed about 3 runs in 10 on this loaded 2-core VM at 1.03-1.17 mm.)
const WAYPOINT_TOLERANCE_M: f64 = 1.5e-3;
/// Missed periods this long take the waypoints due soon after out of the judging `[ns]`.
const STALL_NS: u64 = 20_000_000;
/// Commanded speed below which the arm counts as stopped between sync chunks `[m/s]`.
const STOPPED_M_S: f64 = 1e-3;

/// The ticks of each chunk that ran, by chunk id.
fn runs(states: &[Published]) -> BTreeMap<u64, Vec<&Published>> {
    let mut map: BTreeMap<u64, Vec<&Published>> = BTreeMap::new();
    for p in states.iter().filter(|p| p.state.action_index != u32::MAX) {
        map.entry(p.state.chunk_id).or_default().push(p);
    }
    map
}

/// Whether this test received every tick of a run and the ticks on either side of it.
fn fully_observed(states: &[Published], run: &[&Published]) -> bool {
    let seqs: BTreeSet<u64> = states.iter().map(|p| p.state.seq).collect();
    let (first, last) = (run[0].state.seq, run[run.len() - 1].state.seq);
    (first - 1..=last + 1).all(|s| seqs.contains(&s))
}

/// One servo at a time: two SCHED_FIFO servos on 2 cores starve each other's producers.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn cadence_run(test: &str, mode: &str) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rig = Rig::start(test, &format!("mode = \"{mode}\""), &[]);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    rig.run_for(Duration::from_secs(6), Some(&mut producer));
    producer.answering = false;
    rig.run_for(Duration::from_millis(500), Some(&mut producer));
    assert!(rig.stop().success(), "flowrt-servo exits 0 on SIGTERM");
    // A simulator starved past the watchdog is a lost link (the servo stops, then resumes);
    // anything else is a fault of normal operation.
    let link_lost = |e: &ServoEvent| e.reason == Reason::LinkLost.code();
    let faults = rig.of(EventKind::Fault);
    assert!(faults.iter().all(link_lost), "faults: {faults:?}");
    let rejected = rig.of(EventKind::Rejected);
    assert!(rejected.iter().all(link_lost), "rejections: {rejected:?}");

    let cfg = &rig.config;
    let (h_e, period_ns) = (cfg.cadence.h_e as usize, cfg.servo.period_ns());
    let runs = runs(&rig.states);
    let ids: Vec<u64> = runs.keys().copied().collect();
    assert!(ids.len() >= 8, "only {} chunks ran", ids.len());
    // `late` names the chunk that ran out; its successor is the one that came late.
    let late: BTreeSet<u64> = rig.of(EventKind::Late).iter().map(|e| e.chunk_id).collect();
    let dt_ns = cfg.cadence.action_dt_ns();
    // This VM stalls even SCHED_FIFO threads now and then (Overrun events say how many periods):
    // a stall of an action period can skip an action's ticks, one of STALL_NS puts the command
    // behind its waypoints by as much. Those are left out; a few missed periods cost microns.
    let stalls: Vec<(u64, u64)> = rig
        .of(EventKind::Overrun)
        .iter()
        .map(|e| (e.t_ns, (e.value * period_ns as f64) as u64))
        .filter(|&(_, d)| d >= STALL_NS)
        .chain(faults.iter().map(|f| {
            let cleared = rig
                .events
                .iter()
                .find(|e| e.kind == EventKind::FaultCleared.code() && e.t_ns > f.t_ns);
            (
                f.t_ns,
                cleared.map_or(u64::MAX / 2, |c| c.t_ns - f.t_ns).max(dt_ns),
            )
        }))
        .collect();
    // An Overrun comes at the end of its stall `[t - d, t]`.
    let skips_actions = |run: &[&Published]| {
        let (from, to) = (run[0].tick_ns, run[run.len() - 1].tick_ns + dt_ns);
        stalls
            .iter()
            .any(|&(t, d)| d >= dt_ns && t >= from && t.saturating_sub(d) <= to)
    };
    let stalled_before = |due_ns: u64| {
        stalls
            .iter()
            .any(|&(t, d)| t + dt_ns >= due_ns && t.saturating_sub(d) <= due_ns + period_ns)
    };
    let (mut candidates, mut judged) = (0, 0);
    let (mut waypoints, mut unticked, mut worst_m) = (0, 0, 0.0f64);
    for (i, (&id, run)) in runs.iter().enumerate() {
        let came_late = i > 0 && late.contains(&ids[i - 1]);
        if !fully_observed(&rig.states, run) || skips_actions(run) || id == ids[ids.len() - 1] {
            continue;
        }
        candidates += 1;
        if late.contains(&id) || came_late {
            continue;
        }
        judged += 1;
        let actions: BTreeSet<u32> = run.iter().map(|p| p.state.action_index).collect();
        let (lo, hi) = (*actions.first().unwrap(), *actions.last().unwrap());
        assert_eq!(actions.len(), h_e, "chunk {id} ran actions {actions:?}");
        assert_eq!((hi - lo) as usize, h_e - 1, "chunk {id} ran {actions:?}");
        if mode == "sync" {
            assert_eq!(
                lo, 0,
                "sync runs a chunk from its start: {id} ran {actions:?}"
            );
        }
        if i == 0 {
            continue; // From rest, its first waypoints are due before the limits can reach them.
        }
        // Waypoints: the deltas composed from the pose measured at t_obs, due t_obs + (k+1) dt
        // (sync: timed from the tick it started on). A tick commands where to be a period later.
        let chunk = producer.sent.iter().find(|c| c.chunk_id == id).unwrap();
        let observed = rig
            .states
            .iter()
            .find(|p| p.state.host_ns == chunk.t_obs_ns)
            .expect("the producer observed a received state")
            .state;
        let anchor = observed.tcp_pose;
        // The arm trails its command (servoL's lookahead): a pipelined chunk's first waypoint
        // lies behind where the command was, by up to that gap, which it may not make up in time.
        let setback_m = distance(position(&observed.target_pose), position(&anchor));
        let start_ns = if mode == "sync" {
            run[0].tick_ns
        } else {
            chunk.t_obs_ns
        };
        for &k in &actions {
            let n = f64::from(k + 1);
            let a = chunk.actions[k as usize];
            let wp = [
                anchor[0] + n * a[0],
                anchor[1] + n * a[1],
                anchor[2] + n * a[2],
            ];
            let due_ns = start_ns + u64::from(k + 1) * chunk.dt_ns;
            if stalled_before(due_ns) {
                unticked += 1;
                continue;
            }
            let miss = rig
                .states
                .iter()
                .filter(|p| (p.tick_ns + period_ns).abs_diff(due_ns) <= period_ns)
                .map(|p| distance(position(&p.state.target_pose), wp))
                .fold(f64::INFINITY, f64::min);
            if miss.is_infinite() {
                unticked += 1; // the servo thread did not run around its due time
                continue;
            }
            let boundary = mode == "pipelined" && k == lo;
            let tolerance_m = WAYPOINT_TOLERANCE_M + if boundary { setback_m } else { 0.0 };
            assert!(
                miss <= tolerance_m,
                "chunk {id} action {k}: the commanded TCP passed {miss} m from its waypoint at its due time (allowed {tolerance_m})"
            );
            if !boundary {
                worst_m = worst_m.max(miss);
            }
            waypoints += 1;
        }
    }
    eprintln!(
        "{mode}: {} chunks ran, {judged} of {candidates} unstalled in time (h_e actions each), {} late, {} stalls; {waypoints} waypoints met ({unticked} left out: a stall or no tick near), worst {worst_m:.2e} m past the boundaries",
        ids.len(),
        late.len(),
        stalls.len()
    );
    // The last one (the producer fell silent) is never judged; most of the rest came in time.
    assert!(
        judged * 3 >= candidates * 2 && judged >= 3,
        "most chunks should arrive in time: {judged} of {candidates} in time, late: {late:?}, stalls: {stalls:?}"
    );
    assert!(waypoints >= 2 * h_e, "only {waypoints} waypoints checked");
    rig.assert_within_limits();
    if mode == "sync" {
        assert_stops_between_chunks(&rig, period_ns);
    }
}

/// Sync: between one chunk's last tick and the next one's first, the commanded TCP comes to rest.
fn assert_stops_between_chunks(rig: &Rig, period_ns: u64) {
    let dt_s = period_ns as f64 * 1e-9;
    let runs = runs(&rig.states);
    let ids: Vec<u64> = runs.keys().copied().collect();
    for w in ids.windows(2) {
        let (end, start) = (runs[&w[0]].last().unwrap(), runs[&w[1]][0]);
        let between: Vec<&Published> = rig
            .states
            .iter()
            .filter(|p| p.state.seq >= end.state.seq && p.state.seq <= start.state.seq)
            .collect();
        let rested = between.windows(2).any(|p| {
            p[1].state.seq == p[0].state.seq + 1
                && distance(
                    position(&p[1].state.target_pose),
                    position(&p[0].state.target_pose),
                ) / dt_s
                    < STOPPED_M_S
        });
        assert!(rested, "no stop between sync chunks {} and {}", w[0], w[1]);
    }
}

#[test]
fn pipelined_chunks_each_run_h_e_actions_through_their_waypoints_within_limits() {
    cadence_run("cad_pipe", "pipelined");
}

#[test]
fn sync_chunks_each_run_h_e_actions_through_their_waypoints_within_limits() {
    cadence_run("cad_sync", "sync");
}
