//! Fault injection (issue 9): the RTDE link between the real flowrt-servo and flowrt-ursim goes
//! bad (the simulator's control channel adds delay and jitter, drops packages, freezes the
//! stream, closes the connection, refuses new ones) while a scripted producer keeps chunks
//! coming. Faults the servo can live with ride through without a fault; the others end in
//! `Fault(LinkLost)`, the arm stopped by the robot program's watchdog (seen from the controller's
//! side, not from the servo's stale state), and motion resumes on fresh state and a fresh chunk.
//! Backoff and resumption after a closed link are pinned in `servo_faults.rs`. Reaction times go
//! to `target/fault-reactions.jsonl`.

use std::time::Duration;

use flowrt_runtime::msg::{EventKind, Reason};
use flowrt_runtime::time::now_ns;
use flowrt_tests::fault::{
    ArmWatch, Reaction, assert_held_after, faulted, first_after, moving_rig, one_at_a_time,
    resumes_after, stopj_braking_ns, worst_wake_up_ns,
};
use flowrt_tests::servo::{Producer, Rig};

/// How far the controller's clock lags the host's in the servo's states after `from_ns`, on
/// average (`host_ns - controller_time_s`, up to a constant) `[ms]`.
fn state_lag_ms(rig: &Rig, from_ns: u64, to_ns: u64) -> f64 {
    let lags: Vec<f64> = rig
        .states
        .iter()
        .filter(|p| p.publish_ns >= from_ns && p.publish_ns < to_ns)
        .map(|p| p.state.host_ns as f64 * 1e-6 - p.state.controller_time_s * 1e3)
        .collect();
    assert!(lags.len() > 100, "too few states to measure a lag");
    lags.iter().sum::<f64>() / lags.len() as f64
}

/// How a link fault must be detected: within the silent-link threshold (`servo.watchdog_ms`)
/// after the last package, or at once when the socket says so.
#[derive(Clone, Copy)]
enum Detection {
    AfterWatchdog,
    AtOnce,
}

/// The configuration's budget from the fault to `Fault(LinkLost)`: the watchdog (when the link
/// falls silent) plus two servo periods (the last package's period and the tick that notices).
fn detection_budget_ns(rig: &Rig, detection: Detection) -> u64 {
    let s = &rig.config.servo;
    let watchdog_ns = (s.watchdog_ms * 1e6) as u64;
    let periods_ns = 2 * s.period_ns();
    match detection {
        Detection::AfterWatchdog => watchdog_ns + periods_ns,
        Detection::AtOnce => periods_ns,
    }
}

/// After `inject`: the link fault was reported (its time printed against the budget), the arm
/// came to rest on the controller, nothing moved or cleared for a while, and after `heal` motion
/// resumed on fresh state and a fresh chunk; appends `reaction` (inject -> `Fault` and at rest)
/// and stops the servo.
fn stops_then_resumes(
    (mut rig, mut producer, watch): (Rig, Producer, ArmWatch),
    inject: impl FnOnce(&Rig),
    heal: impl FnOnce(&Rig),
    detection: Detection,
    reaction: Reaction,
) {
    let (rig, producer) = (&mut rig, &mut producer);
    let t0 = now_ns();
    inject(rig);
    // The fault is in place once the simulator answered: the budget counts from here (the
    // control channel's round trips are not the servo's to answer for).
    let injected = now_ns();
    let (fault_at, rest_ns) = faulted(rig, producer, &watch, t0, Reason::LinkLost);
    let fault_ns = rig.events[fault_at].t_ns;
    rig.run_for(Duration::from_millis(600), Some(producer));
    assert!(
        first_after(rig, fault_ns, EventKind::FaultCleared).is_none(),
        "the fault cleared while the link was still bad: {:?}",
        rig.kinds()
    );
    assert_held_after(rig, fault_ns, "while the link was bad");
    let held = watch.max_speed(rest_ns, now_ns());
    assert!(
        held < 1e-3,
        "the arm moved at {held} m/s while the link was bad"
    );
    heal(rig);
    let before = producer
        .sent
        .iter()
        .filter(|c| c.timing.end_ns < fault_ns)
        .map(|c| c.chunk_id)
        .max()
        .unwrap_or(0);
    let cleared_at = resumes_after(rig, producer, fault_ns, before);
    // Fresh state: no tick that executed an action after the clearing read a state from before
    // the fault (while the link is down, robot/state keeps saying the last state it had, with its
    // old receive time, and the bus thread may publish such a tick just after the clearing).
    let t = rig.events[cleared_at].t_ns;
    assert!(
        rig.states
            .iter()
            .filter(|p| p.publish_ns >= t && p.state.action_index != u32::MAX)
            .all(|p| p.state.host_ns > fault_ns),
        "a state from before the fault was acted on after it"
    );
    assert!(rig.stop().success());
    let budget_ns = detection_budget_ns(rig, detection);
    let detected_ns = fault_ns.saturating_sub(injected);
    let wake_ns = worst_wake_up_ns(&rig.summary);
    // The silence starts at the last package the servo received (robot/state keeps its receive
    // time while the link is down), which the simulator's send queue may deliver after the
    // injection's answer; a closed socket is noticed from the injection on.
    let last_rx_ns = rig
        .states
        .iter()
        .map(|p| p.state.host_ns)
        .filter(|&h| h <= fault_ns)
        .max()
        .expect("a state before the fault");
    let from_ns = match detection {
        Detection::AfterWatchdog => last_rx_ns,
        Detection::AtOnce => injected,
    };
    // At rest once the program stops the joints at its stopj deceleration, after the servo's
    // Stop or, with no link to carry it, the program's own watchdog (`servo.watchdog_ms`).
    let s = &rig.config.servo;
    let braking_ns = stopj_braking_ns(rig, last_rx_ns);
    let rest_budget_ns = (s.watchdog_ms * 1e6) as u64 + 2 * s.period_ns() + braking_ns;
    let rest_from_ns = injected.max(last_rx_ns);
    let at_rest_ns = rest_ns.saturating_sub(rest_from_ns);
    let poll_gap_ns = watch.max_poll_gap_ns(rest_from_ns, rest_ns);
    let ms = |ns: u64| ns as f64 * 1e-6;
    println!(
        "detected {:.1} ms after the silence began (budget {:.1} ms), {:.1} ms after the injection; \
         at rest after {:.1} ms (budget {:.1} ms, braking {:.1} ms); worst servo wake-up {:.1} ms, \
         longest poll gap {:.1} ms",
        ms(fault_ns.saturating_sub(from_ns)),
        ms(budget_ns),
        ms(detected_ns),
        ms(at_rest_ns),
        ms(rest_budget_ns),
        ms(braking_ns),
        ms(wake_ns),
        ms(poll_gap_ns),
    );
    // What this VM's scheduling adds is measured, not a constant: the servo's worst wake-up
    // (a late tick notices late), and for the rest, how late this test's polls of the
    // controller came (the first poll at rest can come that much after the stop, and the
    // speed is measured between two polls).
    assert!(
        fault_ns.saturating_sub(from_ns) <= budget_ns + wake_ns,
        "LinkLost {:.1} ms after the silence began: budget {:.1} ms + worst wake-up {:.1} ms",
        ms(fault_ns.saturating_sub(from_ns)),
        ms(budget_ns),
        ms(wake_ns)
    );
    assert!(
        at_rest_ns <= rest_budget_ns + wake_ns + 2 * poll_gap_ns,
        "at rest {:.1} ms after the fault began: budget {:.1} ms + worst wake-up {:.1} ms + 2 x \
         poll gap {:.1} ms",
        ms(at_rest_ns),
        ms(rest_budget_ns),
        ms(wake_ns),
        ms(poll_gap_ns)
    );
    reaction
        .measured(t0, fault_ns.max(rest_ns))
        .budget(rest_budget_ns)
        .allowance(wake_ns + 2 * poll_gap_ns)
        .detail(format!(
            "LinkLost after {:.0} ms (budget {:.0} ms from the silence), at rest after {:.0} ms",
            ms(detected_ns),
            ms(budget_ns),
            ms(rest_ns.saturating_sub(t0))
        ))
        .append();
}

/// Fault: every RTDE package from the controller delayed by 30 ms plus up to 20 ms of jitter.
/// Expected: rides through (the packages' spacing stays inside the shipped 50 ms watchdog): no fault, no starvation, chunks
/// keep being accepted and executed; the lag shows in `robot/state` (host time against the
/// controller's clock). Measures: the added lag of the states.
#[test]
fn delay_and_jitter_within_the_watchdog_ride_through() {
    let _one = one_at_a_time();
    let (mut rig, mut producer, _watch) = moving_rig("link_delay", &[]);
    let before = now_ns();
    rig.run_for(Duration::from_millis(500), Some(&mut producer));
    let t0 = now_ns();
    let accepted_before = rig.of(EventKind::Accepted).len();
    assert_eq!(rig.sim.control("delay 30 20"), "ok");
    rig.run_for(Duration::from_millis(300), Some(&mut producer));
    let settled = now_ns();
    rig.run_for(Duration::from_secs(2), Some(&mut producer));
    let lag_ms = state_lag_ms(&rig, settled, now_ns()) - state_lag_ms(&rig, before, t0);
    assert_eq!(rig.sim.control("delay 0"), "ok");
    rig.run_for(Duration::from_millis(300), Some(&mut producer));
    assert!(rig.stop().success());

    // The injection alone leaves gaps of at most the jitter and a period between packages. This
    // VM can stall the simulator's sender past the watchdog all the same (a stall the cadence
    // tests allow too): a fault is accepted only as `LinkLost` after a silence the servo really
    // saw, of at least the watchdog and longer than the injection can make; printed as such.
    let s = &rig.config.servo;
    let watchdog_ns = (s.watchdog_ms * 1e6) as u64;
    let injected_gap_ns = 20_000_000 + s.period_ns();
    let faults = rig.of(EventKind::Fault);
    for f in &faults {
        let last_rx_ns = rig
            .states
            .iter()
            .map(|p| p.state.host_ns)
            .filter(|&h| h <= f.t_ns)
            .max()
            .expect("a state before the fault");
        let silence_ns = f.t_ns - last_rx_ns;
        assert!(
            f.reason == Reason::LinkLost.code()
                && silence_ns >= watchdog_ns
                && silence_ns > injected_gap_ns,
            "a fault ({f:?}) after {:.1} ms of silence: the delay and jitter must ride through",
            silence_ns as f64 * 1e-6
        );
        println!(
            "LinkLost after a {:.1} ms silence: a stall of this VM, beyond the {:.0} ms the jitter makes",
            silence_ns as f64 * 1e-6,
            injected_gap_ns as f64 * 1e-6
        );
    }
    let starved = rig.of(EventKind::Starved);
    assert!(
        starved.len() <= faults.len(),
        "starved without a fault: {:?}",
        rig.kinds()
    );
    let accepted = rig.of(EventKind::Accepted).len() - accepted_before;
    assert!(accepted >= 4, "{accepted} chunks accepted while delayed");
    assert!(
        (25.0..200.0).contains(&lag_ms),
        "the states lag by {lag_ms} ms more (30 ms + jitter added)"
    );
    println!("state lag added by the delay: {lag_ms:.1} ms");
    Reaction::new(
        "RTDE delay 30 ms + jitter 20 ms",
        "faults/link.rs: delay_and_jitter_within_the_watchdog_ride_through",
    )
    .expected("rides through: no fault, no starvation; reaction = the state lag it adds")
    .measured(0, (lag_ms * 1e6) as u64)
    .append();
}

/// Fault: 15 dropped state packages (30 ms, under the shipped 50 ms watchdog), then every
/// package until told otherwise. Expected: the short loss rides through (no fault); the long one
/// is a lost link: `Fault(LinkLost)` within the watchdog and two periods, the arm stopped by the
/// program's watchdog, then reconnection and motion again once packages flow. Measures: drops ->
/// `Fault` and -> at rest.
#[test]
fn dropped_packages_ride_through_below_the_watchdog_and_stop_the_arm_above_it() {
    let _one = one_at_a_time();
    let (mut rig, mut producer, watch) = moving_rig("link_drop", &[]);
    let dropped = rig.sim.counter("data_dropped");
    assert_eq!(rig.sim.control("drop 15"), "ok");
    rig.run_for(Duration::from_millis(800), Some(&mut producer));
    assert_eq!(rig.sim.counter("data_dropped") - dropped, 15);
    assert!(
        !rig.has(EventKind::Fault) && !rig.has(EventKind::Starved),
        "30 ms of lost packages did not ride through: {:?}",
        rig.kinds()
    );
    stops_then_resumes(
        (rig, producer, watch),
        |r| assert_eq!(r.sim.control("drop 1000000"), "ok"),
        |r| assert_eq!(r.sim.control("drop 0"), "ok"),
        Detection::AfterWatchdog,
        Reaction::new(
            "RTDE packages dropped (all, until healed)",
            "faults/link.rs: dropped_packages_ride_through_below_the_watchdog_and_stop_the_arm_above_it",
        )
        .expected("Fault(LinkLost) after servo.watchdog_ms (50 ms, shipped) of silence; the arm braked by the Stop the servo sends on the silent link"),
    );
}

/// Fault: the controller's output stream freezes (the connection stays open, nothing arrives).
/// Expected: `Fault(LinkLost)` once the silence passes the watchdog, the arm stopped, nothing
/// moves while frozen; after the thaw the servo reconnects and resumes on fresh state and a fresh
/// chunk. Measures: freeze -> `Fault` and -> at rest.
#[test]
fn a_frozen_stream_stops_the_arm_and_motion_resumes_after_the_thaw() {
    let _one = one_at_a_time();
    stops_then_resumes(
        moving_rig("link_freeze", &[]),
        |r| assert_eq!(r.sim.control("freeze on"), "ok"),
        |r| assert_eq!(r.sim.control("freeze off"), "ok"),
        Detection::AfterWatchdog,
        Reaction::new(
            "RTDE stream frozen",
            "faults/link.rs: a_frozen_stream_stops_the_arm_and_motion_resumes_after_the_thaw",
        )
        .expected("Fault(LinkLost) after servo.watchdog_ms (50 ms, shipped) of silence; the arm braked by the Stop the servo sends on the silent link"),
    );
}

/// Fault: the controller closes the RTDE connection and refuses new ones for a while.
/// Expected: `Fault(LinkLost)` at once (the socket says so), the arm stopped by the program's
/// watchdog while the servo retries with backoff (`servo_faults.rs` pins the backoff), motion
/// again after the refusals end. Measures: close -> `Fault` and -> at rest.
#[test]
fn a_closed_and_refused_link_stops_the_arm_on_the_controller() {
    let _one = one_at_a_time();
    stops_then_resumes(
        moving_rig("link_close", &[]),
        |r| {
            assert_eq!(r.sim.control("refuse on"), "ok");
            assert_eq!(r.sim.control("close"), "ok");
        },
        |r| {
            assert!(r.sim.counter("refused") >= 1, "the servo never retried");
            assert_eq!(r.sim.control("refuse off"), "ok");
        },
        Detection::AtOnce,
        Reaction::new(
            "RTDE connection closed, reconnection refused",
            "faults/link.rs: a_closed_and_refused_link_stops_the_arm_on_the_controller",
        )
        .expected("Fault(LinkLost) at once; arm stopped by the program watchdog (50 ms); reconnect with backoff"),
    );
}
