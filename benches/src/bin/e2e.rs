//! End-to-end latency harness: runs the whole pipeline (`flowrt up` against flowrt-ursim, tiny
//! models, the random-weight policy) and measures every stage with the timestamps the messages
//! carry, from the first accepted chunk for `--seconds`:
//! - capture -> predictor start: `FlowHeader.infer_start_ns - t_obs_ns`;
//! - predictor: `infer_end_ns - infer_start_ns`;
//! - policy: the chunk's producer timing `end_ns - start_ns`;
//! - chunk publish -> servo acceptance: the `Accepted` event's time minus the chunk's publish stamp;
//! - action due -> RTDE send: action k-1's due time (when action k becomes the target) to the
//!   first servo tick commanding action k of the same chunk, at the time that tick read its
//!   fresh RTDE package (`robot/state` host_ns; the send follows within the tick's compute time;
//!   a tick without a fresh package is left out);
//! - servo wake-up: the servo's own HdrHistogram (timer deadline -> running), whole run, from the
//!   summary it writes at its stop (`FLOWRT_SUMMARY_DIR`);
//! - RTDE round trip: a second RTDE client on the same controller writes a register and times its
//!   echo in the output stream ([`rtt`]).
//!
//! Counts: servo events by kind (late, starved, rejected, ...) seen on the bus, missed servo
//! periods and ticks from the servo's summary.
//!
//! `cargo run --release -p flowrt-benches --bin e2e -- --seconds 30 --json e2e.json --plot e2e.png`

#[path = "e2e/rtt.rs"]
mod rtt;

use std::collections::BTreeMap;
use std::net::ToSocketAddrs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use flowrt_benches::{Percentiles, latency_histogram};
use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{self, EventKind, FlowHeader, topic};
use serde::Serialize;

#[derive(Debug, Parser)]
#[command(about = "end-to-end latency of the whole pipeline against flowrt-ursim")]
struct Args {
    /// Seconds of measurement, from the first accepted chunk.
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// Write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Draw histograms and the chunk timeline into this PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// A deployment file to start from (default: the embedded default).
    #[arg(long)]
    config: Option<PathBuf>,
}

/// Longest wait for the first accepted chunk: start-up and model warm-up on loaded cores.
const STARTUP: Duration = Duration::from_secs(120);
/// Longest wait for `flowrt up` to stop everything after SIGTERM.
const STOP_WAIT: Duration = Duration::from_secs(30);

/// Everything the observer saw while measuring.
#[derive(Default)]
struct Observed {
    capture_to_predictor: Vec<u64>,
    predictor: Vec<u64>,
    policy: Vec<u64>,
    publish_to_accept: Vec<u64>,
    due_to_send: Vec<u64>,
    /// (accepted at, needed by) per accepted chunk that answered a request with a deadline
    /// ahead (one sent while executing), ns.
    timeline: Vec<(u64, u64)>,
    events: BTreeMap<String, u64>,
}

/// What the servo's `--summary-json` holds that the harness reports.
#[derive(serde::Deserialize)]
struct ServoSummary {
    ticks: u64,
    missed_periods: u64,
    wake_latency_ns: ServoPercentiles,
    sched: String,
}

#[derive(serde::Deserialize)]
struct ServoPercentiles {
    p50: u64,
    p99: u64,
    p999: u64,
    max: u64,
}

#[derive(Serialize)]
struct Report {
    seconds: f64,
    stages_ns: BTreeMap<&'static str, Percentiles>,
    counts: BTreeMap<String, u64>,
    servo_sched: String,
}

/// The bus ports the observer reads.
struct Subscriptions {
    flow: flowrt_runtime::bus::SliceSubscriber<FlowHeader>,
    actions: flowrt_runtime::bus::Subscriber<msg::ActionChunk>,
    events: flowrt_runtime::bus::Subscriber<msg::ServoEvent>,
    state: flowrt_runtime::bus::Subscriber<msg::RobotState>,
    requests: flowrt_runtime::bus::Subscriber<msg::InferRequest>,
}

/// The observer's memory between drains.
#[derive(Default)]
struct Tracker {
    /// id -> (chunk, publish_ns).
    chunks: BTreeMap<u64, (msg::ActionChunk, u64)>,
    /// request seq -> needed_by_ns.
    needed_by: BTreeMap<u64, u64>,
    /// (chunk, action) the servo commanded last.
    current: Option<(u64, u32)>,
    /// When the first chunk was accepted.
    first_accept: Option<Instant>,
    /// `host_ns` of the newest robot state.
    last_host_ns: Option<u64>,
}

impl Tracker {
    /// Reads everything pending; records samples only once a chunk was accepted.
    fn drain(&mut self, ports: &Subscriptions, seen: &mut Observed) -> Result<()> {
        let measuring = self.first_accept.is_some();
        while let Some(f) = ports.flow.receive()? {
            let h = *f.header();
            if measuring {
                seen.capture_to_predictor
                    .push(h.infer_start_ns.saturating_sub(h.t_obs_ns));
                seen.predictor
                    .push(h.infer_end_ns.saturating_sub(h.infer_start_ns));
            }
        }
        while let Some(c) = ports.actions.receive()? {
            if measuring {
                seen.policy
                    .push(c.timing.end_ns.saturating_sub(c.timing.start_ns));
            }
            self.chunks.insert(c.chunk_id, (*c, c.stamp().publish_ns));
        }
        while let Some(r) = ports.requests.receive()? {
            // A request from idle or starved is needed at once: it has no deadline to meet.
            if r.needed_by_ns > r.request_ns {
                self.needed_by.insert(r.seq, r.needed_by_ns);
            }
        }
        while let Some(e) = ports.events.receive()? {
            let Ok(kind) = EventKind::try_from(e.kind) else {
                continue;
            };
            if kind == EventKind::Accepted && self.first_accept.is_none() {
                self.first_accept = Some(Instant::now());
            }
            if self.first_accept.is_none() {
                continue;
            }
            *seen.events.entry(format!("{kind:?}")).or_default() += 1;
            if kind != EventKind::Accepted {
                continue;
            }
            if let Some((chunk, publish_ns)) = self.chunks.get(&e.chunk_id) {
                seen.publish_to_accept
                    .push(e.t_ns.saturating_sub(*publish_ns));
                if let Some(nb) = self.needed_by.get(&chunk.timing.request_seq) {
                    seen.timeline.push((e.t_ns, *nb));
                }
            }
        }
        while let Some(s) = ports.state.receive()? {
            // A tick without a fresh package carries the previous package's read time.
            let fresh = self.last_host_ns.replace(s.host_ns) != Some(s.host_ns);
            if s.action_index == u32::MAX {
                self.current = None;
                continue;
            }
            let now = (s.chunk_id, s.action_index);
            let previous = self.current.replace(now);
            // Only a step within a chunk: a new chunk's first action is a hand-over, not a due.
            let next_of_same = previous.is_some_and(|(c, k)| c == now.0 && k + 1 == now.1);
            if !(measuring && next_of_same && fresh) {
                continue;
            }
            if let Some((chunk, _)) = self.chunks.get(&s.chunk_id) {
                let target_since = chunk.due_ns(s.action_index as usize - 1);
                seen.due_to_send
                    .push(s.host_ns.saturating_sub(target_since));
            }
        }
        // Old chunks and requests are not needed once far behind.
        while self.chunks.len() > 256 {
            self.chunks.pop_first();
        }
        while self.needed_by.len() > 256 {
            self.needed_by.pop_first();
        }
        Ok(())
    }
}

fn terminate(child: &Child) {
    // SAFETY: kill has no memory-safety preconditions.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
}

fn main() -> Result<()> {
    let args = Args::parse();
    let bin_dir = std::env::current_exe()?
        .parent()
        .map(Path::to_path_buf)
        .context("binary directory")?;
    let dir = tempfile::tempdir()?;
    let namespace = format!("e2e{}", std::process::id());
    let mut cfg = rt_config::Config::load(args.config.as_deref())?;
    cfg.bus.namespace = namespace.clone();
    cfg.recorder.enabled = false;
    let rtde = (cfg.robot.host.as_str(), cfg.robot.rtde_port)
        .to_socket_addrs()?
        .next()
        .context("robot.host does not resolve")?;
    let config = dir.path().join("flowrt.toml");
    std::fs::write(&config, cfg.to_toml())?;

    let log = dir.path().join("flowrt-up.log");
    // Stopped by SIGTERM once measured; --seconds only bounds a run the harness left behind.
    let backstop_s = (STARTUP + STOP_WAIT).as_secs_f64() + args.seconds;
    let mut up = Command::new(bin_dir.join("flowrt"))
        .args([
            "up",
            "--verbose",
            "--seconds",
            &backstop_s.to_string(),
            "--config",
        ])
        .arg(&config)
        .env(flowrt_up::SUMMARY_DIR_ENV, dir.path())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log)?)
        .spawn()
        .context("starting flowrt up (build it: cargo build --release --workspace)")?;
    let keep_log = |e: anyhow::Error| {
        let kept = std::env::temp_dir().join(format!("flowrt-e2e-{}.log", std::process::id()));
        let _ = std::fs::copy(&log, &kept);
        e.context(format!("flowrt up's log: {}", kept.display()))
    };

    let bus = Bus::builder()
        .namespace(&namespace)
        .name("e2e-observer")
        .create()?;
    let ports = Subscriptions {
        flow: bus.slice_subscriber::<FlowHeader>(topic::FLOW).create()?,
        actions: bus.subscriber(topic::ACTIONS).create()?,
        events: bus.subscriber(topic::SERVO_EVENTS).create()?,
        state: bus.subscriber(topic::ROBOT_STATE).create()?,
        requests: bus.subscriber(topic::INFER_REQUEST).create()?,
    };

    let mut seen = Observed::default();
    let mut tracker = Tracker::default();
    let started = Instant::now();
    let stop_rtt = Arc::new(AtomicBool::new(false));
    let mut rtt_thread = None;
    let measure = Duration::from_secs_f64(args.seconds);
    loop {
        if let Some(status) = up.try_wait()? {
            return Err(keep_log(anyhow::anyhow!(
                "flowrt up exited ({status}) while measuring"
            )));
        }
        tracker.drain(&ports, &mut seen)?;
        match tracker.first_accept {
            None if started.elapsed() > STARTUP => {
                terminate(&up);
                let _ = up.wait();
                return Err(keep_log(anyhow::anyhow!(
                    "no chunk was accepted within {} s",
                    STARTUP.as_secs()
                )));
            }
            None => {}
            Some(t0) => {
                if rtt_thread.is_none() {
                    let stop = Arc::clone(&stop_rtt);
                    rtt_thread = Some(std::thread::spawn(move || rtt::measure(rtde, stop)));
                }
                if t0.elapsed() >= measure {
                    break;
                }
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    stop_rtt.store(true, Ordering::Relaxed);
    let round_trips = rtt_thread
        .expect("started with the first accepted chunk")
        .join()
        .map_err(|_| anyhow::anyhow!("the RTDE round-trip thread panicked"))?
        .map_err(keep_log)?;
    terminate(&up);
    let stopping = Instant::now();
    let status = loop {
        if let Some(status) = up.try_wait()? {
            break status;
        }
        if stopping.elapsed() > STOP_WAIT {
            let _ = up.kill();
            bail!("flowrt up did not stop within {} s", STOP_WAIT.as_secs());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    if !status.success() {
        return Err(keep_log(anyhow::anyhow!(
            "flowrt up did not stop cleanly ({status})"
        )));
    }
    let servo_json = dir.path().join("servo.json");
    let servo: ServoSummary = serde_json::from_slice(
        &std::fs::read(&servo_json).with_context(|| format!("reading {}", servo_json.display()))?,
    )
    .context("the servo's summary")?;

    let stages: [(&'static str, &Vec<u64>); 6] = [
        ("capture_to_predictor_start", &seen.capture_to_predictor),
        ("predictor", &seen.predictor),
        ("policy", &seen.policy),
        ("chunk_publish_to_servo_accept", &seen.publish_to_accept),
        ("action_due_to_rtde_send", &seen.due_to_send),
        ("rtde_round_trip", &round_trips.samples_ns),
    ];
    let mut report = Report {
        seconds: args.seconds,
        stages_ns: BTreeMap::new(),
        counts: seen.events.clone(),
        servo_sched: servo.sched.clone(),
    };
    for kind in ["Accepted", "Late", "Starved", "Rejected"] {
        report.counts.entry(kind.to_owned()).or_default();
    }
    report
        .counts
        .insert("missed_periods".into(), servo.missed_periods);
    report.counts.insert("servo_ticks".into(), servo.ticks);
    report
        .counts
        .insert("rtde_echoes_lost".into(), round_trips.lost);
    for (name, values) in stages {
        let mut h = latency_histogram();
        for &v in values {
            h.record(v.max(1))?;
        }
        report.stages_ns.insert(name, Percentiles::of(&h));
    }
    let w = &servo.wake_latency_ns;
    report.stages_ns.insert(
        "servo_wake_up",
        Percentiles {
            samples: servo.ticks,
            p50_ns: w.p50,
            p99_ns: w.p99,
            p999_ns: w.p999,
            max_ns: w.max,
        },
    );
    println!(
        "{:<32} {:>8} {:>10} {:>10} {:>10} {:>10}",
        "stage", "samples", "p50_ms", "p99_ms", "p99.9_ms", "max_ms"
    );
    let ms = |ns: u64| ns as f64 / 1e6;
    for (name, p) in &report.stages_ns {
        println!(
            "{name:<32} {:>8} {:>10.3} {:>10.3} {:>10.3} {:>10.3}",
            p.samples,
            ms(p.p50_ns),
            ms(p.p99_ns),
            ms(p.p999_ns),
            ms(p.max_ns)
        );
    }
    for (k, v) in &report.counts {
        println!("{k}: {v}");
    }
    println!("servo thread scheduling: {}", report.servo_sched);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = &args.plot {
        flowrt_benches::plot::e2e(path, &stages, &seen.timeline)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
