//! The servo thread allocates nothing after start-up (issue 4), checked on the real flowrt-servo:
//! its counting allocator counts every tick's heap allocations on the servo thread (RTDE poll,
//! the chunk inbox, scheduler, Ruckig, safety, RTDE encode and send to flowrt-ursim, the outbox and
//! record rings), and its summary adds them up. More than 10,000 ticks with a scripted producer
//! answering every request, so chunks keep arriving, from a new publisher every 2 s as from a
//! restarted policy (iceoryx2 allocates when a subscriber first sees a publisher that came later,
//! which the servo's bus thread absorbs).

use std::time::Duration;

use flowrt_tests::servo::{Producer, Rig};

/// Ticks to run at least: 20 s at 500 Hz, plus start-up.
const TICKS: u64 = 10_000;
/// Back and forth along x (20 mm/s), so the run stays inside the workspace box.
const ACTION: [f64; 7] = [0.002, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04];

#[test]
fn ten_thousand_ticks_with_chunks_arriving_allocate_nothing_on_the_servo_thread() {
    let mut rig = Rig::start("tick_alloc", "", &[]);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    let leg = Duration::from_secs(2);
    // Ticks are counted, not timed: a loaded machine just takes longer.
    while rig.states.last().map_or(0, |p| p.state.seq) < TICKS + 500 {
        rig.run_for(leg, Some(&mut producer));
        producer.action[0] = -producer.action[0];
        rig.reopen_actions();
    }
    assert!(rig.stop().success(), "flowrt-servo exits 0 on SIGTERM");
    let text = std::fs::read_to_string(&rig.summary).expect("the servo wrote its summary");
    let summary: serde_json::Value = serde_json::from_str(&text).expect("the summary is JSON");
    let count = |key: &str| {
        summary[key]
            .as_u64()
            .unwrap_or_else(|| panic!("{key} in {text}"))
    };
    eprintln!("{text}");
    assert!(count("ticks") >= TICKS, "{text}");
    assert!(count("chunks") >= 40, "too few chunks arrived: {text}");
    assert_eq!(count("faults"), 0, "{text}");
    assert_eq!(count("dropped_records"), 0, "ticks went uncounted: {text}");
    // The count runs: start-up (connect, bus, Ruckig) allocates on that thread.
    assert!(count("servo_thread_startup_allocations") > 0, "{text}");
    assert_eq!(
        count("servo_thread_allocations"),
        0,
        "the servo thread allocated after start-up: {text}"
    );
    // The commands went out: the arm followed the chunks.
    let moved = rig
        .states
        .iter()
        .filter(|p| p.state.action_index != u32::MAX)
        .count();
    assert!(
        moved as u64 > TICKS / 2,
        "only {moved} ticks tracked a waypoint"
    );
}
