//! `servo.clock = "robot"` (issue 4): flowrt-servo ticks on flowrt-ursim's RTDE packages instead of
//! its own timer, with each package jittered by up to 1.5 ms. Counted, not timed: ticks against
//! packages sent, packages per tick from the controller's own timestamps (a burst the loaded
//! simulator sends at once is read in one poll, one tick). Chunks still run on that clock.

use std::time::Duration;

use flowrt_runtime::msg::EventKind;
use flowrt_tests::servo::{Producer, Rig};

const ACTION: [f64; 7] = [0.002, -0.001, 0.0, 0.0, 0.0, 0.0, 0.04];

#[test]
fn clocked_by_the_robot_the_servo_ticks_once_per_package_and_runs_chunks() {
    let rt = "priority = 80\nmlock = false\nrequired = false";
    let mut rig = Rig::start_sections("robot_clock", "clock = \"robot\"", "", rt, &[]);
    assert_eq!(rig.sim.control("delay 0 1.5"), "ok");
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    rig.run_for(Duration::from_secs(1), Some(&mut producer));
    let (sent_before, seq_before) = (rig.sim.counter("data_sent"), rig.newest().seq);
    let from = rig.states.len();
    rig.run_for(Duration::from_secs(4), Some(&mut producer));
    let (sent, ticks) = (
        rig.sim.counter("data_sent") - sent_before,
        rig.newest().seq - seq_before,
    );
    assert!(rig.stop().success());

    // Packages per tick, from the controller's timestamps of consecutive ticks.
    let package_s = 1.0 / 500.0;
    let (mut one, mut pairs) = (0u64, 0u64);
    for w in rig.states[from..].windows(2) {
        if w[1].state.seq == w[0].state.seq + 1 {
            pairs += 1;
            let packages =
                (w[1].state.controller_time_s - w[0].state.controller_time_s) / package_s;
            one += u64::from((packages - 1.0).abs() < 0.5);
        }
    }
    eprintln!(
        "robot clock: {ticks} ticks for {sent} packages; {one} of {pairs} tick pairs one package apart"
    );
    assert!(sent > 500, "only {sent} packages in 4 s");
    // Every package makes a tick (a burst read in one poll makes one); a silent link would add
    // ticks a period past the deadline, none here.
    assert!(ticks <= sent + 5, "{ticks} ticks for {sent} packages");
    assert!(ticks * 4 >= sent * 3, "{ticks} ticks for {sent} packages");
    // Most ticks see exactly one package; this VM bunches some (73 % seen under load).
    assert!(
        one * 3 >= pairs * 2,
        "{one} of {pairs} ticks saw exactly one package"
    );
    assert!(rig.of(EventKind::Fault).is_empty(), "{:?}", rig.kinds());
    let rejected: Vec<u32> = rig
        .of(EventKind::Rejected)
        .iter()
        .map(|e| e.reason)
        .collect();
    let accepted = rig.of(EventKind::Accepted).len();
    assert!(
        accepted >= 5,
        "{accepted} accepted, {} requests, rejected {rejected:?}",
        rig.requests.len()
    );
    let tracked = rig.states[from..]
        .iter()
        .filter(|p| p.state.action_index != u32::MAX)
        .count();
    assert!(
        tracked * 10 >= (rig.states.len() - from) * 9,
        "chunks did not run"
    );
    rig.assert_within_limits();
}
