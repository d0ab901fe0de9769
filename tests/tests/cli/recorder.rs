//! flowrt-recorder against real publishers: every topic lands in an MCAP file that the mcap crate
//! opens with well-known schemas; `flowrt episode info/metrics` read it; a recorder killed with
//! SIGKILL leaves a file readable up to its last chunk, which `flowrt episode recover` completes;
//! a write failure (the file-size limit standing in for a full disk) is reported while the
//! recorder keeps running and exits cleanly.

use std::collections::BTreeMap;
use std::os::unix::net::UnixDatagram;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{
    self, ActionChunk, EventKind, FrameHeader, Reason, RobotState, ServoEvent, topic,
};
use flowrt_tests::{KillOnDrop, command, unique_namespace};

struct Setup {
    dir: tempfile::TempDir,
    config: PathBuf,
    namespace: String,
}

fn setup(test: &str, extra: &str) -> Setup {
    let dir = tempfile::tempdir().unwrap();
    let namespace = unique_namespace(test);
    let config = dir.path().join("flowrt.toml");
    let rec_dir = dir.path().join("rec");
    // Small chunks, so that a few seconds of data span several, unless the test sets its own.
    let chunk = if extra.contains("chunk_kib") {
        ""
    } else {
        "chunk_kib = 64\n"
    };
    std::fs::write(
        &config,
        format!(
            "[bus]\nnamespace = \"{namespace}\"\n[recorder]\ndirectory = \"{}\"\nframe_every = 1\n{chunk}{extra}",
            rec_dir.display()
        ),
    )
    .unwrap();
    Setup {
        dir,
        config,
        namespace,
    }
}

/// Starts the recorder and waits for READY=1 on our own notify socket.
fn start(s: &Setup, limit_file_bytes: Option<u64>) -> KillOnDrop {
    let sock_path = s.dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let mut cmd = command("flowrt-recorder");
    cmd.arg("--config")
        .arg(&s.config)
        .env("NOTIFY_SOCKET", &sock_path)
        .stderr(Stdio::piped());
    if let Some(limit) = limit_file_bytes {
        // SAFETY: setrlimit and signal are async-signal-safe.
        unsafe {
            cmd.pre_exec(move || {
                let lim = libc::rlimit {
                    rlim_cur: limit,
                    rlim_max: limit,
                };
                libc::setrlimit(libc::RLIMIT_FSIZE, &lim);
                // Past the limit, writes fail with EFBIG instead of killing the process.
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                Ok(())
            });
        }
    }
    let child = KillOnDrop(cmd.spawn().unwrap());
    let mut buf = [0u8; 512];
    loop {
        let n = sock
            .recv(&mut buf)
            .expect("the recorder did not report ready");
        if String::from_utf8_lossy(&buf[..n]).contains("READY=1") {
            break;
        }
    }
    std::fs::remove_file(&sock_path).unwrap();
    child
}

struct Producer {
    _bus: Bus,
    agent: flowrt_runtime::bus::SlicePublisher<FrameHeader>,
    hand: flowrt_runtime::bus::SlicePublisher<FrameHeader>,
    actions: flowrt_runtime::bus::Publisher<ActionChunk>,
    state: flowrt_runtime::bus::Publisher<RobotState>,
    events: flowrt_runtime::bus::Publisher<ServoEvent>,
}

const W: u32 = 32;
const H: u32 = 24;

impl Producer {
    fn new(namespace: &str, max_frame: usize) -> Self {
        let bus = Bus::builder()
            .namespace(namespace)
            .name("producer")
            .create()
            .unwrap();
        Self {
            agent: bus
                .slice_publisher(topic::FRAMES_AGENT)
                .max_len(max_frame)
                .create()
                .unwrap(),
            hand: bus
                .slice_publisher(topic::FRAMES_HAND)
                .max_len(max_frame)
                .create()
                .unwrap(),
            actions: bus.publisher(topic::ACTIONS).create().unwrap(),
            state: bus.publisher(topic::ROBOT_STATE).create().unwrap(),
            events: bus.publisher(topic::SERVO_EVENTS).create().unwrap(),
            _bus: bus,
        }
    }

    fn frame(&self, hand: bool, w: u32, h: u32, value: u8) {
        let p = if hand { &self.hand } else { &self.agent };
        let mut loan = p.loan((w * h * 3) as usize).unwrap();
        loan.payload_mut().fill(value);
        *loan.header_mut() = FrameHeader {
            camera: if hand {
                msg::CameraId::Hand.code()
            } else {
                msg::CameraId::Agent.code()
            },
            width: w,
            height: h,
            stride_bytes: w * 3,
            capture_ns: flowrt_runtime::time::now_ns(),
            ..Default::default()
        };
        loan.send().unwrap();
    }

    /// Chunk `id` with actions whose x-delta grows quadratically, so jerkiness is known.
    fn chunk(&self, id: u64) {
        let mut c = ActionChunk {
            chunk_id: id,
            dt_ns: 100_000_000,
            t_obs_ns: flowrt_runtime::time::now_ns(),
            ..Default::default()
        };
        for k in 0..16 {
            let t = (id * 4 + k) as f64;
            c.push([0.001 * t * t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04])
                .unwrap();
        }
        self.actions.send(c).unwrap();
        let now = flowrt_runtime::time::now_ns();
        self.events
            .send(ServoEvent::new(
                EventKind::Accepted,
                Reason::None,
                id,
                now,
                0.0,
            ))
            .unwrap();
    }

    fn executing(&self, chunk: u64, index: u32) {
        self.state
            .send(RobotState {
                chunk_id: chunk,
                action_index: index,
                host_ns: flowrt_runtime::time::now_ns(),
                ..Default::default()
            })
            .unwrap();
    }
}

fn episodes(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("rec"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

fn stop(mut child: KillOnDrop) -> String {
    // SAFETY: kill has no memory-safety preconditions.
    unsafe { libc::kill(child.0.id() as i32, libc::SIGTERM) };
    let status = child.0.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(child.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "recorder exited with {status}: {err}");
    err
}

fn pause() {
    std::thread::sleep(Duration::from_millis(3));
}

#[test]
fn every_topic_is_recorded_with_well_known_schemas_and_read_back() {
    let s = setup("rec_all", "");
    let child = start(&s, None);
    let p = Producer::new(&s.namespace, (W * H * 3) as usize);
    std::thread::sleep(Duration::from_millis(100)); // let the recorder connect to the publishers
    for i in 0..20 {
        p.frame(false, W, H, i as u8);
        p.frame(true, W, H, i as u8);
        pause();
    }
    for id in 1..=4u64 {
        p.chunk(id);
        for index in 0..4 {
            // The servo reports each action on many ticks; metrics count it once.
            for _ in 0..3 {
                p.executing(id, index);
            }
            pause();
        }
    }
    let now = flowrt_runtime::time::now_ns();
    p.events
        .send(ServoEvent::new(
            EventKind::Rejected,
            Reason::NonFinite,
            5,
            now,
            0.0,
        ))
        .unwrap();
    p.events
        .send(ServoEvent::new(EventKind::Late, Reason::None, 4, now, 0.0))
        .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    stop(child);

    let files = episodes(s.dir.path());
    assert_eq!(files.len(), 1, "{files:?}");
    let bytes = std::fs::read(&files[0]).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a complete file has a summary");
    let mut schema_of = BTreeMap::new();
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        schema_of.insert(
            ch.topic.clone(),
            (
                schema.name.clone(),
                schema.encoding.clone(),
                ch.message_encoding.clone(),
            ),
        );
    }
    assert_eq!(
        schema_of["/frames/agent"],
        (
            "foxglove.RawImage".into(),
            "protobuf".into(),
            "protobuf".into()
        )
    );
    assert_eq!(
        schema_of["/actions"],
        (
            "flowrt.ActionChunk".into(),
            "jsonschema".into(),
            "json".into()
        )
    );
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        *counts.entry(m.unwrap().channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(counts["/frames/agent"], 20);
    assert_eq!(counts["/frames/hand"], 20);
    assert_eq!(counts["/actions"], 4);
    assert_eq!(counts["/robot/state"], 48);
    assert_eq!(counts["/servo/events"], 6);

    let info = command("flowrt")
        .args(["episode", "info"])
        .arg(&files[0])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(info.status.success(), "{text}");
    assert!(
        text.contains("task: 1")
            && text.contains("/frames/agent: 20 messages")
            && text.contains("lost/robot/state: 0"),
        "{text}"
    );

    let metrics = command("flowrt")
        .args(["episode", "metrics"])
        .arg(&files[0])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&metrics.stdout);
    assert!(metrics.status.success(), "{text}");
    // Executed x-deltas 0.001 t^2 for t = 0..16: second difference 0.002, so J = 0.002^2.
    assert!(
        text.contains("jerkiness: 4.000000e-6 over 16 executed actions"),
        "{text}"
    );
    assert!(
        text.contains("4 chunks executed, 4 with exactly h_e = 4"),
        "{text}"
    );
    assert!(
        text.contains("rejected 1")
            && text.contains("late 1")
            && text.contains("rejected NonFinite: 1"),
        "{text}"
    );
}

/// A recorder started (or restarted) while a publisher runs says what it missed: every state
/// is either in the episode, lost on the bus, or counted as published before it started.
#[test]
fn samples_published_before_a_recorder_started_are_counted_not_hidden() {
    let s = setup("rec_missed", "");
    let p = Producer::new(&s.namespace, (W * H * 3) as usize);
    for k in 0..1000 {
        p.executing(1, k);
    }
    let child = start(&s, None);
    std::thread::sleep(Duration::from_millis(100));
    for k in 0..50 {
        p.executing(2, k);
        pause();
    }
    std::thread::sleep(Duration::from_millis(100));
    stop(child);
    let info = command("flowrt")
        .args(["episode", "info"])
        .arg(&episodes(s.dir.path())[0])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    let value = |key: &str| -> u64 {
        text.lines()
            .find_map(|l| l.trim().strip_prefix(key)?.strip_prefix(": "))
            .unwrap_or_else(|| panic!("no {key} in:\n{text}"))
            .parse()
            .unwrap()
    };
    let recorded = value("messages/robot/state");
    let missed = value("missed_before_start/robot/state");
    let lost = value("lost/robot/state");
    assert!(
        missed > 0,
        "the states sent before the start went uncounted:\n{text}"
    );
    assert_eq!(recorded + missed + lost, 1050, "{text}");
}

/// At the default 4 MiB chunk a run of robot states fills no chunk for minutes; the recorder
/// closes the open one every `recorder.flush_ms` (500 ms) anyway, so a SIGKILL loses at most that.
#[test]
fn a_killed_recorder_loses_at_most_flush_ms_at_the_default_chunk_size() {
    let s = setup("rec_flush", "chunk_kib = 4096\n");
    let mut child = start(&s, None);
    let p = Producer::new(&s.namespace, (W * H * 3) as usize);
    std::thread::sleep(Duration::from_millis(100));
    let (begin, mut sent) = (Instant::now(), Vec::new());
    while begin.elapsed() < Duration::from_secs(2) {
        p.executing(1, sent.len() as u32);
        sent.push(flowrt_runtime::time::now_ns());
        pause();
    }
    let kill_ns = flowrt_runtime::time::now_ns();
    child.0.kill().unwrap();
    child.0.wait().unwrap();

    let bytes = std::fs::read(&episodes(s.dir.path())[0]).unwrap();
    let readable =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap()
            .map_while(Result::ok)
            .filter(|m| m.channel.topic == "/robot/state")
            .count();
    // Everything older than one flush period (plus a poll and a loaded machine's slack) is there.
    let bound_ns = 500_000_000 + 300_000_000;
    let due = sent.iter().filter(|&&t| t + bound_ns < kill_ns).count();
    println!(
        "{} states sent, {readable} readable after the kill, {due} due",
        sent.len()
    );
    assert!(
        readable >= due,
        "{readable} of {} states readable; {due} were sent over 800 ms before the kill",
        sent.len()
    );
}

#[test]
fn a_killed_recorder_leaves_a_readable_file_that_recover_completes() {
    let s = setup("rec_kill", "");
    let mut child = start(&s, None);
    let (w, h) = (160, 120);
    let p = Producer::new(&s.namespace, (w * h * 3) as usize);
    std::thread::sleep(Duration::from_millis(100));
    // Enough data for several 64 KiB chunks (frames of noise-free colour compress well, so vary them).
    for i in 0..120u32 {
        p.frame(false, w, h, (i * 37 % 251) as u8);
        for k in 0..10 {
            p.executing(1, k);
        }
        pause();
    }
    std::thread::sleep(Duration::from_millis(100));
    child.0.kill().unwrap();
    child.0.wait().unwrap();

    let files = episodes(s.dir.path());
    let info = command("flowrt")
        .args(["episode", "info"])
        .arg(&files[0])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("incomplete") && text.contains("flowrt episode recover"),
        "{text}"
    );
    let readable: u64 = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("/frames/agent: "))
        .map(|l| l.trim_end_matches(" messages").parse::<u64>().unwrap())
        .sum();
    assert!(readable > 0, "nothing readable in the crashed file: {text}");

    let fixed = s.dir.path().join("fixed.mcap");
    let out = command("flowrt")
        .args(["episode", "recover"])
        .arg(&files[0])
        .arg("--out")
        .arg(&fixed)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&fixed).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "the recovered file has an index"
    );
    let n = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/frames/agent")
        .count();
    assert_eq!(n as u64, readable);

    // Several files at once, as `flowrt episode info recordings/*.mcap` hands them over: one
    // report each, headed by its path.
    let both = command("flowrt")
        .args(["episode", "info"])
        .arg(&files[0])
        .arg(&fixed)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&both.stdout);
    assert!(both.status.success(), "{text}");
    for file in [&files[0], &fixed] {
        let path = file.display().to_string();
        assert!(
            text.lines().any(|l| l == path),
            "no report of {path}:\n{text}"
        );
    }
    assert_eq!(text.matches("/frames/agent: ").count(), 2, "{text}");
    let metrics = command("flowrt")
        .args(["episode", "metrics"])
        .arg(&fixed)
        .arg(&fixed)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&metrics.stdout);
    assert!(metrics.status.success(), "{text}");
    assert_eq!(text.matches("jerkiness: ").count(), 2, "{text}");
    assert_eq!(
        text.lines()
            .filter(|l| *l == fixed.display().to_string())
            .count(),
        2,
        "{text}"
    );
}

#[test]
fn a_write_failure_is_reported_and_the_recorder_keeps_running() {
    let s = setup("rec_full", "compression = \"none\"\n");
    let child = start(&s, Some(256 * 1024));
    let (w, h) = (320, 240);
    let p = Producer::new(&s.namespace, (w * h * 3) as usize);
    std::thread::sleep(Duration::from_millis(100));
    let started = Instant::now();
    for i in 0..30u32 {
        // The publisher is never held up, whatever the recorder's disk does.
        p.frame(false, w, h, i as u8);
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(started.elapsed() < Duration::from_secs(10));
    // Still alive after the failure: it exits cleanly on SIGTERM and says what happened.
    let err = stop(child);
    assert!(
        err.contains("recording stopped") && err.contains("disk full"),
        "{err}"
    );
}

/// After a write error the recorder tries a new episode file with backoff (1 s, doubling): the
/// file-size limit is per file, so the new one takes data again, and the log says what went
/// unwritten meanwhile.
#[test]
fn after_a_write_error_recording_resumes_in_a_new_file_and_reports_the_gap() {
    let s = setup("rec_retry", "compression = \"none\"\n");
    let child = start(&s, Some(256 * 1024));
    let (w, h) = (160, 120);
    let p = Producer::new(&s.namespace, (w * h * 3) as usize);
    std::thread::sleep(Duration::from_millis(100));
    let started = Instant::now();
    let mut i = 0u32;
    while started.elapsed() < Duration::from_millis(2500) {
        p.frame(false, w, h, (i * 37 % 251) as u8);
        i += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    let err = stop(child);
    assert!(err.contains("recording stopped"), "{err}");
    let resumed = err
        .lines()
        .find(|l| l.contains("recording resumed into"))
        .unwrap_or_else(|| panic!("no resume after the write error:\n{err}"));
    assert!(resumed.contains("messages went unwritten"), "{resumed}");
    let files = episodes(s.dir.path());
    assert!(files.len() >= 2, "no new episode file: {files:?}");
}
