//! Speed scaling on the real binaries: flowrt-ursim's speed slider and Reduced mode slow servoj as
//! a UR controller does, and flowrt-servo runs its chunk timeline on the scaled time it reads
//! from `speed_scaling`. At 50 % and in Reduced mode the arm moves at that fraction of full speed
//! and trails its command by no more than at full speed (a timeline on real time would leave it
//! 1/scaling times as far behind); the cadence keeps running h_e actions per chunk without
//! faults or rejections.

use std::time::Duration;

use flowrt_runtime::msg::{EventKind, Reason};
use flowrt_runtime::time::now_ns;
use flowrt_tests::servo::{Producer, Published, Rig, distance, position};

/// 20 mm/s along x and 10 mm/s along y at 100 ms per action (the sign flips each phase, so the
/// arm stays near home).
const ACTION: [f64; 7] = [0.002, -0.001, 0.0, 0.0, 0.0, 0.0, 0.04];
/// Per phase: the ursim control commands that set it, and the speed scaling they give.
const PHASES: [(&[&str], f64); 3] = [
    (&["speed-slider 1.0"], 1.0),
    (&["speed-slider 0.5"], 0.5),
    // Reduced mode applies ursim's reduced_speed_fraction (0.5) on top of the slider.
    (&["speed-slider 0.6", "reduced on"], 0.3),
];
const PHASE: Duration = Duration::from_secs(5);
/// Left out at the start of each phase: the arm turns round and the new scaling settles.
const SETTLE_NS: u64 = 2_000_000_000;

/// What one phase measured over its settled part.
#[derive(Debug)]
struct Measured {
    scaling: f64,
    /// Mean TCP speed `[m/s]`.
    speed_m_s: f64,
    /// Mean distance between the commanded and the measured TCP `[m]`.
    trail_m: f64,
    /// The speed scaling `robot/state` reported.
    reported: f64,
}

fn measure(states: &[Published], from_ns: u64, to_ns: u64, scaling: f64) -> Measured {
    let settled: Vec<&Published> = states
        .iter()
        .filter(|p| p.tick_ns >= from_ns && p.tick_ns <= to_ns)
        .collect();
    assert!(settled.len() > 500, "only {} states", settled.len());
    let (first, last) = (settled[0], settled[settled.len() - 1]);
    let span_s = (last.tick_ns - first.tick_ns) as f64 * 1e-9;
    let travelled = distance(
        position(&last.state.tcp_pose),
        position(&first.state.tcp_pose),
    );
    let trail: f64 = settled
        .iter()
        .map(|p| distance(position(&p.state.target_pose), position(&p.state.tcp_pose)))
        .sum();
    Measured {
        scaling,
        speed_m_s: travelled / span_s,
        trail_m: trail / settled.len() as f64,
        reported: last.state.speed_scaling,
    }
}

#[test]
fn at_half_speed_and_in_reduced_mode_the_arm_runs_slower_on_a_scaled_timeline() {
    let mut rig = Rig::start("speed-scaling", "", &[]);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    let mut measured = Vec::new();
    for (i, (commands, scaling)) in PHASES.into_iter().enumerate() {
        for c in commands {
            assert_eq!(rig.sim.control(c), "ok", "{c}");
        }
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        producer.action = ACTION.map(|a| a * sign);
        producer.action[6] = ACTION[6];
        let from_ns = now_ns() + SETTLE_NS;
        rig.run_for(PHASE, Some(&mut producer));
        let to_ns = now_ns();
        measured.push(measure(&rig.states, from_ns, to_ns, scaling));
    }
    producer.answering = false;
    rig.run_for(Duration::from_millis(500), Some(&mut producer));
    assert!(rig.stop().success(), "flowrt-servo exits 0 on SIGTERM");
    eprintln!("speed scaling: {measured:#?}");

    // This VM can starve the simulator past the watchdog: a lost link is the one fault allowed.
    let link_lost = |r: u32| r == Reason::LinkLost.code();
    let faults = rig.of(EventKind::Fault);
    assert!(faults.iter().all(|e| link_lost(e.reason)), "{faults:?}");
    let rejected = rig.of(EventKind::Rejected);
    assert!(rejected.iter().all(|e| link_lost(e.reason)), "{rejected:?}");
    assert!(
        rig.of(EventKind::Starved).len() <= faults.len(),
        "{:?}",
        rig.kinds()
    );

    let full = &measured[0];
    assert!(full.speed_m_s > 0.01, "the arm hardly moved: {full:?}");
    for m in &measured[1..] {
        assert!(
            (m.reported - m.scaling).abs() < 1e-9,
            "robot/state says {}",
            m.reported
        );
        // Each chunk re-anchors at the measured pose, which trails the command: the slower run
        // loses a little more per chunk (0.44 and 0.28 measured here). A timeline on real time
        // runs at 0.735 at half speed.
        let ratio = m.speed_m_s / full.speed_m_s;
        assert!(
            (ratio - m.scaling).abs() <= 0.3 * m.scaling,
            "at {} the arm ran at {ratio:.3} of full speed",
            m.scaling
        );
        // On real time the command would run ahead: 1/scaling times the full-speed trail.
        let trail = m.trail_m / full.trail_m;
        assert!(
            trail <= 1.3,
            "at {} the arm trails its command {trail:.2} times as far as at full speed",
            m.scaling
        );
    }
}
