//! The recording format and the playback timing, on recordings written to a temp directory.

use super::*;

const W: u32 = 4;
const H: u32 = 2;
const FRAME: usize = (W * H * 3) as usize;

fn camera(dir: &Path) -> rt_config::Camera {
    rt_config::Camera {
        backend: rt_config::Backend::Replay,
        device: dir.display().to_string(),
        width: W,
        height: H,
        fps: 30,
        stall_ms: 500.0,
    }
}

/// A recording of frames filled with 1, 2, ... captured at `times_ns`.
fn record(times_ns: &[u64]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut index = format!("{INDEX_HEADER}\n");
    for (k, t) in times_ns.iter().enumerate() {
        let name = format!("{k:06}.rgb");
        std::fs::write(dir.path().join(&name), vec![k as u8 + 1; FRAME]).unwrap();
        index += &format!("{t}\t{name}\n");
    }
    std::fs::write(dir.path().join(INDEX_FILE), index).unwrap();
    dir
}

fn frame(replay: &mut Replay, deadline_ns: u64) -> (Grab, u8) {
    let mut rgb = vec![0; FRAME];
    let grab = replay.grab(deadline_ns, &mut rgb).unwrap();
    (grab, rgb[0])
}

#[test]
fn frames_play_at_their_offsets_restamped_from_the_first_tick() {
    let dir = record(&[5_000, 105_000, 205_000]);
    let mut r = Replay::open("agent", &camera(dir.path())).unwrap();
    let f = |capture_ns| Grab::Frame {
        capture_ns,
        skipped: 0,
    };
    assert_eq!(frame(&mut r, 1_000_000), (f(1_000_000), 1));
    assert_eq!(frame(&mut r, 1_050_000).0, Grab::Pending);
    assert_eq!(frame(&mut r, 1_100_000), (f(1_100_000), 2));
    assert_eq!(frame(&mut r, 1_230_000), (f(1_200_000), 3));
    assert_eq!(frame(&mut r, 1_300_000).0, Grab::Ended);
}

#[test]
fn a_late_tick_skips_to_the_newest_due_frame() {
    let dir = record(&[0, 100, 200, 300]);
    let mut r = Replay::open("hand", &camera(dir.path())).unwrap();
    frame(&mut r, 10);
    let (grab, value) = frame(&mut r, 10 + 250);
    assert_eq!(
        grab,
        Grab::Frame {
            capture_ns: 210,
            skipped: 1
        }
    );
    assert_eq!(value, 3);
}

#[test]
fn bad_recordings_name_the_file_and_the_fix() {
    let missing = Replay::open("agent", &camera(Path::new("/nonexistent/rec"))).unwrap_err();
    assert!(
        missing.to_string().contains("/nonexistent/rec/index.tsv"),
        "{missing}"
    );
    assert!(
        missing.to_string().contains("cameras.agent.device"),
        "{missing}"
    );

    let dir = record(&[0, 100]);
    std::fs::write(dir.path().join("000001.rgb"), [0u8; 5]).unwrap();
    let short = Replay::open("agent", &camera(dir.path()))
        .unwrap_err()
        .to_string();
    assert!(
        short.contains("000001.rgb") && short.contains("width and height"),
        "{short}"
    );

    let dir = record(&[100, 100]);
    let same = Replay::open("agent", &camera(dir.path()))
        .unwrap_err()
        .to_string();
    assert!(same.contains("strictly increase"), "{same}");

    std::fs::write(dir.path().join(INDEX_FILE), "time file\n").unwrap();
    let header = Replay::open("agent", &camera(dir.path()))
        .unwrap_err()
        .to_string();
    assert!(header.contains("first line"), "{header}");
}

/// An MCAP episode as flowrt-recorder writes it, with agent frames filled with 1, 2, ...
/// captured at `times_ns` (CLOCK_MONOTONIC) and one hand frame.
fn record_mcap(times_ns: &[u64], width: u32) -> tempfile::TempDir {
    use flowrt_episode::{Channel, EpisodeWriter, RawImage};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("episode.mcap");
    let mut writer = EpisodeWriter::create(&path, rt_config::Compression::Lz4, 256).unwrap();
    fn image(data: &[u8], width: u32) -> RawImage<'_> {
        RawImage {
            stamp_unix_ns: 0,
            frame_id: "camera",
            width,
            height: H,
            encoding: "rgb8",
            step: width * 3,
            data,
        }
    }
    for (k, &t) in times_ns.iter().enumerate() {
        let data = vec![k as u8 + 1; (width * H * 3) as usize];
        writer
            .write_image(Channel::FramesAgent, image(&data, width), t + 7, t)
            .unwrap();
    }
    let hand = vec![99; (width * H * 3) as usize];
    writer
        .write_image(Channel::FramesHand, image(&hand, width), 1, 1)
        .unwrap();
    writer.finish(&Default::default()).unwrap();
    dir
}

#[test]
fn an_mcap_episode_plays_its_cameras_channel_at_its_capture_times() {
    let dir = record_mcap(&[2_000_000, 2_100_000, 2_250_000], W);
    let episode = dir.path().join("episode.mcap");
    let mut r = Replay::open("agent", &camera(&episode)).unwrap();
    let f = |capture_ns| Grab::Frame {
        capture_ns,
        skipped: 0,
    };
    assert_eq!(frame(&mut r, 500), (f(500), 1));
    assert_eq!(frame(&mut r, 100_500), (f(100_500), 2));
    assert_eq!(frame(&mut r, 250_500), (f(250_500), 3));
    assert_eq!(frame(&mut r, 400_000).0, Grab::Ended);
    let mut hand = Replay::open("hand", &camera(&episode)).unwrap();
    assert_eq!(frame(&mut hand, 10), (f(10), 99));
}

#[test]
fn an_mcap_episode_of_another_size_names_the_keys_to_set() {
    let dir = record_mcap(&[0, 100], W * 2);
    let err = Replay::open("agent", &camera(&dir.path().join("episode.mcap")))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("/frames/agent") && err.contains("8x2"),
        "{err}"
    );
    assert!(err.contains("cameras.agent is 4x2"), "{err}");
}
