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
use flowrt_tests::fault::{
    ArmWatch, Reaction, STREAM_ACTION, assert_held_after, braking_ns, faulted, first_after,
    moving_rig, one_at_a_time, resumes_after, worst_wake_up_ns,
};
use flowrt_tests::servo::Rig;
use flowrt_ursim::controller::SAFETY_STOP_DECEL_RAD_S2;

/// Asserts a controller-side stop against its budget once the servo has exited (its summary
/// holds the worst wake-up) and appends `reaction`: `Fault` in the tick that first read the
/// stopped state (within a period of its receive time), the arm at rest within two periods and
/// the braking the controller's stop deceleration allows from the joint speeds measured at the
/// injection `t0_ns`. On top, only what this run measured: the servo's worst wake-up and twice
/// the longest gap between the test's controller polls.
fn assert_stop_budget(
    rig: &Rig,
    watch: &ArmWatch,
    t0_ns: u64,
    fault_ns: u64,
    rest_ns: u64,
    reaction: Reaction,
) {
    let period_ns = rig.config.servo.period_ns();
    let normal = flowrt_runtime::rtde::modes::SafetyMode::Normal.code();
    let read_ns = rig
        .states
        .iter()
        .map(|p| p.state)
        .filter(|s| s.host_ns >= t0_ns && s.safety_mode != normal)
        .map(|s| s.host_ns)
        .min()
        .expect("a state that read the stop");
    let wake_ns = worst_wake_up_ns(&rig.summary);
    let ms = |ns: u64| ns as f64 * 1e-6;
    assert!(
        fault_ns.saturating_sub(read_ns) <= period_ns + wake_ns,
        "Fault {:.1} ms after the stopped state was read: budget one period + worst wake-up {:.1} ms",
        ms(fault_ns.saturating_sub(read_ns)),
        ms(wake_ns)
    );
    let budget_ns = 2 * period_ns + braking_ns(rig, t0_ns, SAFETY_STOP_DECEL_RAD_S2);
    let poll_gap_ns = watch.max_poll_gap_ns(t0_ns, rest_ns);
    assert!(
        rest_ns - t0_ns <= budget_ns + wake_ns + 2 * poll_gap_ns,
        "at rest {:.1} ms after the stop: budget {:.1} ms + worst wake-up {:.1} ms + 2 x poll gap {:.1} ms",
        ms(rest_ns - t0_ns),
        ms(budget_ns),
        ms(wake_ns),
        ms(poll_gap_ns)
    );
    reaction
        .measured(t0_ns, fault_ns.max(rest_ns))
        .budget(budget_ns)
        .allowance(wake_ns + 2 * poll_gap_ns)
        .append();
}

/// Fault: `estop` on the controller mid-motion (the arm is powered off), later released.
/// Expected: `Fault(EmergencyStop)` and the arm at rest; chunks refused with `EmergencyStop`;
/// after the release the arm stays still (`Fault(RobotNotRunning)`: powered off) until it is
/// powered on and its brakes released, the servo restarts its program, clears the fault and moves
/// again only on a chunk newer than the refused one. Measures: e-stop -> `Fault` and -> at rest.
#[test]
fn an_emergency_stop_holds_the_arm_until_released_powered_on_and_a_fresh_chunk_arrives() {
    let _one = one_at_a_time();
    let (mut rig, mut producer, watch) = moving_rig("estop", &[]);
    let t0 = now_ns();
    assert_eq!(rig.sim.control("estop"), "ok");
    let (fault_at, rest_ns) = faulted(&mut rig, &mut producer, &watch, t0, Reason::EmergencyStop);
    let fault_ns = rig.events[fault_at].t_ns;

    // Stopped: an offered chunk is refused with the stop's reason.
    let dt_ns = rig.config.cadence.action_dt_ns();
    let c = producer.chunk(rig.newest().host_ns, dt_ns, STREAM_ACTION);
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
        first_after(&rig, fault_ns, EventKind::FaultCleared).is_none(),
        "the fault cleared while powered off"
    );
    assert_held_after(&rig, fault_ns, "during or after the e-stop before power-on");

    let mut dash = Dashboard::connect(rig.sim.dashboard, Duration::from_secs(2)).unwrap();
    dash.power_on().expect("power on after the release");
    dash.brake_release().expect("brake release");
    resumes_after(&mut rig, &mut producer, fault_ns, refused_id);
    assert!(rig.stop().success());
    let reaction = Reaction::new(
        "controller emergency stop",
        "faults/robot_stop.rs: an_emergency_stop_holds_the_arm_until_released_powered_on_and_a_fresh_chunk_arrives",
    )
    .expected("Fault(EmergencyStop) in the tick that reads it; arm at rest (controller-side stop)");
    assert_stop_budget(&rig, &watch, t0, fault_ns, rest_ns, reaction);
}

/// Fault: a protective stop on the controller mid-motion. Expected: `Fault(ProtectiveStop)` and
/// the arm at rest (holding until unlock + fresh chunk: `servo_faults.rs`). Measures: stop ->
/// `Fault` and -> at rest.
#[test]
fn a_protective_stop_stops_the_arm_and_is_reported() {
    let _one = one_at_a_time();
    let (mut rig, mut producer, watch) = moving_rig("pstop_reaction", &[]);
    let t0 = now_ns();
    assert_eq!(rig.sim.control("protective-stop"), "ok");
    let (fault_at, rest_ns) = faulted(&mut rig, &mut producer, &watch, t0, Reason::ProtectiveStop);
    let fault_ns = rig.events[fault_at].t_ns;
    rig.run_for(Duration::from_millis(300), Some(&mut producer));
    assert_held_after(&rig, fault_ns, "while protective stopped");
    assert!(rig.stop().success());
    let reaction = Reaction::new(
        "controller protective stop",
        "faults/robot_stop.rs: a_protective_stop_stops_the_arm_and_is_reported",
    )
    .expected(
        "Fault(ProtectiveStop) in the tick that reads it; arm at rest (controller-side stop)",
    );
    assert_stop_budget(&rig, &watch, t0, fault_ns, rest_ns, reaction);
}
