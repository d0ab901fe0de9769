//! flowrt-servo against flowrt-ursim with a scripted producer (issue 4): bad chunks are rejected
//! with their reason while motion goes on within the limits (velocity never steps by more than
//! a_max * dt); a silent producer ends in a stop from which a fresh chunk resumes without a jump.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::msg::{EventKind, Reason, ServoEvent};
use flowrt_runtime::time::now_ns;
use flowrt_tests::servo::{Producer, Rig, distance, position, velocities};

/// 20 mm/s along +x and 10 mm/s along -y at 100 ms per action, gripper half open.
const ACTION: [f64; 7] = [0.002, -0.001, 0.0, 0.0, 0.0, 0.0, 0.04];

/// Action indices executed per chunk id, from `robot/state`.
fn executed(rig: &Rig) -> BTreeMap<u64, BTreeSet<u32>> {
    let mut map: BTreeMap<u64, BTreeSet<u32>> = BTreeMap::new();
    for p in rig
        .states
        .iter()
        .filter(|p| p.state.action_index != u32::MAX)
    {
        map.entry(p.state.chunk_id)
            .or_default()
            .insert(p.state.action_index);
    }
    map
}

#[test]
fn bad_chunks_are_rejected_with_their_reason_while_motion_goes_on() {
    let mut rig = Rig::start("rejects", "", &[]);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    rig.run_for(Duration::from_secs(1), Some(&mut producer));
    let dt_ns = rig.config.cadence.action_dt_ns();
    let with = |k: usize, i: usize, v: f64| {
        let mut a = ACTION;
        a[i] = v;
        (k, a)
    };
    // (action index to spoil, the spoilt action, the reason expected)
    let cases: [((usize, [f64; 7]), Reason); 4] = [
        (with(3, 0, f64::NAN), Reason::NonFinite),
        (with(5, 4, f64::INFINITY), Reason::NonFinite),
        (with(2, 1, -0.2), Reason::StepTooLarge),
        (with(0, 2, 0.0), Reason::OutsideWorkspace),
    ];
    let mut expected: Vec<(u64, Reason)> = Vec::new();
    for ((k, spoilt), reason) in cases {
        let t_obs = rig.newest().host_ns;
        let mut c = producer.chunk(t_obs, dt_ns, ACTION);
        c.actions[k] = spoilt;
        if reason == Reason::OutsideWorkspace {
            // Steps within the limits that climb out of the box (z <= 0.6 m) by the chunk's end.
            let n = c.len();
            for a in &mut c.actions[..n] {
                a[2] = 0.029;
            }
        }
        expected.push((c.chunk_id, reason));
        producer.publish(&rig, c);
        rig.run_for(Duration::from_millis(300), Some(&mut producer));
    }
    let stale = producer.chunk(now_ns() - 2_000_000_000, dt_ns, ACTION);
    expected.push((stale.chunk_id, Reason::TooOld));
    producer.publish(&rig, stale);
    rig.run_for(Duration::from_millis(300), Some(&mut producer));
    // The newest accepted chunk again: not newer than itself (same request, same observation).
    let newest_accepted = rig.of(EventKind::Accepted).last().unwrap().chunk_id;
    let old = *producer
        .sent
        .iter()
        .find(|c| c.chunk_id == newest_accepted)
        .unwrap();
    expected.push((old.chunk_id, Reason::OutOfOrder));
    producer.publish(&rig, old);
    rig.run_for(Duration::from_secs(1), Some(&mut producer));
    assert!(rig.stop().success());

    let rejected: Vec<(u64, Reason)> = rig
        .of(EventKind::Rejected)
        .iter()
        .map(|e: &ServoEvent| (e.chunk_id, Reason::try_from(e.reason).unwrap()))
        .collect();
    assert_eq!(rejected, expected);
    assert!(rig.of(EventKind::Fault).is_empty());
    assert!(
        !rig.has(EventKind::Starved),
        "motion stopped: {:?}",
        rig.kinds()
    );
    rig.assert_within_limits();
    // The good chunks kept coming and ran.
    let after = expected[0].0;
    assert!(executed(&rig).keys().filter(|&&id| id > after).count() >= 5);
}

#[test]
fn a_silent_producer_ends_in_a_stop_and_a_fresh_chunk_resumes_without_a_jump() {
    let mut rig = Rig::start("silent", "", &[]);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    rig.run_for(Duration::from_secs(2), Some(&mut producer));
    producer.answering = false;
    rig.until(
        Duration::from_secs(5),
        "starved",
        Some(&mut producer),
        |r| r.has(EventKind::Starved),
    );
    rig.run_for(Duration::from_millis(800), Some(&mut producer));
    let dt_s = rig.config.servo.period_ns() as f64 * 1e-9;
    let stopped_at = rig.states.len();
    let v = velocities(&rig.states[stopped_at - 50..], dt_s);
    assert!(
        v.iter().all(|(_, v)| distance(*v, [0.0; 3]) < 1e-9),
        "still moving after starving: {:?}",
        v.last()
    );
    let at_rest = TcpPose::from_ur(rig.newest().target_pose);
    producer.answering = true;
    rig.until(
        Duration::from_secs(5),
        "resumed",
        Some(&mut producer),
        |r| r.has(EventKind::Resumed),
    );
    rig.run_for(Duration::from_secs(1), Some(&mut producer));
    assert!(rig.stop().success());

    let kinds = rig.kinds();
    let at = |k: EventKind| kinds.iter().position(|&x| x == k).unwrap();
    assert!(at(EventKind::Late) < at(EventKind::Starved), "{kinds:?}");
    assert!(at(EventKind::Starved) < at(EventKind::Resumed), "{kinds:?}");
    // No jump: the first commanded poses after the resume start from the rest pose.
    let first_after = rig.states[stopped_at..]
        .iter()
        .find(|p| p.state.action_index != u32::MAX)
        .expect("motion resumed");
    let jump = distance(
        position(&first_after.state.target_pose),
        at_rest.position_m.to_array(),
    );
    assert!(jump < 1e-3, "the resume jumped {jump} m");
    rig.assert_within_limits();
}
