//! Fault injection (issue 9): stops raised by the controller itself. flowrt-ursim's control
//! channel raises a protective stop or an emergency stop while the real flowrt-servo executes a
//! scripted chunk stream; the servo must stop commanding, report a `Fault` with the stop's reason
//! and resume only once the stop is cleared and a fresh chunk arrives. The holding and resuming
//! after a protective stop is pinned in `servo_faults.rs`; here: the e-stop's whole cycle and the
//! reaction time of both (fault injected -> `Fault` published and the arm at rest on the
//! controller), appended to `target/fault-reactions.jsonl`.

use std::time::Duration;

use flowrt_runtime::msg::{EventKind, Reason};
use flowrt_runtime::rtde::dashboard::Dashboard;
use flowrt_runtime::time::now_ns;
use flowrt_tests::fault::{ArmWatch, Reaction, first_after, moving_after};
use flowrt_tests::servo::{Producer, Rig};

const ACTION: [f64; 7] = [0.002, -0.001, 0.0, 0.0, 0.0, 0.0, 0.04];

/// Fault: `estop` on the controller mid-motion (the arm is powered off), later released.
/// Expected: `Fault(EmergencyStop)` and the arm at rest; chunks refused with `EmergencyStop`;
/// after the release the arm stays still (`Fault(RobotNotRunning)`: powered off) until it is
/// powered on and its brakes released, the servo restarts its program, clears the fault and moves
/// again only on a chunk newer than the refused one. Measures: e-stop -> `Fault` and -> at rest.
#[test]
fn an_emergency_stop_holds_the_arm_until_released_powered_on_and_a_fresh_chunk_arrives() {
    let mut rig = Rig::start("estop", "", &[]);
    let watch = ArmWatch::start(rig.sim.control);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    rig.run_for(Duration::from_millis(1500), Some(&mut producer));
    assert!(moving_after(&rig, 0), "no motion before the e-stop");

    let t0 = now_ns();
    assert_eq!(rig.sim.control("estop"), "ok");
    rig.until(
        Duration::from_secs(5),
        "the e-stop fault",
        Some(&mut producer),
        |r| r.has(EventKind::Fault),
    );
    let fault_at = first_after(&rig, 0, EventKind::Fault).expect("the event");
    assert_eq!(rig.events[fault_at].reason, Reason::EmergencyStop.code());
    let rest_ns = watch.at_rest_after(t0, Duration::from_secs(5));
    Reaction::new("controller emergency stop", "fault_robot_stop::an_emergency_stop_holds_the_arm_until_released_powered_on_and_a_fresh_chunk_arrives")
        .expected("Fault(EmergencyStop) in the tick that reads it; arm at rest (controller-side stop)")
        .measured(t0, rig.events[fault_at].t_ns.max(rest_ns))
        .append();

    // Stopped: an offered chunk is refused with the stop's reason and nothing is commanded.
    let dt_ns = rig.config.cadence.action_dt_ns();
    let c = producer.chunk(rig.newest().host_ns, dt_ns, ACTION);
    let refused_id = c.chunk_id;
    producer.publish(&rig, c);
    rig.run_for(Duration::from_millis(400), Some(&mut producer));
    assert!(
        rig.of(EventKind::Rejected)
            .iter()
            .any(|e| e.chunk_id == refused_id && e.reason == Reason::EmergencyStop.code()),
        "the chunk offered during the e-stop was not refused with EmergencyStop: {:?}",
        rig.kinds()
    );

    // Released but powered off: still nothing moves, and the servo says why.
    assert_eq!(rig.sim.control("estop-release"), "ok");
    rig.until(
        Duration::from_secs(5),
        "the powered-off fault",
        Some(&mut producer),
        |r| {
            r.of(EventKind::Fault)
                .iter()
                .any(|e| e.reason == Reason::RobotNotRunning.code())
        },
    );
    rig.run_for(Duration::from_millis(500), Some(&mut producer));
    assert!(
        !rig.has(EventKind::FaultCleared),
        "the fault cleared while powered off"
    );
    let held_from = rig.events[fault_at].t_ns;
    assert!(
        rig.states
            .iter()
            .filter(|p| p.publish_ns > held_from)
            .all(|p| p.state.action_index == u32::MAX),
        "the servo commanded motion during or after the e-stop before power-on"
    );

    let mut dash = Dashboard::connect(rig.sim.dashboard, Duration::from_secs(2)).unwrap();
    dash.power_on().expect("power on after the release");
    dash.brake_release().expect("brake release");
    rig.until(
        Duration::from_secs(15),
        "the fault clearing (program restarted)",
        Some(&mut producer),
        |r| r.has(EventKind::FaultCleared),
    );
    let cleared_at =
        first_after(&rig, rig.events[fault_at].t_ns, EventKind::FaultCleared).expect("the event");
    rig.until(
        Duration::from_secs(5),
        "resumed",
        Some(&mut producer),
        |r| r.has(EventKind::Resumed),
    );
    let resumed_at =
        first_after(&rig, rig.events[cleared_at].t_ns - 1, EventKind::Resumed).expect("the event");
    let accepted =
        first_after(&rig, rig.events[cleared_at].t_ns - 1, EventKind::Accepted).expect("the event");
    assert!(accepted <= resumed_at);
    assert!(
        rig.events[accepted].chunk_id > refused_id,
        "a chunk from before the release ran"
    );
    rig.run_for(Duration::from_millis(500), Some(&mut producer));
    assert!(
        moving_after(&rig, rig.events[resumed_at].t_ns),
        "no motion after resuming"
    );
    assert!(rig.stop().success());
}

/// Fault: a protective stop on the controller mid-motion. Expected: `Fault(ProtectiveStop)` and
/// the arm at rest (holding until unlock + fresh chunk: `servo_faults.rs`). Measures: stop ->
/// `Fault` and -> at rest.
#[test]
fn a_protective_stop_stops_the_arm_and_is_reported() {
    let mut rig = Rig::start("pstop_reaction", "", &[]);
    let watch = ArmWatch::start(rig.sim.control);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    rig.run_for(Duration::from_millis(1500), Some(&mut producer));
    assert!(moving_after(&rig, 0), "no motion before the stop");
    let t0 = now_ns();
    assert_eq!(rig.sim.control("protective-stop"), "ok");
    rig.until(
        Duration::from_secs(5),
        "the fault",
        Some(&mut producer),
        |r| r.has(EventKind::Fault),
    );
    let fault_at = first_after(&rig, 0, EventKind::Fault).expect("the event");
    assert_eq!(rig.events[fault_at].reason, Reason::ProtectiveStop.code());
    let rest_ns = watch.at_rest_after(t0, Duration::from_secs(5));
    rig.run_for(Duration::from_millis(300), Some(&mut producer));
    let t = rig.events[fault_at].t_ns;
    assert!(
        rig.states
            .iter()
            .filter(|p| p.publish_ns > t)
            .all(|p| p.state.action_index == u32::MAX),
        "the servo commanded motion while protective stopped"
    );
    Reaction::new(
        "controller protective stop",
        "fault_robot_stop::a_protective_stop_stops_the_arm_and_is_reported",
    )
    .expected("Fault(ProtectiveStop) in the tick that reads it; arm at rest (controller-side stop)")
    .measured(t0, t.max(rest_ns))
    .append();
    assert!(rig.stop().success());
}
