//! Replay of a short recording (the directory format of `flowrt_camera::replay`)
//! reproduces its frames byte for byte and its timing: the intervals between capture times.

use std::path::Path;
use std::time::{Duration, Instant};

use flowrt_runtime::msg::{CameraId, PixelFormat};
use flowrt_tests::camera::{Camera, Frame, WAIT, drain};

const W: u32 = 64;
const H: u32 = 48;
/// One period of the 30 Hz camera, as the timer has it.
const PERIOD_NS: u64 = 1_000_000_000 / 30;
/// Recorded frame offsets in periods: a steady stream with a gap of one and of two frames.
const OFFSETS: [u64; 8] = [0, 1, 2, 4, 5, 6, 9, 10];

/// Writes a recording of `OFFSETS.len()` frames whose bytes encode `camera` and the frame index.
fn record(dir: &Path, camera: u8) -> Vec<Vec<u8>> {
    std::fs::create_dir_all(dir).unwrap();
    let mut index = String::from("capture_ns\tfile\n");
    let mut frames = Vec::new();
    for (k, offset) in OFFSETS.iter().enumerate() {
        let bytes: Vec<u8> = (0..W * H * 3)
            .map(|i| (i as u8).wrapping_mul(camera).wrapping_add(k as u8 * 31))
            .collect();
        let name = format!("frame{k:03}.rgb");
        std::fs::write(dir.join(&name), &bytes).unwrap();
        index += &format!("{}\t{name}\n", 5_000_000_000 + offset * PERIOD_NS);
        frames.push(bytes);
    }
    std::fs::write(dir.join("index.tsv"), index).unwrap();
    frames
}

#[test]
fn a_recording_replays_with_its_frames_and_intervals() {
    let recordings = tempfile::tempdir().unwrap();
    let agent_dir = recordings.path().join("agent");
    let hand_dir = recordings.path().join("hand");
    let recorded = [record(&agent_dir, 3), record(&hand_dir, 7)];
    let config = format!(
        "[cameras.agent]\nbackend = \"replay\"\ndevice = \"{}\"\nwidth = {W}\nheight = {H}\n\
         [cameras.hand]\nbackend = \"replay\"\ndevice = \"{}\"\nwidth = {W}\nheight = {H}\n",
        agent_dir.display(),
        hand_dir.display()
    );
    let (camera, views) = Camera::start("replay", &config);
    let mut got: [Vec<Frame>; 2] = Default::default();
    let end = Instant::now() + WAIT;
    while got.iter().any(|g| g.len() < OFFSETS.len()) && Instant::now() < end {
        views.agent.wait(Duration::from_millis(50)).unwrap();
        got[0].extend(drain(&views.agent));
        got[1].extend(drain(&views.hand));
    }
    // Nothing follows the last frame.
    std::thread::sleep(Duration::from_millis(300));
    got[0].extend(drain(&views.agent));
    got[1].extend(drain(&views.hand));
    let summary = camera.stop();
    assert!(drain(&views.masks).is_empty(), "a replay has no masks");

    for (view, (frames, recorded)) in got.iter().zip(&recorded).enumerate() {
        let id = [CameraId::Agent, CameraId::Hand][view];
        assert_eq!(frames.len(), OFFSETS.len(), "{id:?}: {summary:?}");
        let start_ns = frames[0].header.capture_ns;
        for (k, frame) in frames.iter().enumerate() {
            let h = &frame.header;
            assert_eq!(CameraId::try_from(h.camera), Ok(id));
            assert_eq!(PixelFormat::try_from(h.format), Ok(PixelFormat::Rgb8));
            assert_eq!((h.width, h.height, h.stride_bytes), (W, H, W * 3));
            assert!(
                frame.bytes == recorded[k],
                "{id:?} frame {k} differs from the recording"
            );
            assert_eq!(
                h.capture_ns - start_ns,
                OFFSETS[k] * PERIOD_NS,
                "{id:?} frame {k}"
            );
        }
    }
    // Both recordings start together, so both views carry the same capture times.
    let times = |g: &Vec<Frame>| g.iter().map(|f| f.header.capture_ns).collect::<Vec<_>>();
    assert_eq!(times(&got[0]), times(&got[1]));
    assert_eq!(summary["agent_dropped"] + summary["hand_dropped"], 0.0);
}
