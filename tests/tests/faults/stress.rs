//! Fault injection: CPU stress during a run of the whole default deployment (real policy).
//!
//! Fault: one busy thread per core (at normal priority, as another job on the control PC would
//! be) for 8 s while `flowrt up` runs. Expected: no protective stop and no servo fault; the servo
//! keeps publishing its state; the periods it missed are counted (`Overrun` events) and
//! reported. Measured: missed periods during the stress, printed and logged, never asserted.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use flowrt_runtime::msg::{EventKind, Reason};
use flowrt_runtime::time::now_ns;
use flowrt_tests::fault::{Reaction, Up};
use flowrt_tests::servo::Observer;

const STRESS: Duration = Duration::from_secs(8);

/// Missed periods the servo reported between `from_ns` and `to_ns`.
fn missed(up: &Observer, from_ns: u64, to_ns: u64) -> f64 {
    up.of(EventKind::Overrun)
        .iter()
        .filter(|e| e.t_ns >= from_ns && e.t_ns < to_ns)
        .map(|e| e.value)
        .sum::<f64>()
        // An empty float sum is -0.0, which would print as "-0".
        + 0.0
}

#[test]
fn cpu_stress_on_every_core_causes_no_protective_stop_and_missed_periods_are_counted() {
    let test = "faults/stress.rs: cpu_stress_on_every_core_causes_no_protective_stop_and_missed_periods_are_counted";
    let mut up = Up::start("stress", &[("recorder", "enabled = false")]);
    up.wait_all_ready();
    up.run_for(Duration::from_secs(2), None);
    let calm_from = now_ns();
    up.run_for(Duration::from_secs(2), None);

    let stop = Arc::new(AtomicBool::new(false));
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let t0 = now_ns();
    let busy: Vec<_> = (0..cores)
        .map(|_| {
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        })
        .collect();
    up.run_for(STRESS, None);
    stop.store(true, Ordering::Relaxed);
    for b in busy {
        b.join().expect("a busy thread");
    }
    let t1 = now_ns();
    up.run_for(Duration::from_secs(1), None);

    let stressed: Vec<_> = up
        .states
        .iter()
        .filter(|p| p.publish_ns >= t0 && p.publish_ns < t1)
        .collect();
    assert!(
        stressed.len() > 100,
        "the servo published {} states under stress",
        stressed.len()
    );
    assert!(
        stressed.iter().all(|p| p.state.safety_mode == 1),
        "the controller left normal safety mode under stress"
    );
    let faults: Vec<u32> = up.of(EventKind::Fault).iter().map(|e| e.reason).collect();
    assert!(
        !faults.contains(&Reason::ProtectiveStop.code()),
        "protective stop under stress"
    );
    assert!(faults.is_empty(), "servo faults under stress: {faults:?}");
    let (calm, hot) = (missed(&up, calm_from, t0), missed(&up, t0, t1));
    let detail = format!(
        "{hot:.0} missed periods in {} s on {cores} busy cores (2 s before: {calm:.0}); no protective stop",
        STRESS.as_secs()
    );
    println!("{detail}");
    Reaction::new("CPU stress: a busy thread per core", test)
        .expected("no protective stop, no servo fault; missed periods counted")
        .detail(detail)
        .append();
    let status = up.stop();
    assert!(
        status.success(),
        "flowrt up exited {status}; log:\n{}",
        up.log()
    );
}
