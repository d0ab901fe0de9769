//! flowrt-camera's synthetic backend as a real process: both views and the masks reach a
//! subscriber in this process with correct headers, at 30 Hz +- 1 frame over 5 s.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use flowrt_runtime::msg::{CONTRACT_VERSION, CameraId, FrameHeader, PixelFormat};
use flowrt_runtime::time::NS_PER_S;
use flowrt_tests::camera::{Camera, Frame, drain};

const AGENT: (u32, u32) = (640, 480);
const HAND: (u32, u32) = (320, 240);

fn check_header(h: &FrameHeader, camera: CameraId, format: PixelFormat, (w, h_px): (u32, u32)) {
    assert_eq!(h.contract, CONTRACT_VERSION);
    assert_eq!(CameraId::try_from(h.camera), Ok(camera));
    assert_eq!(PixelFormat::try_from(h.format), Ok(format));
    assert_eq!((h.width, h.height), (w, h_px));
    assert_eq!(h.stride_bytes, w * format.bytes_per_pixel());
    assert!(h.publish_ns >= h.capture_ns && h.capture_ns > 0, "{h:?}");
}

#[test]
fn both_views_and_masks_arrive_at_30_hz_with_correct_headers() {
    let (camera, views) = Camera::start(
        "publish",
        &format!(
            "[cameras.agent]\nwidth = {}\nheight = {}\n[cameras.hand]\nwidth = {}\nheight = {}\n",
            AGENT.0, AGENT.1, HAND.0, HAND.1
        ),
    );
    let (mut agent, mut hand, mut masks) = (Vec::<Frame>::new(), Vec::new(), Vec::new());
    let end = Instant::now() + Duration::from_millis(6_500);
    while Instant::now() < end {
        views.agent.wait(Duration::from_millis(50)).unwrap();
        agent.extend(drain(&views.agent));
        hand.extend(drain(&views.hand));
        masks.extend(drain(&views.masks));
    }
    let summary = camera.stop();
    assert!(agent.len() > 150, "only {} agent frames", agent.len());

    for f in &agent {
        check_header(&f.header, CameraId::Agent, PixelFormat::Rgb8, AGENT);
        assert_eq!(f.bytes.len(), f.header.payload_len());
    }
    for f in &hand {
        check_header(&f.header, CameraId::Hand, PixelFormat::Rgb8, HAND);
        assert_eq!(f.bytes.len(), f.header.payload_len());
    }
    for f in &masks {
        check_header(&f.header, CameraId::Agent, PixelFormat::Label8, AGENT);
        assert_eq!(f.bytes.len(), (AGENT.0 * AGENT.1) as usize);
        assert!(
            f.bytes.iter().any(|&l| l != 0),
            "the task's objects are labelled"
        );
    }
    // One tick makes one frame of each, stamped with one capture time.
    for others in [&hand, &masks] {
        let capture: HashMap<u64, u64> = others
            .iter()
            .map(|f| (f.header.seq, f.header.capture_ns))
            .collect();
        let matched = agent
            .iter()
            .filter(|a| capture.get(&a.header.seq) == Some(&a.header.capture_ns))
            .count();
        assert!(
            matched + 2 >= agent.len(),
            "{matched} of {} matched",
            agent.len()
        );
    }
    assert!(agent.windows(2).all(|w| w[1].header.seq > w[0].header.seq));
    assert!(
        agent
            .windows(2)
            .all(|w| w[1].header.capture_ns > w[0].header.capture_ns)
    );

    // 5 s of capture times, after a second of warm-up; seqs count frames this process lost too.
    let t0 = agent[0].header.capture_ns + NS_PER_S;
    let window: Vec<&FrameHeader> = agent
        .iter()
        .map(|f| &f.header)
        .filter(|h| (t0..t0 + 5 * NS_PER_S).contains(&h.capture_ns))
        .collect();
    let frames = window.last().unwrap().seq - window[0].seq + 1;
    eprintln!("{frames} agent frames captured in 5 s; summary {summary:?}");
    assert!(
        (149..=151).contains(&frames),
        "{frames} frames in 5 s (summary {summary:?})"
    );
    assert_eq!(summary["agent_frames"], summary["hand_frames"]);
    assert_eq!(summary["agent_frames"], summary["masks"]);
    assert!(summary["agent_frames"] >= agent.len() as f64);
}
