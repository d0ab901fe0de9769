//! The closed loop of recording and replay: flowrt-recorder records flowrt-camera's synthetic
//! views while the arm moves, and flowrt-camera replaying that MCAP episode publishes the same
//! frames with the same intervals between capture times.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use flowrt_runtime::time::now_ns;
use flowrt_tests::camera::{Camera, Frame, Robot, Views, WAIT, drain};
use flowrt_tests::{KillOnDrop, command, unique_namespace};

const SIZE: &str =
    "[cameras.agent]\nwidth = 64\nheight = 48\n[cameras.hand]\nwidth = 64\nheight = 48\n";

fn episode(dir: &Path) -> Option<PathBuf> {
    std::fs::read_dir(dir)
        .ok()?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
}

/// Receives hand-view frames (the view that moves with the tool) for at most `total`, until none
/// came for `quiet`, calling `also` between waits.
fn collect(views: &Views, total: Duration, quiet: Duration, mut also: impl FnMut()) -> Vec<Frame> {
    let mut frames = Vec::new();
    let (mut last, end) = (Instant::now(), Instant::now() + total);
    while last.elapsed() < quiet && Instant::now() < end {
        also();
        views.hand.wait(Duration::from_millis(30)).unwrap();
        let new = drain(&views.hand);
        if !new.is_empty() {
            last = Instant::now();
        }
        frames.extend(new);
        drain(&views.agent);
        drain(&views.masks);
    }
    frames
}

#[test]
fn a_recorded_episode_replays_with_the_frames_and_intervals_it_was_recorded_with() {
    let dir = tempfile::tempdir().unwrap();
    let rec_dir = dir.path().join("rec");
    let namespace = unique_namespace("record_replay");

    let config = dir.path().join("recorder.toml");
    let text = format!(
        "[bus]\nnamespace = \"{namespace}\"\n[recorder]\ndirectory = \"{}\"\nframe_every = 1\nchunk_kib = 64\n{SIZE}",
        rec_dir.display()
    );
    std::fs::write(&config, text).unwrap();
    let mut recorder = KillOnDrop(
        command("flowrt-recorder")
            .arg("--config")
            .arg(&config)
            .spawn()
            .unwrap(),
    );
    let end = Instant::now() + WAIT;
    while episode(&rec_dir).is_none() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    // The recorder subscribes before it opens its episode, and this test before the camera
    // starts: both see every frame from the first.
    let views = Views::subscribe(&namespace);
    let camera = Camera::start_in(&namespace, SIZE);

    // The arm sweeps across the table (3 mm every 20 ms), so the hand view changes.
    let robot = Robot::new(&namespace);
    // The recorder stops while this test still receives, so all it recorded is in `live`.
    let (start, pid) = (Instant::now(), recorder.0.id() as i32);
    let (mut seq, mut stopped) = (0, false);
    let live = collect(&views, Duration::from_millis(3000), WAIT, || {
        if !stopped && start.elapsed() > Duration::from_millis(2200) {
            // SAFETY: kill(2) on our own child's pid.
            unsafe { libc::kill(pid, libc::SIGTERM) };
            stopped = true;
        }
        let step = (start.elapsed().as_millis() / 20).min(150) as f64;
        seq += 1;
        let x_m = 0.15 - 0.003 * step;
        robot.send(
            seq,
            now_ns(),
            [x_m, -0.55, 0.05, std::f64::consts::PI, 0.0, 0.0],
        );
    });
    assert!(recorder.0.wait().unwrap().success());
    camera.stop();
    let episode = episode(&rec_dir).expect("the recorder wrote an episode");

    let namespace = unique_namespace("replay_of_record");
    let views = Views::subscribe(&namespace);
    let device = episode.display();
    let replay = Camera::start_in(
        &namespace,
        &format!(
            "[cameras.agent]\nbackend = \"replay\"\ndevice = \"{device}\"\nwidth = 64\nheight = 48\n\
             [cameras.hand]\nbackend = \"replay\"\ndevice = \"{device}\"\nwidth = 64\nheight = 48\n"
        ),
    );
    let replayed = collect(&views, WAIT, Duration::from_millis(700), || {});
    let summary = replay.stop();

    assert!(
        replayed.len() >= 20,
        "{} frames replayed ({summary:?})",
        replayed.len()
    );
    assert!(
        replayed.windows(2).any(|w| w[0].bytes != w[1].bytes),
        "the hand view moved"
    );
    // Each replayed frame is a live one, in order; the time between two replayed frames is the
    // time between the live frames they are (which also holds across a frame the recorder lost).
    let mut from = 0;
    let mut matched: Vec<&Frame> = Vec::new();
    for (k, r) in replayed.iter().enumerate() {
        let i = live[from..]
            .iter()
            .position(|l| l.bytes == r.bytes)
            .unwrap_or_else(|| {
                panic!("replayed frame {k} is not among the live frames after {from} ({summary:?})")
            });
        matched.push(&live[from + i]);
        from += i + 1;
    }
    for (k, (r, l)) in replayed.windows(2).zip(matched.windows(2)).enumerate() {
        assert_eq!(
            r[1].header.capture_ns - r[0].header.capture_ns,
            l[1].header.capture_ns - l[0].header.capture_ns,
            "interval after replayed frame {k}"
        );
    }
}
