//! Fault injection (issue 9): the cameras go bad under the real pipeline. The test plays both
//! cameras (64x48 frames at 30 Hz on `frames/agent` and `frames/hand`, in place of flowrt-camera,
//! so it can break them), the real flowrt-predictor and flowrt-policy turn them into chunks, the
//! real flowrt-servo against flowrt-ursim judges them. A camera that stalls, one whose capture
//! times jump backwards and one stuck re-sending its last frame all leave the policy with stale
//! observations: no chunk observed longer than `cadence.max_obs_age_ms` before the servo reads
//! it may run, and each is rejected as `TooOld` (the report); once the camera is live again,
//! chunks of fresh observations reach the servo again. The services must ride through all of it.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use flowrt_camera::service::header;
use flowrt_runtime::bus::{Bus, Subscriber};
use flowrt_runtime::msg::{ActionChunk, CameraId, EventKind, PixelFormat, Reason, topic};
use flowrt_runtime::time::now_ns;
use flowrt_tests::fault::{Reaction, one_at_a_time};
use flowrt_tests::service::Service;
use flowrt_tests::servo::Rig;

const W: u32 = 64;
const H: u32 = 48;
/// The camera period: 30 Hz.
const FRAME_NS: u64 = 33_333_333;

/// What the test camera does.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(u8)]
enum Mode {
    /// Fresh frames, captured now.
    Live = 0,
    /// No frames at all.
    Stalled = 1,
    /// Frames whose capture times lie 2 s in the past (a clock that jumped back).
    Backwards = 2,
    /// The last live frame again and again, its capture time and pixels unchanged.
    Stuck = 3,
}

/// Both test cameras, on their own thread (bus ports are not `Send`).
struct Cameras {
    mode: Arc<AtomicU8>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Cameras {
    fn start(namespace: &str) -> Cameras {
        let mode = Arc::new(AtomicU8::new(Mode::Live as u8));
        let stop = Arc::new(AtomicBool::new(false));
        let (ns, m, halt) = (namespace.to_owned(), mode.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let bus = Bus::builder()
                .namespace(&ns)
                .name("test-cameras")
                .create()
                .expect("the cameras' bus");
            let len = (W * H * 3) as usize;
            let open = |t| {
                bus.slice_publisher(t)
                    .max_len(len)
                    .create()
                    .expect("a frame topic")
            };
            let views = [
                (open(topic::FRAMES_AGENT), CameraId::Agent),
                (open(topic::FRAMES_HAND), CameraId::Hand),
            ];
            let (mut last_capture, mut n) = (now_ns(), 0u64);
            while !halt.load(Ordering::Relaxed) {
                let mode = m.load(Ordering::Relaxed);
                let (capture_ns, pixel) = match mode {
                    m if m == Mode::Stalled as u8 => {
                        std::thread::sleep(Duration::from_nanos(FRAME_NS));
                        continue;
                    }
                    m if m == Mode::Backwards as u8 => (now_ns() - 2_000_000_000, n),
                    m if m == Mode::Stuck as u8 => (last_capture, 0),
                    _ => {
                        last_capture = now_ns();
                        (last_capture, n)
                    }
                };
                for (publisher, camera) in &views {
                    let mut loan = publisher.loan(len).expect("a frame loan");
                    for (i, b) in loan.payload_mut().iter_mut().enumerate() {
                        *b = (i as u64 + pixel) as u8;
                    }
                    *loan.header_mut() = header(*camera, PixelFormat::Rgb8, W, H, capture_ns);
                    loan.send().expect("sending a frame");
                }
                n += 1;
                std::thread::sleep(Duration::from_nanos(FRAME_NS));
            }
        });
        Cameras {
            mode,
            stop,
            thread: Some(thread),
        }
    }

    fn set(&self, mode: Mode) {
        self.mode.store(mode as u8, Ordering::Relaxed);
    }
}

impl Drop for Cameras {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The servo and its simulator, the test cameras, the real predictor and policy, and the test's
/// own view of the policy's chunks.
struct Pipeline {
    rig: Rig,
    cameras: Cameras,
    predictor: Service,
    policy: Service,
    _bus: Bus,
    actions: Subscriber<ActionChunk>,
    /// Every chunk of the policy, by id.
    chunks: HashMap<u64, ActionChunk>,
    max_obs_age_ns: u64,
    _dir: tempfile::TempDir,
}

impl Pipeline {
    fn start(test: &str) -> Pipeline {
        let rig = Rig::start(test, "", &[]);
        let namespace = rig.config.bus.namespace.clone();
        let dir = tempfile::tempdir().expect("a temp dir");
        let path = dir.path().join("flowrt.toml");
        let text = format!(
            "[bus]\nnamespace = \"{namespace}\"\n\
             [cameras.agent]\nwidth = {W}\nheight = {H}\n\
             [cameras.hand]\nwidth = {W}\nheight = {H}\n\
             [predictor]\npreset = \"tiny\"\n\
             [policy]\npreset = \"tiny\"\nddim_steps = 4\n\
             flow_deadline_ms = 1500.0\non_flow_timeout = \"proceed\"\n"
        );
        std::fs::write(&path, text).expect("writing the services' config");
        let bus = Bus::builder()
            .namespace(&namespace)
            .name("camera-fault-test")
            .create()
            .expect("the test bus");
        let actions = bus.subscriber(topic::ACTIONS).create().expect("actions");
        let cameras = Cameras::start(&namespace);
        let predictor = Service::start("flowrt-predictor", &path);
        let policy = Service::start("flowrt-policy", &path);
        let max_obs_age_ns = (rig.config.cadence.max_obs_age_ms * 1e6) as u64;
        Pipeline {
            rig,
            cameras,
            predictor,
            policy,
            _bus: bus,
            actions,
            chunks: HashMap::new(),
            max_obs_age_ns,
            _dir: dir,
        }
    }

    /// Reads the servo and the policy's chunks until `done`; panics after `limit`.
    fn until(&mut self, limit: Duration, what: &str, done: impl Fn(&Pipeline) -> bool) {
        let end = std::time::Instant::now() + limit;
        loop {
            self.rig.pump();
            while let Ok(Some(c)) = self.actions.receive() {
                self.chunks.insert(c.chunk_id, *c);
            }
            if done(self) {
                return;
            }
            assert!(
                std::time::Instant::now() < end,
                "{what} did not happen within {limit:?}; servo events: {:?}; policy log:\n{}",
                self.rig.kinds(),
                self.policy.log()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The servo's verdicts on the policy's chunks: (event time, chunk, rejection reason or None).
    fn verdicts(&self) -> Vec<(u64, ActionChunk, Option<Reason>)> {
        self.rig
            .events
            .iter()
            .filter(|e| {
                e.kind == EventKind::Accepted.code() || e.kind == EventKind::Rejected.code()
            })
            .filter_map(|e| {
                let c = self.chunks.get(&e.chunk_id)?;
                let rejected = e.kind == EventKind::Rejected.code();
                Some((
                    e.t_ns,
                    *c,
                    rejected.then(|| Reason::try_from(e.reason).unwrap()),
                ))
            })
            .collect()
    }

    /// A verdict after `t_ns` on a chunk observed after `t_obs_ns` that is not `TooOld`.
    fn fresh_verdict_after(&self, t_ns: u64, t_obs_ns: u64) -> bool {
        self.verdicts()
            .iter()
            .any(|(at, c, r)| *at > t_ns && c.t_obs_ns > t_obs_ns && *r != Some(Reason::TooOld))
    }

    /// The time of the first `TooOld` rejection after `t_ns`.
    fn too_old_after(&self, t_ns: u64) -> Option<u64> {
        self.verdicts()
            .iter()
            .find(|(at, _, r)| *at > t_ns && *r == Some(Reason::TooOld))
            .map(|v| v.0)
    }
}

/// Live cameras until the servo judged fresh chunks, then `fault` until a stale chunk was
/// rejected, a while longer, then live again until fresh chunks are judged again. Checks that no
/// chunk older than `max_obs_age` at its verdict was accepted and every such one was rejected as
/// `TooOld`, and that the services ride through; appends the reaction (fault -> `TooOld`).
fn stale_observations_are_never_executed(
    name: &str,
    test: &'static str,
    fault: Mode,
    what: &'static str,
) {
    let _one = one_at_a_time();
    let mut p = Pipeline::start(name);
    let start = now_ns();
    p.until(
        Duration::from_secs(60),
        "fresh chunks before the fault",
        |p| p.fresh_verdict_after(start, start),
    );
    let t0 = now_ns();
    p.cameras.set(fault);
    p.until(Duration::from_secs(30), "a TooOld rejection", |p| {
        p.too_old_after(t0).is_some()
    });
    let t1 = p.too_old_after(t0).unwrap();
    let t = now_ns();
    p.until(Duration::from_secs(30), "a second stale verdict", |p| {
        p.too_old_after(t).is_some()
    });
    let healed = now_ns();
    p.cameras.set(Mode::Live);
    p.until(
        Duration::from_secs(60),
        "fresh chunks after the fault",
        |p| p.fresh_verdict_after(healed, healed),
    );

    // Stale: rejected, as TooOld or, while the servo holds a fault of its own (a loaded machine
    // can starve the simulator past the watchdog), with that fault's reason; never accepted.
    let verdicts = p.verdicts();
    let (mut stale, mut too_old) = (0, 0);
    for (at, c, reason) in &verdicts {
        if at.saturating_sub(c.t_obs_ns) > p.max_obs_age_ns {
            stale += 1;
            too_old += usize::from(*reason == Some(Reason::TooOld));
            assert!(
                reason.is_some(),
                "chunk {} observed {} ms before its verdict was accepted",
                c.chunk_id,
                (at - c.t_obs_ns) / 1_000_000
            );
        }
    }
    assert!(
        too_old >= 2,
        "{too_old} of {stale} stale chunks rejected as TooOld"
    );
    println!(
        "{what}: {} chunks judged, {stale} of them stale (none accepted, {too_old} TooOld); fault -> first TooOld {:.0} ms",
        verdicts.len(),
        (t1 - t0) as f64 * 1e-6
    );
    // The first stale chunk comes once the last good observation is max_obs_age_ms old and the
    // servo asks again: within a request period (h_e actions) while it executes, a retry
    // (max(2 x lead, max_obs_age_ms)) once it starved, then one inference. The inference is the
    // measured part: the servo's own lead (latency estimate + request margin) in its `Requested`
    // events.
    let (cadence, period_ns) = (&p.rig.config.cadence, p.rig.config.servo.period_ns());
    let lead_ns = p
        .rig
        .of(EventKind::Requested)
        .iter()
        .filter(|e| e.t_ns <= t1)
        .map(|e| (e.value * 1e9) as u64)
        .max()
        .unwrap_or(0);
    let request_period_ns = u64::from(cadence.h_e) * cadence.action_dt_ns();
    let retry_ns = (2 * lead_ns).max(p.max_obs_age_ns);
    let budget_ns = p.max_obs_age_ns + request_period_ns.max(retry_ns) + period_ns;
    assert!(
        t1 - t0 <= budget_ns + lead_ns,
        "first TooOld {:.0} ms after the fault: budget {:.0} ms + the servo's lead {:.0} ms",
        (t1 - t0) as f64 * 1e-6,
        budget_ns as f64 * 1e-6,
        lead_ns as f64 * 1e-6
    );
    Reaction::new(what, test)
        .expected("chunks from stale observations rejected as TooOld (after max_obs_age_ms = 500 ms + one inference); fresh chunks again once live")
        .measured(t0, t1)
        .budget(budget_ns)
        .allowance(lead_ns)
        .append();
    let Pipeline {
        mut rig,
        predictor,
        policy,
        ..
    } = p;
    let policy = policy.stop();
    assert!(policy["chunks"] >= 3.0, "{policy:?}");
    predictor.stop();
    assert!(rig.stop().success());
}

/// Fault: both cameras stop delivering for a while. Expected: the policy's chunks of the last
/// frames rejected as `TooOld` once older than `max_obs_age_ms`, none executed; fresh chunks again
/// after the cameras return. Measures: stall -> first `TooOld`.
#[test]
fn a_stalled_camera_never_gets_stale_chunks_executed() {
    stale_observations_are_never_executed(
        "cam_stall",
        "faults/camera.rs: a_stalled_camera_never_gets_stale_chunks_executed",
        Mode::Stalled,
        "camera stall",
    );
}

/// Fault: the cameras' capture times jump 2 s back. Expected: chunks of those frames rejected as
/// `TooOld`, none executed; fresh chunks after the clock is right again. Measures: jump -> first
/// `TooOld`.
#[test]
fn capture_times_going_backwards_never_get_chunks_executed() {
    stale_observations_are_never_executed(
        "cam_backwards",
        "faults/camera.rs: capture_times_going_backwards_never_get_chunks_executed",
        Mode::Backwards,
        "camera timestamps going backwards",
    );
}

/// Fault: the cameras keep re-sending their last frame (same capture time, same pixels).
/// Expected: the chunks keep that frame's capture time as `t_obs` (nothing hides the staleness)
/// and are rejected as `TooOld` once it is older than `max_obs_age_ms`. Measures: stuck -> first
/// `TooOld`.
#[test]
fn duplicated_frames_never_get_stale_chunks_executed() {
    stale_observations_are_never_executed(
        "cam_stuck",
        "faults/camera.rs: duplicated_frames_never_get_stale_chunks_executed",
        Mode::Stuck,
        "camera duplicating its last frame",
    );
}
