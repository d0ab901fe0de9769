//! Fault injection (issue 9): a misbehaving policy. A test producer on `actions` sends the real
//! flowrt-servo (against flowrt-ursim) every kind of bad chunk, first one at a time, then as a
//! flood of about 1000 chunks/s, between the valid chunks a scripted policy answers the servo's
//! requests with. Each bad chunk must be rejected whole with its reason, no valid one may be
//! rejected, and the arm must keep moving smoothly on the valid ones (no fault, no starvation,
//! no velocity step beyond a_max * dt); what the flood costs (chunks the servo's queue overwrote,
//! missed periods) is counted and printed. `servo_motion.rs` pins six of these reasons during
//! motion; this adds the other five and the flood.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use flowrt_runtime::msg::{ActionChunk, CONTRACT_VERSION, EventKind, Reason};
use flowrt_runtime::time::now_ns;
use flowrt_tests::fault::{Reaction, STREAM_ACTION, moving_rig, one_at_a_time};
use flowrt_tests::servo::{Observer, Producer};

/// Every way the test producer spoils a chunk, with the reason it must be rejected for.
const SPOILS: [(&str, Reason); 11] = [
    ("NaN", Reason::NonFinite),
    ("infinity", Reason::NonFinite),
    ("huge step", Reason::StepTooLarge),
    ("out of the workspace", Reason::OutsideWorkspace),
    ("gripper out of range", Reason::GripperOutOfRange),
    ("stale", Reason::TooOld),
    ("answering no request of this servo", Reason::OutOfOrder),
    ("too short", Reason::BadLength),
    ("wrong period", Reason::WrongPeriod),
    ("observed in the future", Reason::NoStateAtObs),
    ("other contract", Reason::ContractMismatch),
];

/// A chunk observed now, spoilt by `SPOILS[which]`.
fn spoilt(producer: &mut Producer, rig: &Observer, which: usize) -> ActionChunk {
    let dt_ns = rig.config.cadence.action_dt_ns();
    let mut c = producer.chunk(rig.newest().host_ns, dt_ns, STREAM_ACTION);
    match which {
        0 => c.actions[3][0] = f64::NAN,
        1 => c.actions[5][4] = f64::INFINITY,
        2 => c.actions[2][1] = -0.2,
        // Steps within the limits that climb out of the box (z <= 0.6 m) by the chunk's end.
        3 => {
            let n = c.len();
            c.actions[..n].iter_mut().for_each(|a| a[2] = 0.029);
        }
        4 => c.actions[7][6] = 0.5,
        5 => c.t_obs_ns = now_ns() - 2_000_000_000,
        // An answer to a request the servo never made (a predecessor's, or garbage).
        6 => c.timing.request_seq = u64::MAX,
        7 => c.len = 2,
        8 => c.dt_ns = dt_ns / 2,
        9 => c.t_obs_ns = now_ns() + 1_000_000_000,
        _ => c.contract = CONTRACT_VERSION + 1,
    }
    c
}

/// The servo's verdict on each chunk id it saw: accepted, or rejected with a reason.
fn verdicts(rig: &Observer) -> HashMap<u64, Option<Reason>> {
    let mut v = HashMap::new();
    for e in &rig.events {
        let reason = Reason::try_from(e.reason).ok();
        match EventKind::try_from(e.kind) {
            Ok(EventKind::Accepted) => v.insert(e.chunk_id, None),
            Ok(EventKind::Rejected) => v.insert(e.chunk_id, reason),
            _ => None,
        };
    }
    v
}

/// Publish time of each chunk sent, by id.
fn sent_at(producer: &Producer) -> HashMap<u64, u64> {
    producer
        .sent
        .iter()
        .map(|c| (c.chunk_id, c.timing.end_ns))
        .collect()
}

/// The budget of a verdict "in the next servo tick": the bus thread's drain period, then the
/// servo's period `[ns]`.
fn verdict_budget_ns(o: &Observer) -> u64 {
    flowrt_servo::BUS_DRAIN_PERIOD.as_nanos() as u64 + o.config.servo.period_ns()
}

/// What this run's scheduling added to a verdict between `from_ns` and `to_ns`, measured: the
/// bus thread's longest lag behind a tick in publishing its state (the same normal-priority
/// thread hands the chunks in) and the servo's longest overrun `[ns]`.
fn verdict_allowance_ns(o: &Observer, from_ns: u64, to_ns: u64) -> u64 {
    let period_ns = o.config.servo.period_ns() as f64;
    let bus_ns = o
        .states
        .iter()
        .filter(|p| p.tick_ns >= from_ns && p.tick_ns <= to_ns)
        .map(|p| p.publish_ns.saturating_sub(p.tick_ns))
        .max()
        .unwrap_or(0);
    let overrun_ns = o
        .of(EventKind::Overrun)
        .iter()
        .filter(|e| e.t_ns >= from_ns && e.t_ns <= to_ns)
        .map(|e| (e.value * period_ns) as u64)
        .max()
        .unwrap_or(0);
    bus_ns + overrun_ns
}

/// Fault: a policy sends one chunk of each bad kind (NaN, infinity, a huge step, a waypoint out
/// of the workspace, a gripper target out of range, stale, answering a request the servo never
/// made, too short, the wrong period, observed in the future, another contract version), 150 ms
/// apart, between valid chunks.
/// Expected: each rejected with its reason, every valid chunk accepted, no fault, no
/// starvation, velocity continuous. Measures: chunk published -> `Rejected` (the slowest).
#[test]
fn every_kind_of_bad_chunk_is_rejected_with_its_reason_while_the_arm_moves_on() {
    let _one = one_at_a_time();
    let (mut rig, mut producer, _watch) = moving_rig("bad_chunks", &[]);
    let mut expected = Vec::new();
    for (which, &(what, reason)) in SPOILS.iter().enumerate() {
        let c = spoilt(&mut producer, &rig, which);
        expected.push((c.chunk_id, what, reason));
        producer.publish(&rig, c);
        rig.run_for(Duration::from_millis(150), Some(&mut producer));
    }
    rig.run_for(Duration::from_millis(500), Some(&mut producer));
    assert!(rig.stop().success());

    let v = verdicts(&rig);
    let sent = sent_at(&producer);
    let mut slowest_ns = 0;
    let budget_ns = verdict_budget_ns(&rig);
    let mut allowance_ns = 0;
    for &(id, what, reason) in &expected {
        assert_eq!(v.get(&id), Some(&Some(reason)), "the {what} chunk {id}");
        let rejected = rig.of(EventKind::Rejected);
        let at = rejected.iter().find(|e| e.chunk_id == id).unwrap().t_ns;
        let took_ns = at.saturating_sub(sent[&id]);
        let allowed_ns = verdict_allowance_ns(&rig, sent[&id], at);
        assert!(
            took_ns <= budget_ns + allowed_ns,
            "the {what} chunk's verdict took {:.2} ms: budget {:.2} ms + {:.2} ms measured",
            took_ns as f64 * 1e-6,
            budget_ns as f64 * 1e-6,
            allowed_ns as f64 * 1e-6
        );
        slowest_ns = slowest_ns.max(took_ns);
        allowance_ns = allowance_ns.max(allowed_ns);
    }
    let bad: Vec<u64> = expected.iter().map(|e| e.0).collect();
    for id in sent.keys().filter(|id| !bad.contains(id)) {
        assert_eq!(v.get(id), Some(&None), "valid chunk {id}");
    }
    assert!(
        !rig.has(EventKind::Fault) && !rig.has(EventKind::Starved),
        "{:?}",
        rig.kinds()
    );
    rig.assert_within_limits();
    Reaction::new(
        "misbehaving policy: NaN, inf, huge step, out of workspace, gripper, stale, answering no request, short, wrong dt, future, contract",
        "faults/policy.rs: every_kind_of_bad_chunk_is_rejected_with_its_reason_while_the_arm_moves_on",
    )
    .expected("each chunk rejected whole with its reason in the next servo tick; motion continues on the valid chunks")
    .measured(0, slowest_ns)
    .budget(budget_ns)
    .allowance(allowance_ns)
    .append();
}

/// Fault: a policy floods `actions` with bad chunks of every kind at about 1000/s for 3 s, while
/// the valid answers to the servo's requests keep coming between them. Expected: every bad chunk
/// the servo sees rejected with its reason, no valid one rejected, no fault, no starvation, the
/// arm keeps moving within its limits, the servo keeps ticking and stops cleanly. Counts: chunks
/// sent, seen, lost to the queue's overflow, valid ones lost, missed periods. Measures: the
/// slowest chunk published -> verdict during the flood.
#[test]
fn a_flood_of_bad_chunks_neither_starves_the_servo_nor_stops_the_arm() {
    let _one = one_at_a_time();
    let (mut rig, mut producer, _watch) = moving_rig("flood", &[]);
    let flood_from = now_ns();
    let ticks_before = rig.newest().seq;
    let (start, mut bad) = (Instant::now(), HashMap::new());
    for n in 0.. {
        if start.elapsed() >= Duration::from_secs(3) {
            break;
        }
        rig.pump();
        producer.step(&rig);
        let which = n % SPOILS.len();
        let c = spoilt(&mut producer, &rig, which);
        bad.insert(c.chunk_id, SPOILS[which].1);
        producer.publish(&rig, c);
        std::thread::sleep(Duration::from_micros(900));
    }
    let flood_s = start.elapsed().as_secs_f64();
    let flood_to = now_ns();
    let ticks = rig.newest().seq - ticks_before;
    rig.run_for(Duration::from_secs(1), Some(&mut producer));
    assert!(rig.stop().success(), "the servo did not stop cleanly");

    let v = verdicts(&rig);
    let sent = sent_at(&producer);
    for (id, reason) in &bad {
        if let Some(verdict) = v.get(id) {
            assert_eq!(verdict, &Some(*reason), "bad chunk {id}");
        }
    }
    let valid: Vec<u64> = sent
        .keys()
        .filter(|id| !bad.contains_key(id))
        .copied()
        .collect();
    let seen = sent.keys().filter(|id| v.contains_key(id)).count();
    let valid_lost = valid.iter().filter(|id| !v.contains_key(id)).count();
    // Reported, not held to the next-tick budget: in a flood a chunk also waits behind the
    // others in the topic's queue and the bus thread's round (5.5 ms seen against 2.5 + 2.4).
    let latency_ns = rig
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Accepted.code() || e.kind == EventKind::Rejected.code())
        .filter_map(|e| Some(e.t_ns.saturating_sub(*sent.get(&e.chunk_id)?)))
        .max()
        .unwrap_or(0);
    let missed: f64 = rig
        .of(EventKind::Overrun)
        .iter()
        .filter(|e| e.t_ns > flood_from && e.t_ns < flood_to)
        .map(|e| e.value)
        .sum();
    println!(
        "flood: {} chunks in {flood_s:.2} s ({:.0}/s), {seen} seen by the servo, {} lost to its queue, {valid_lost} of {} valid ones lost; {ticks} ticks, {missed} missed periods; slowest verdict {:.1} ms",
        sent.len(),
        sent.len() as f64 / flood_s,
        sent.len() - seen,
        valid.len(),
        latency_ns as f64 * 1e-6
    );
    Reaction::new(
        "misbehaving policy: flood of ~1000 bad chunks/s",
        "faults/policy.rs: a_flood_of_bad_chunks_neither_starves_the_servo_nor_stops_the_arm",
    )
    .expected("bad chunks rejected with their reasons, valid ones executed, no fault, no starvation; reaction = slowest verdict")
    .measured(0, latency_ns)
    .append();
    // The servo gives every queued chunk a verdict each tick; only a stall longer than its
    // queue (topic::ACTIONS.buffer chunks) could overwrite a valid one.
    assert_eq!(
        valid_lost,
        0,
        "the flood cost {valid_lost} of {} valid chunks (its queue overwrote them)",
        valid.len()
    );
    for id in &valid {
        assert_ne!(
            v.get(id).map(|r| r.is_some()),
            Some(true),
            "valid chunk {id} was rejected: {:?}",
            v[id]
        );
    }
    assert!(
        !rig.has(EventKind::Fault) && !rig.has(EventKind::Starved),
        "the flood stopped the arm: {:?}",
        rig.kinds()
    );
    let during: Vec<_> = rig
        .states
        .iter()
        .filter(|p| p.publish_ns > flood_from && p.publish_ns < flood_to)
        .collect();
    assert!(
        during.iter().any(|p| p.state.action_index != u32::MAX),
        "no action executed during the flood"
    );
    rig.assert_within_limits();
}
