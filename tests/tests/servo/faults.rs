//! flowrt-servo against flowrt-ursim's fault injection (issue 4): a protective stop stops the
//! commanding, is published as a fault and refuses motion until it is cleared through the
//! dashboard and a fresh chunk arrives; a closed RTDE connection is reconnected with backoff and
//! motion resumes only after fresh state.

use std::time::{Duration, Instant};

use flowrt_runtime::msg::{EventKind, Reason};
use flowrt_runtime::rtde::dashboard::{Dashboard, DashboardError};
use flowrt_tests::servo::{Producer, Rig};

const ACTION: [f64; 7] = [0.002, -0.001, 0.0, 0.0, 0.0, 0.0, 0.04];

fn fault_reasons(rig: &Rig) -> Vec<Reason> {
    rig.of(EventKind::Fault)
        .iter()
        .map(|e| Reason::try_from(e.reason).unwrap())
        .collect()
}

/// Position in `rig.events` of the first event of `kind` after index `from`.
fn first_after(rig: &Rig, from: usize, kind: EventKind) -> usize {
    rig.events[from..]
        .iter()
        .position(|e| e.kind == kind.code())
        .map(|i| i + from)
        .unwrap_or_else(|| panic!("no {kind:?} after event {from}: {:?}", rig.kinds()))
}

/// Whether a tick after the event at index `at` tracked a waypoint.
fn moving_after(rig: &Rig, at: usize) -> bool {
    let t = rig.events[at].t_ns;
    rig.states
        .iter()
        .any(|p| p.tick_ns > t && p.state.action_index != u32::MAX)
}

#[test]
fn a_protective_stop_holds_motion_until_unlocked_and_a_fresh_chunk_arrives() {
    let mut rig = Rig::start("pstop", "", &["--unlock-delay-s", "0.3"]);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    rig.run_for(Duration::from_millis(1500), Some(&mut producer));
    assert!(moving_after(&rig, 0), "no motion before the stop");
    assert_eq!(rig.sim.control("protective-stop"), "ok");
    rig.until(
        Duration::from_secs(5),
        "the fault",
        Some(&mut producer),
        |r| r.has(EventKind::Fault),
    );
    let fault_at = first_after(&rig, 0, EventKind::Fault);
    // Chunks offered while stopped are refused with the stop's reason, nothing moves.
    let dt_ns = rig.config.cadence.action_dt_ns();
    let c = producer.chunk(rig.newest().host_ns, dt_ns, ACTION);
    let refused_id = c.chunk_id;
    producer.publish(&rig, c);
    rig.run_for(Duration::from_millis(500), Some(&mut producer));
    let refused = rig.of(EventKind::Rejected);
    assert!(
        refused
            .iter()
            .any(|e| e.chunk_id == refused_id && e.reason == Reason::ProtectiveStop.code()),
        "{refused:?}"
    );
    let held_from = rig.events[fault_at].t_ns;
    assert!(
        rig.states
            .iter()
            .filter(|p| p.tick_ns > held_from)
            .all(|p| p.state.action_index == u32::MAX && p.state.target_pose == p.state.tcp_pose),
        "the servo commanded motion while protective stopped"
    );

    let mut dash = Dashboard::connect(rig.sim.dashboard, Duration::from_secs(2)).unwrap();
    let end = Instant::now() + Duration::from_secs(5);
    loop {
        match dash.unlock_protective_stop() {
            Ok(()) => break,
            Err(DashboardError::Refused { answer, .. })
                if answer.starts_with("Cannot unlock") && Instant::now() < end =>
            {
                rig.run_for(Duration::from_millis(50), Some(&mut producer));
            }
            Err(e) => panic!("unlocking failed: {e}"),
        }
    }
    rig.until(
        Duration::from_secs(10),
        "the fault clearing",
        Some(&mut producer),
        |r| r.has(EventKind::FaultCleared),
    );
    let cleared_at = first_after(&rig, fault_at, EventKind::FaultCleared);
    rig.until(
        Duration::from_secs(5),
        "resumed",
        Some(&mut producer),
        |r| r.has(EventKind::Resumed),
    );
    let resumed_at = first_after(&rig, cleared_at, EventKind::Resumed);
    let accepted = first_after(&rig, cleared_at, EventKind::Accepted);
    assert!(accepted <= resumed_at);
    assert!(
        rig.events[accepted].chunk_id > refused_id,
        "a chunk from before the clearing ran"
    );
    rig.run_for(Duration::from_millis(500), Some(&mut producer));
    assert!(moving_after(&rig, resumed_at), "no motion after resuming");
    assert!(rig.stop().success());
    // The stop, then (once unlocked) the program restart it needed.
    assert_eq!(fault_reasons(&rig)[0], Reason::ProtectiveStop);
    assert!(
        fault_reasons(&rig)
            .iter()
            .all(|r| matches!(r, Reason::ProtectiveStop | Reason::RobotNotRunning)),
        "{:?}",
        fault_reasons(&rig)
    );
}

#[test]
fn a_closed_link_is_reconnected_with_backoff_and_motion_resumes_on_fresh_state() {
    let mut rig = Rig::start("linkloss", "", &[]);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    rig.run_for(Duration::from_millis(1500), Some(&mut producer));
    assert_eq!(rig.sim.control("refuse on"), "ok");
    assert_eq!(rig.sim.control("close"), "ok");
    rig.until(
        Duration::from_secs(5),
        "the link fault",
        Some(&mut producer),
        |r| r.has(EventKind::Fault),
    );
    let fault_at = first_after(&rig, 0, EventKind::Fault);
    assert_eq!(rig.events[fault_at].reason, Reason::LinkLost.code());
    rig.run_for(Duration::from_millis(700), Some(&mut producer));
    // While refused, the servo publishes nothing from the dead link and keeps trying.
    assert!(!rig.has(EventKind::FaultCleared));
    let refused = rig.sim.counter("refused");
    assert!(refused >= 2, "{refused} reconnect attempts while refused");
    assert_eq!(rig.sim.control("refuse off"), "ok");
    rig.until(
        Duration::from_secs(10),
        "the fault clearing",
        Some(&mut producer),
        |r| r.has(EventKind::FaultCleared),
    );
    let cleared_at = first_after(&rig, fault_at, EventKind::FaultCleared);
    // Backoff: attempts double, so 700 ms of refusals take few of them.
    assert!(refused <= 8, "{refused} attempts in 700 ms is no backoff");
    rig.until(
        Duration::from_secs(5),
        "resumed",
        Some(&mut producer),
        |r| r.has(EventKind::Resumed),
    );
    let resumed_at = first_after(&rig, cleared_at, EventKind::Resumed);
    rig.run_for(Duration::from_millis(500), Some(&mut producer));
    assert!(moving_after(&rig, resumed_at));
    // Fresh state: the states after the clearing come from the new session.
    let t = rig.events[cleared_at].t_ns;
    let first = rig.states.iter().find(|p| p.tick_ns >= t).unwrap();
    assert!(
        first.state.host_ns > rig.events[fault_at].t_ns,
        "state from before the fault"
    );
    assert!(rig.stop().success());
}
