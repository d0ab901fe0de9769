//! flowrt-predictor and flowrt-policy as real processes on the bus. The test plays the camera
//! (agent and hand frames at 30 Hz), the servo (robot/state at 200 Hz, inference requests) and
//! reads the flow and the chunks in its own process.
//!
//! Checks: chunks end to end with the observation seqs and capture times of the test's frames,
//! bad frames counted and skipped, a request storm coalesced into at most one pending inference
//! (every request accounted for once, the newest answered), and a policy that carries on through
//! its flow deadline while the predictor is SIGKILLed and restarted. Timing is never asserted;
//! the services run the tiny preset on 64x48 frames, one test at a time.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use flowrt_runtime::bus::{Bus, Publisher, SliceSubscriber, Subscriber};
use flowrt_runtime::msg::{
    ActionChunk, CONTRACT_VERSION, CameraId, FlowHeader, FrameHeader, InferRequest, PixelFormat,
    RobotState, topic,
};
use flowrt_runtime::time::now_ns;
use flowrt_tests::service::{Service, WAIT};
use flowrt_tests::{command, unique_namespace};
use tempfile::TempDir;

const W: u32 = 64;
const H: u32 = 48;
const ACTION_DT_MS: f64 = 100.0;
/// Generous, so a loaded machine never misses it unless the predictor is gone.
const FLOW_DEADLINE_MS: f64 = 1500.0;

/// The services share two cores with the test: one test at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn config(dir: &Path, namespace: &str, trigger: &str) -> PathBuf {
    let path = dir.join("flowrt.toml");
    let text = format!(
        "[bus]\nnamespace = \"{namespace}\"\n\
         [cadence]\naction_dt_ms = {ACTION_DT_MS}\n\
         [cameras.agent]\nwidth = {W}\nheight = {H}\n\
         [cameras.hand]\nwidth = {W}\nheight = {H}\n\
         [predictor]\npreset = \"tiny\"\ntrigger = \"{trigger}\"\n\
         [policy]\npreset = \"tiny\"\ntrigger = \"{trigger}\"\nddim_steps = 4\n\
         flow_deadline_ms = {FLOW_DEADLINE_MS}\non_flow_timeout = \"proceed\"\n"
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// The test's camera and servo: frames of both views every 33 ms (the same capture time for
/// both) and robot states every 5 ms, on their own thread (bus ports are not `Send`).
struct World {
    stop: Arc<AtomicBool>,
    /// Capture time of each agent frame by seq.
    captures: Arc<Mutex<HashMap<u64, u64>>>,
    thread: Option<JoinHandle<()>>,
}

impl World {
    fn start(namespace: &str) -> World {
        let stop = Arc::new(AtomicBool::new(false));
        let captures = Arc::new(Mutex::new(HashMap::new()));
        let (ns, halt, seen) = (namespace.to_owned(), stop.clone(), captures.clone());
        let thread = std::thread::spawn(move || {
            let bus = Bus::builder()
                .namespace(&ns)
                .name("test-world")
                .create()
                .unwrap();
            let len = (W * H * 3) as usize;
            let agent = bus
                .slice_publisher::<FrameHeader>(topic::FRAMES_AGENT)
                .max_len(len)
                .create()
                .unwrap();
            let hand = bus
                .slice_publisher::<FrameHeader>(topic::FRAMES_HAND)
                .max_len(len)
                .create()
                .unwrap();
            let states = bus
                .publisher::<RobotState>(topic::ROBOT_STATE)
                .create()
                .unwrap();
            for n in 0u64.. {
                if halt.load(Ordering::Relaxed) {
                    break;
                }
                if n % 7 == 0 {
                    let capture_ns = now_ns();
                    for (publisher, camera) in [(&agent, CameraId::Agent), (&hand, CameraId::Hand)]
                    {
                        let mut loan = publisher.loan(len).unwrap();
                        for (i, b) in loan.payload_mut().iter_mut().enumerate() {
                            *b = (i as u64 + n) as u8;
                        }
                        *loan.header_mut() =
                            frame_header(camera, PixelFormat::Rgb8, W, H, capture_ns);
                        let sent = loan.send().unwrap();
                        if camera == CameraId::Agent {
                            seen.lock().unwrap().insert(sent.seq, capture_ns);
                        }
                    }
                }
                let x = 0.1 * (n as f64 * 0.01).sin();
                states
                    .send(RobotState {
                        host_ns: now_ns(),
                        tcp_pose: [x, -0.5, 0.2, 0.0, 3.14, 0.0],
                        gripper_width_m: 0.04,
                        robot_mode: 7,
                        safety_mode: 1,
                        ..Default::default()
                    })
                    .unwrap();
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        World {
            stop,
            captures,
            thread: Some(thread),
        }
    }

    /// Waits until the world has published agent frame `seq`.
    fn wait_for_frame(&self, seq: u64) {
        let end = Instant::now() + WAIT;
        while self.capture_of(seq).is_none() {
            assert!(Instant::now() < end, "agent frame {seq} never came");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn capture_of(&self, seq: u64) -> Option<u64> {
        self.captures.lock().unwrap().get(&seq).copied()
    }
}

impl Drop for World {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn frame_header(
    camera: CameraId,
    format: PixelFormat,
    w: u32,
    h: u32,
    capture_ns: u64,
) -> FrameHeader {
    FrameHeader {
        camera: camera.code(),
        format: format.code(),
        width: w,
        height: h,
        stride_bytes: w * format.bytes_per_pixel(),
        capture_ns,
        ..Default::default()
    }
}

/// The servo's side of the test, in the test's thread: requests out, flows and chunks in.
struct Servo {
    _bus: Bus,
    requests: Publisher<InferRequest>,
    flows: SliceSubscriber<FlowHeader>,
    chunks: Subscriber<ActionChunk>,
}

impl Servo {
    fn open(namespace: &str) -> Servo {
        let bus = Bus::builder()
            .namespace(namespace)
            .name("test-servo")
            .create()
            .unwrap();
        Servo {
            requests: bus.publisher(topic::INFER_REQUEST).create().unwrap(),
            flows: bus.slice_subscriber(topic::FLOW).create().unwrap(),
            chunks: bus.subscriber(topic::ACTIONS).create().unwrap(),
            _bus: bus,
        }
    }

    fn request(&self, seq: u64) {
        let now = now_ns();
        self.requests
            .send(InferRequest {
                seq,
                request_ns: now,
                needed_by_ns: now + 400_000_000,
                ..Default::default()
            })
            .unwrap();
    }

    /// Flow headers received so far.
    fn flows(&self) -> Vec<FlowHeader> {
        std::iter::from_fn(|| self.flows.receive().unwrap().map(|f| *f.header())).collect()
    }

    /// Waits for the chunk answering request `seq` (or a later one).
    fn chunk_for(&self, seq: u64, policy: &Service) -> ActionChunk {
        let end = Instant::now() + WAIT;
        while Instant::now() < end {
            while let Some(c) = self.chunks.receive().unwrap() {
                if c.timing.request_seq >= seq {
                    return *c;
                }
            }
            self.chunks.wait(Duration::from_millis(20)).unwrap();
        }
        panic!("no chunk for request {seq}; policy log:\n{}", policy.log());
    }

    /// Chunks that arrive until none has for `quiet`.
    fn chunks_until_quiet(&self, quiet: Duration) -> Vec<ActionChunk> {
        let mut out = Vec::new();
        let mut last = Instant::now();
        while last.elapsed() < quiet {
            while let Some(c) = self.chunks.receive().unwrap() {
                out.push(*c);
                last = Instant::now();
            }
            self.chunks.wait(Duration::from_millis(20)).unwrap();
        }
        out
    }
}

fn assert_valid(chunk: &ActionChunk, world: &World) {
    assert_eq!(chunk.contract, CONTRACT_VERSION);
    assert_eq!(chunk.len(), 16, "h_a actions: {chunk:?}");
    assert_eq!(chunk.dt_ns, (ACTION_DT_MS * 1e6) as u64);
    assert!(
        chunk.actions().iter().flatten().all(|v| v.is_finite()),
        "{chunk:?}"
    );
    assert_eq!(
        world.capture_of(chunk.obs_seq),
        Some(chunk.t_obs_ns),
        "t_obs is the capture time of the agent frame obs_seq"
    );
    let t = chunk.timing;
    assert!(
        t.start_ns <= t.end_ns && chunk.t_obs_ns <= t.end_ns,
        "{t:?}"
    );
}

/// One test's services, its servo side and its config, one test at a time.
struct Rig {
    _serial: MutexGuard<'static, ()>,
    _dir: TempDir,
    ns: String,
    cfg: PathBuf,
    servo: Servo,
    predictor: Service,
    policy: Service,
}

impl Rig {
    fn start(test: &str) -> Rig {
        Self::triggered_by(test, "request")
    }

    fn triggered_by(test: &str, trigger: &str) -> Rig {
        let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let _dir = tempfile::tempdir().unwrap();
        let ns = unique_namespace(test);
        let cfg = config(_dir.path(), &ns, trigger);
        // The servo side subscribes first: `actions` keeps no history for late joiners.
        let servo = Servo::open(&ns);
        let predictor = Service::start("flowrt-predictor", &cfg);
        let policy = Service::start("flowrt-policy", &cfg);
        Rig {
            _serial,
            _dir,
            ns,
            cfg,
            servo,
            predictor,
            policy,
        }
    }
}

/// Waits until the policy has frames and state to work with.
fn settle() {
    std::thread::sleep(Duration::from_millis(400));
}

#[test]
fn frames_to_chunks_with_consistent_obs_seqs_and_bad_frames_skipped() {
    let Rig {
        _serial,
        _dir,
        ns,
        servo,
        predictor,
        policy,
        ..
    } = Rig::start("e2e");

    // Two unusable agent frames reach both services before the good ones.
    {
        let bus = Bus::builder()
            .namespace(&ns)
            .name("test-bad")
            .create()
            .unwrap();
        let bad = bus
            .slice_publisher::<FrameHeader>(topic::FRAMES_AGENT)
            .max_len((W * H * 3) as usize)
            .create()
            .unwrap();
        for header in [
            frame_header(CameraId::Agent, PixelFormat::Rgb8, W / 2, H, now_ns()),
            frame_header(CameraId::Agent, PixelFormat::Label8, W, H, now_ns()),
        ] {
            let mut loan = bad.loan(header.payload_len()).unwrap();
            *loan.header_mut() = header;
            loan.send().unwrap();
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let world = World::start(&ns);
    settle();

    let mut last_id = 0;
    for seq in 1..=4 {
        servo.request(seq);
        let chunk = servo.chunk_for(seq, &policy);
        assert_eq!(chunk.timing.request_seq, seq);
        assert_valid(&chunk, &world);
        assert!(chunk.chunk_id > last_id, "chunk ids increase");
        last_id = chunk.chunk_id;
        let flows = servo.flows();
        let flow = flows
            .iter()
            .find(|f| f.request_seq == seq)
            .unwrap_or_else(|| panic!("the flow of request {seq}: {flows:?}"));
        assert_eq!(
            flow.obs_seq, chunk.obs_seq,
            "the chunk used its flow's observation"
        );
        assert_eq!(flow.t_obs_ns, chunk.t_obs_ns);
        assert_eq!((flow.h_f, flow.height, flow.width), (16, 48, 48));
        std::thread::sleep(Duration::from_millis(150));
    }
    drop(world);
    let p = predictor.stop();
    let q = policy.stop();
    assert_eq!(p["flows"], 4.0, "{p:?}");
    assert_eq!(p["frames_skipped"], 2.0, "{p:?}");
    assert_eq!(q["chunks"], 4.0, "{q:?}");
    assert_eq!(q["flows_matched"], 4.0, "{q:?}");
    assert_eq!(q["flow_timeouts"], 0.0, "{q:?}");
    assert_eq!(q["frames_skipped"], 2.0, "{q:?}");
    assert_eq!(q["n"], 4.0, "the latency summary counts every chunk: {q:?}");
}

#[test]
fn a_request_storm_leaves_at_most_one_pending_inference() {
    let Rig {
        _serial,
        _dir,
        ns,
        servo,
        predictor,
        policy,
        ..
    } = Rig::start("storm");
    let world = World::start(&ns);
    settle();

    // One request first, so both services have seen the publisher and count every later loss.
    servo.request(1);
    servo.chunk_for(1, &policy);
    servo.flows();
    // Then 100 requests in 10 ms.
    for seq in 2..=101 {
        servo.request(seq);
        std::thread::sleep(Duration::from_micros(100));
    }
    let chunks = servo.chunks_until_quiet(Duration::from_secs(3));
    drop(world);
    let flows = servo.flows();
    let p = predictor.stop();
    let q = policy.stop();

    // Each inference answered the newest request it had; the others were coalesced into it or
    // overwritten in the bus queue: every request is accounted for exactly once.
    for (what, answered, s) in [
        (
            "flows",
            flows.iter().map(|f| f.request_seq).collect::<Vec<_>>(),
            &p,
        ),
        (
            "chunks",
            chunks.iter().map(|c| c.timing.request_seq).collect(),
            &q,
        ),
    ] {
        assert!(
            !answered.is_empty() && answered.len() < 100,
            "{what}: {answered:?}"
        );
        assert!(
            answered.windows(2).all(|w| w[0] < w[1]),
            "{what}: {answered:?}"
        );
        assert_eq!(
            answered.last(),
            Some(&101),
            "the newest request is answered: {what}"
        );
        let lost = s.get("requests_lost").copied().unwrap_or(0.0);
        let skipped = s
            .get("requests_skipped")
            .or(s.get("skipped"))
            .copied()
            .unwrap_or(0.0);
        assert_eq!(s["requests"] + lost, 101.0, "{what}: {s:?}");
        assert_eq!(
            1.0 + answered.len() as f64 + s["coalesced"] + skipped,
            s["requests"],
            "{what}: one inference per request left pending: {s:?}"
        );
    }
    assert_eq!(q["skipped"], 0.0, "{q:?}");
}

#[test]
fn the_policy_carries_on_through_a_killed_and_restarted_predictor() {
    let Rig {
        _serial,
        _dir,
        ns,
        cfg,
        servo,
        predictor,
        policy,
    } = Rig::start("restart");
    let world = World::start(&ns);
    settle();

    servo.request(1);
    let first = servo.chunk_for(1, &policy);
    assert_valid(&first, &world);

    predictor.kill9();
    // The policy may answer faster than a camera period: let a newer frame arrive first.
    world.wait_for_frame(first.obs_seq + 1);
    servo.request(2);
    let blind = servo.chunk_for(2, &policy);
    assert_valid(&blind, &world);
    assert!(
        blind.obs_seq > first.obs_seq,
        "a fresh observation, with the newest flow there was: {} then {}",
        first.obs_seq,
        blind.obs_seq
    );

    let predictor = Service::start("flowrt-predictor", &cfg);
    settle();
    servo.request(3);
    let again = servo.chunk_for(3, &policy);
    assert_valid(&again, &world);
    let flows = servo.flows();
    let flow = flows
        .iter()
        .find(|f| f.request_seq == 3)
        .expect("the restarted predictor answers");
    assert_eq!(flow.obs_seq, again.obs_seq);
    drop(world);
    let q = policy.stop();
    predictor.stop();
    assert_eq!(q["chunks"], 3.0, "{q:?}");
    assert_eq!(
        q["flow_timeouts"], 1.0,
        "only the request without a predictor timed out: {q:?}"
    );
    assert_eq!(q["flows_matched"], 2.0, "{q:?}");
}

/// A restarted servo numbers its requests from 1 again: the policy must not take the flow it
/// holds for request 2 of the old numbering as the answer to the new request 1.
#[test]
fn a_restarted_servos_requests_are_not_answered_by_an_old_flow() {
    let Rig {
        _serial,
        _dir,
        ns,
        servo,
        predictor,
        policy,
        ..
    } = Rig::start("renumbered");
    let world = World::start(&ns);
    settle();

    servo.request(1);
    servo.chunk_for(1, &policy);
    servo.request(2);
    servo.chunk_for(2, &policy);
    // No predictor answers from here on: only the held flow (of request 2) could.
    predictor.kill9();
    servo.request(1);
    let chunk = servo.chunk_for(1, &policy);
    drop(world);
    let q = policy.stop();
    assert_eq!(chunk.timing.request_seq, 1);
    assert_eq!(
        q["flow_timeouts"], 1.0,
        "the renumbered request waited for a flow of its own: {q:?}"
    );
    assert_eq!(q["flows_matched"], 2.0, "{q:?}");
}

#[test]
fn continuous_trigger_runs_both_models_back_to_back_on_fresh_frames() {
    let Rig {
        _serial,
        _dir,
        ns,
        servo,
        predictor,
        policy,
        ..
    } = Rig::triggered_by("continuous", "continuous");
    let world = World::start(&ns);
    let mut chunks = Vec::new();
    let end = Instant::now() + Duration::from_secs(3);
    while Instant::now() < end {
        while let Some(c) = servo.chunks.receive().unwrap() {
            chunks.push(*c);
        }
        servo.chunks.wait(Duration::from_millis(20)).unwrap();
    }
    drop(world);
    // Let the last frame's flow and chunk finish before stopping.
    std::thread::sleep(Duration::from_millis(500));
    let q = policy.stop();
    predictor.stop();
    assert!(chunks.len() >= 2, "free-running chunks: {q:?}");
    for c in &chunks {
        assert_eq!(c.timing.request_seq, 0, "no request was sent");
    }
    assert!(
        chunks.windows(2).all(|w| w[0].obs_seq < w[1].obs_seq),
        "each on a newer frame"
    );
    assert_eq!(q["requests"], 0.0, "{q:?}");
    assert_eq!(q["flows_matched"], q["chunks"], "{q:?}");
}

#[test]
fn a_missing_weights_file_and_a_wrong_horizon_stop_the_start_with_the_key_named() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    for (service, text, key) in [
        (
            "flowrt-predictor",
            "[predictor]\nweights = \"/nonexistent/pi_f.safetensors\"\n",
            "predictor.weights",
        ),
        (
            "flowrt-policy",
            "[cadence]\nh_a = 8\nh_e = 4\n",
            "cadence.h_a",
        ),
    ] {
        std::fs::write(&cfg, text).unwrap();
        let out = command(service).arg("--config").arg(&cfg).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{service} must refuse {text:?}");
        assert!(stderr.contains(key), "{service}: {stderr}");
        assert!(!String::from_utf8_lossy(&out.stdout).contains("ready"));
    }
}
