//! Recordings ready to watch: with `[recorder] agent = "jpeg"` and `hand = "h264"` the recorder
//! writes foxglove.CompressedImage and foxglove.CompressedVideo (keyframes first, with SPS/PPS),
//! `/tf` FrameTransforms of the TCP, the flow's outlines as ImageAnnotations; each decodes with
//! foxglove's own types and flowrt's readers, and every topic the shipped Foxglove layout
//! (`docs/foxglove/flowrt.json`) names is in the recording. Once against test publishers (exact
//! counts), once in a whole `flowrt up` deployment.

use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use flowrt_episode::{Recording, decode::FrameDecoder, h264};
use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{
    self, EventKind, FlowHeader, FrameHeader, Reason, RobotState, ServoEvent, topic,
};
use flowrt_tests::{KillOnDrop, command, free_port, unique_namespace};
use foxglove::Decode;

const W: u32 = 64;
const H: u32 = 48;
const FRAMES: u32 = 20;

/// The topics the layout's panels read: image and annotation topics, 3D topics, message paths.
fn layout_topics() -> BTreeSet<String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/foxglove/flowrt.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut topics = BTreeSet::new();
    // A message path's topic ends at its first field, index or filter.
    let topic_of = |p: &str| p.split(['.', '{', '[']).next().unwrap_or("").to_owned();
    for (id, panel) in layout["configById"].as_object().unwrap() {
        let mode = &panel["imageMode"];
        if let Some(t) = mode["imageTopic"].as_str() {
            topics.insert(t.to_owned());
        }
        for key in [&mode["annotations"], &panel["topics"]] {
            if let Some(map) = key.as_object() {
                topics.extend(map.keys().cloned());
            }
        }
        for p in panel["paths"].as_array().into_iter().flatten() {
            topics.insert(topic_of(p["value"].as_str().unwrap()));
        }
        if let Some(t) = panel["topicPath"].as_str() {
            topics.insert(topic_of(t));
        }
        assert!(
            id.starts_with("Plot!")
                || id.starts_with("Image!")
                || id.starts_with("3D!")
                || id.starts_with("StateTransitions!")
                || id.starts_with("RawMessages!"),
            "{id}: a panel the test does not read"
        );
    }
    topics
}

/// The (topic, first field) of every message path of the layout: `/robot/state.tcp_pose[0]` is
/// (`/robot/state`, `tcp_pose`), `/servo/events{kind=="Late"}.chunk_id` (`/servo/events`, `chunk_id`).
fn layout_fields() -> BTreeSet<(String, String)> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/foxglove/flowrt.json");
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let mut fields = BTreeSet::new();
    for panel in layout["configById"].as_object().unwrap().values() {
        for p in panel["paths"].as_array().into_iter().flatten() {
            let value = p["value"].as_str().unwrap();
            let split = value.find(['.', '{']).unwrap_or(value.len());
            let (topic, mut rest) = value.split_at(split);
            if rest.starts_with('{') {
                rest = &rest[rest.find('}').unwrap() + 1..];
            }
            let field = rest
                .trim_start_matches('.')
                .split(['.', '['])
                .next()
                .unwrap();
            fields.insert((topic.to_owned(), field.to_owned()));
        }
    }
    fields
}

/// Schema name of every channel of a complete file.
fn schemas(bytes: &[u8]) -> BTreeMap<String, String> {
    let summary = mcap::Summary::read(bytes)
        .unwrap()
        .expect("a complete file");
    summary
        .channels
        .values()
        .map(|c| (c.topic.clone(), c.schema.as_ref().unwrap().name.clone()))
        .collect()
}

/// Checks what every compressed recording must hold; returns messages per topic.
fn check_recording(file: &Path) -> BTreeMap<String, u64> {
    let bytes = std::fs::read(file).unwrap();
    let schema_of = schemas(&bytes);
    assert_eq!(schema_of["/frames/agent"], "foxglove.CompressedImage");
    assert_eq!(schema_of["/frames/hand"], "foxglove.CompressedVideo");
    assert_eq!(schema_of["/tf"], "foxglove.FrameTransform");
    assert_eq!(schema_of["/flow/annotations"], "foxglove.ImageAnnotations");
    assert_eq!(schema_of["/flow"], "foxglove.RawImage");
    for t in layout_topics() {
        assert!(
            schema_of.contains_key(&t),
            "the layout reads {t}, not in {schema_of:?}"
        );
    }
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut first_hand = true;
    let mut decoder = FrameDecoder::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        match m.channel.topic.as_str() {
            "/tf" => {
                let t = foxglove::messages::FrameTransform::decode(&m.data[..]).unwrap();
                assert_eq!(t.parent_frame_id, "base");
                assert!(
                    ["tcp", "tcp_target"].contains(&t.child_frame_id.as_str()),
                    "{t:?}"
                );
                let q = t.rotation.unwrap();
                let n = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
                assert!((n - 1.0).abs() < 1e-9, "{q:?}");
            }
            "/frames/agent" => {
                let c = foxglove::messages::CompressedImage::decode(&m.data[..]).unwrap();
                assert_eq!((c.format.as_str(), c.frame_id.as_str()), ("jpeg", "agent"));
                let img = decoder.decode(&m).unwrap().expect("a JPEG decodes alone");
                assert_eq!(
                    (img.encoding.as_str(), img.data.len()),
                    ("rgb8", (img.width * img.height * 3) as usize)
                );
            }
            "/frames/hand" => {
                let v = foxglove::messages::CompressedVideo::decode(&m.data[..]).unwrap();
                assert_eq!((v.format.as_str(), v.frame_id.as_str()), ("h264", "hand"));
                let nals: Vec<u8> = h264::nal_units(&v.data).map(h264::nal_type).collect();
                if first_hand {
                    assert!(
                        nals.contains(&5) && nals.contains(&7) && nals.contains(&8),
                        "the file's first video frame is an IDR with SPS/PPS: {nals:?}"
                    );
                    first_hand = false;
                }
                assert!(
                    decoder.decode(&m).unwrap().is_some(),
                    "an H.264 frame did not decode"
                );
            }
            "/flow/annotations" => {
                foxglove::messages::ImageAnnotations::decode(&m.data[..]).unwrap();
            }
            _ => {}
        }
    }
    // Every field a plot reads is in the recorded JSON.
    let rec = Recording::open(file).unwrap();
    for (topic, field) in layout_fields() {
        let values: Vec<serde_json::Value> = rec.json(&topic).unwrap();
        assert!(
            values.iter().any(|v| v.get(&field).is_some()),
            "the layout plots {topic}.{field}, which no message holds"
        );
    }
    // flowrt's own reader decodes both cameras whatever their encoding.
    for topic in ["/frames/agent", "/frames/hand"] {
        let n = rec.frames(topic).unwrap().map(|f| f.unwrap()).count() as u64;
        assert_eq!(n, counts[topic], "{topic}");
    }
    counts
}

fn picture(t: u32) -> Vec<u8> {
    (0..W * H)
        .flat_map(|i| {
            let (x, y) = (i % W + 2 * t, i / W);
            [(x * 3) as u8, (y * 4) as u8, 100]
        })
        .collect()
}

#[test]
fn jpeg_and_h264_cameras_tf_and_flow_outlines_are_recorded_and_decode() {
    let dir = tempfile::tempdir().unwrap();
    let namespace = unique_namespace("rec_formats");
    let config = dir.path().join("flowrt.toml");
    std::fs::write(
        &config,
        format!(
            "[bus]\nnamespace = \"{namespace}\"\n[recorder]\ndirectory = \"{}\"\nframe_every = 1\nchunk_kib = 64\n\
             agent = \"jpeg\"\nhand = \"h264\"\nh264_kbps = 500\n",
            dir.path().join("rec").display()
        ),
    )
    .unwrap();
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let mut child = KillOnDrop(
        command("flowrt-recorder")
            .arg("--config")
            .arg(&config)
            .env("NOTIFY_SOCKET", &sock_path)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut buf = [0u8; 512];
    loop {
        let n = sock
            .recv(&mut buf)
            .expect("the recorder did not report ready");
        if String::from_utf8_lossy(&buf[..n]).contains("READY=1") {
            break;
        }
    }

    let bus = Bus::builder()
        .namespace(&namespace)
        .name("producer")
        .create()
        .unwrap();
    let frame_len = (W * H * 3) as usize;
    let agent = bus
        .slice_publisher(topic::FRAMES_AGENT)
        .max_len(frame_len)
        .create()
        .unwrap();
    let hand = bus
        .slice_publisher(topic::FRAMES_HAND)
        .max_len(frame_len)
        .create()
        .unwrap();
    let flow = bus
        .slice_publisher(topic::FLOW)
        .max_len(2 * 8 * 8)
        .create()
        .unwrap();
    let state = bus.publisher(topic::ROBOT_STATE).create().unwrap();
    let events = bus.publisher(topic::SERVO_EVENTS).create().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let t0 = flowrt_runtime::time::now_ns();
    for t in 0..FRAMES {
        for (camera, p) in [(msg::CameraId::Agent, &agent), (msg::CameraId::Hand, &hand)] {
            let mut loan = p.loan(frame_len).unwrap();
            loan.payload_mut().copy_from_slice(&picture(t));
            *loan.header_mut() = FrameHeader {
                camera: camera.code(),
                width: W,
                height: H,
                stride_bytes: W * 3,
                capture_ns: flowrt_runtime::time::now_ns(),
                ..Default::default()
            };
            loan.send().unwrap();
        }
        // 10 robot states 2 ms apart per frame: 400 ms in all, so 20 instants of /tf at 50 Hz.
        for k in 0..10 {
            let i = f64::from(t * 10 + k);
            state
                .send(RobotState {
                    robot_mode: 7,
                    host_ns: t0 + (t * 10 + k) as u64 * 2_000_000,
                    tcp_pose: [0.4 + 1e-3 * i, -0.5, 0.3, 0.0, 3.1, 0.0],
                    target_pose: [0.4 + 1e-3 * (i + 1.0), -0.5, 0.3, 0.0, 3.1, 0.0],
                    ..Default::default()
                })
                .unwrap();
        }
        if t % 5 == 0 {
            let mut loan = flow.loan(2 * 8 * 8).unwrap();
            loan.payload_mut().fill(0);
            loan.payload_mut()[3 * 8 + 3] = 1;
            *loan.header_mut() = FlowHeader {
                h_f: 2,
                width: 8,
                height: 8,
                t_obs_ns: flowrt_runtime::time::now_ns(),
                ..Default::default()
            };
            loan.send().unwrap();
            events
                .send(ServoEvent::new(
                    EventKind::Accepted,
                    Reason::None,
                    u64::from(t),
                    flowrt_runtime::time::now_ns(),
                    0.0,
                ))
                .unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: kill has no memory-safety preconditions.
    unsafe { libc::kill(child.0.id() as i32, libc::SIGTERM) };
    let status = child.0.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "recorder exited with {status}: {err}");

    let files: Vec<PathBuf> = std::fs::read_dir(dir.path().join("rec"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let counts = check_recording(&files[0]);
    assert_eq!(counts["/frames/agent"], u64::from(FRAMES), "{counts:?}");
    assert_eq!(counts["/frames/hand"], u64::from(FRAMES), "{counts:?}");
    assert_eq!(counts["/robot/state"], 200, "{counts:?}");
    assert_eq!(counts["/tf"], 2 * 20, "{counts:?}");
    assert_eq!(counts["/flow"], 4, "{counts:?}");
    assert_eq!(counts["/flow/annotations"], 4, "{counts:?}");

    // The JPEG frames are close to what was published.
    let rec = Recording::open(&files[0]).unwrap();
    let first = rec
        .frames("/frames/agent")
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    let mae = picture(0)
        .iter()
        .zip(first.image.data.iter())
        .map(|(a, b)| f64::from(a.abs_diff(*b)))
        .sum::<f64>()
        / f64::from(W * H * 3);
    assert!(mae < 4.0, "JPEG frame 0 is {mae} off per channel");

    let info = command("flowrt")
        .args(["episode", "info"])
        .arg(&files[0])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(info.status.success(), "{text}");
    assert!(
        text.contains("agent_encoding: jpeg")
            && text.contains("hand_encoding: h264")
            && text.contains("encode_errors: 0")
            && text.contains("/tf: 40 messages"),
        "{text}"
    );
}

/// The whole loop with compressed cameras: the same checks on what a real deployment records.
#[test]
fn a_deployment_with_compressed_cameras_records_a_watchable_episode() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("flowrt.toml");
    std::fs::write(
        &cfg,
        format!(
            "[bus]\nnamespace = \"{}\"\n[robot]\nrtde_port = {}\ndashboard_port = {}\nscript_port = {}\n\
             [ursim]\nprimary_port = 0\nrealtime_port = 0\n[recorder]\ndirectory = \"{}\"\nagent = \"jpeg\"\nhand = \"h264\"\n",
            unique_namespace("rec_formats_up"),
            free_port(),
            free_port(),
            free_port(),
            dir.path().join("rec").display()
        ),
    )
    .unwrap();
    let out = command("flowrt")
        .args(["up", "--seconds", "8", "--config"])
        .arg(&cfg)
        .arg("--log-dir")
        .arg(dir.path().join("logs"))
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "flowrt up: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let files: Vec<PathBuf> = std::fs::read_dir(dir.path().join("rec"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let counts = check_recording(&files[0]);
    for topic in [
        "/frames/agent",
        "/frames/hand",
        "/robot/state",
        "/tf",
        "/servo/events",
    ] {
        assert!(
            counts.get(topic).copied().unwrap_or(0) > 0,
            "no {topic}: {counts:?}"
        );
    }
}
