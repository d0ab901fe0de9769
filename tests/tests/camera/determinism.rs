//! The synthetic world is deterministic: two runs of flowrt-camera with the same seed, driven by
//! the same robot motion from this test, give identical frames and masks; another seed does not.
//!
//! The test plays the servo in lockstep with the camera: it publishes robot state k, then takes
//! the first frames captured after that publish (the camera reads the robot state after each
//! tick's deadline, so those frames saw state k), and only then publishes state k + 1.

use std::collections::HashMap;
use std::time::Instant;

use flowrt_runtime::time::now_ns;
use flowrt_tests::camera::{Camera, Frame, Robot, Views, WAIT, drain};

const STATES: usize = 40;
/// The robot's state period in this test, as a 30 Hz servo would stamp it.
const STATE_DT_NS: u64 = 33_333_333;

/// The tool lowered onto the table, then swept along the upper row of start markers and down
/// across the lower one.
fn tcp_at(k: usize) -> [f64; 6] {
    let s = k as f64 / (STATES - 1) as f64;
    let z = (0.10 - 0.6 * s).max(0.005);
    let x = 0.12 - 0.32 * s;
    let y = -0.50 - 0.10 * (2.0 * s - 1.0).max(0.0);
    [x, y, z, std::f64::consts::PI, 0.0, 0.0]
}

/// Agent view, hand view and masks of one tick.
type Tick = [Vec<u8>; 3];

fn run(seed: u64) -> Vec<Tick> {
    let config = format!(
        "[world]\ntask = 2\nseed = {seed}\n\
         [cameras.agent]\nwidth = 160\nheight = 120\n[cameras.hand]\nwidth = 96\nheight = 64\n"
    );
    let (camera, views) = Camera::start("determinism", &config);
    let robot = Robot::new(&camera.namespace);
    let mut ticks = Vec::new();
    for k in 0..STATES {
        let published_ns = now_ns();
        robot.send(
            k as u64 + 1,
            1_000_000_000 + k as u64 * STATE_DT_NS,
            tcp_at(k),
        );
        ticks.push(first_tick_after(&views, published_ns, &camera));
    }
    let summary = camera.stop();
    assert_eq!(summary["refused_states"], 0.0);
    ticks
}

/// The three images of the first tick captured after `after_ns`.
fn first_tick_after(views: &Views, after_ns: u64, camera: &Camera) -> Tick {
    let mut seen: [HashMap<u64, Frame>; 3] = Default::default();
    let end = Instant::now() + WAIT;
    while Instant::now() < end {
        views
            .masks
            .wait(std::time::Duration::from_millis(20))
            .unwrap();
        for (topic, sub) in [&views.agent, &views.hand, &views.masks]
            .into_iter()
            .enumerate()
        {
            for f in drain(sub) {
                if f.header.capture_ns > after_ns {
                    seen[topic].insert(f.header.capture_ns, f);
                }
            }
        }
        let first = seen[0].keys().min().copied();
        if let Some(t) = first.filter(|t| seen[1].contains_key(t) && seen[2].contains_key(t)) {
            return seen.map(|mut m| m.remove(&t).unwrap().bytes);
        }
    }
    panic!("no complete tick after {after_ns}; log:\n{}", camera.log());
}

#[test]
fn same_seed_and_motion_give_identical_frames_and_masks() {
    let first = run(7);
    let second = run(7);
    for (k, (a, b)) in first.iter().zip(&second).enumerate() {
        for (image, name) in ["agent view", "hand view", "masks"].iter().enumerate() {
            assert!(
                a[image] == b[image],
                "{name} of robot state {k} differs between runs"
            );
        }
    }
    // The world reacted to the motion, so the comparison covered more than one picture.
    assert_ne!(first[0][0], first[STATES - 1][0]);
    assert_ne!(first[0][1], first[STATES - 1][1]);
    let other_seed = run(8);
    assert_ne!(
        first[0][2], other_seed[0][2],
        "seed 8 lays the table out differently"
    );
}
