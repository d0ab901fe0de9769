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
