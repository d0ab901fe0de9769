//! End-to-end latency harness: runs the whole pipeline (`flowrt up` against flowrt-ursim, tiny
//! models) and measures every stage from a passive observer on the bus.
//!
//! Stages, all CLOCK_MONOTONIC, read from the messages themselves:
//! - capture -> predictor start: `FlowHeader.infer_start_ns - t_obs_ns`;
//! - predictor: `infer_end_ns - infer_start_ns`;
//! - policy: the chunk's producer timing `end_ns - start_ns`;
//! - chunk publish -> servo acceptance: the `Accepted` event's time minus the chunk's publish stamp;
//! - action due -> RTDE send: the first servo tick that commands action k (robot/state, published
//!   right after the RTDE send) minus the time action k became current (`due(k) - dt`);
//! - servo tick interval error: |interval between robot/state ticks - the servo period| (the
//!   servo's own wake-up histogram is in its status line).
//!
//! `cargo run --release -p flowrt-benches --bin e2e -- --seconds 20 --json e2e.json --plot e2e.png`

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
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
    /// Seconds of measurement (after start-up).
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

/// Everything the observer saw.
#[derive(Default)]
struct Observed {
    capture_to_predictor: Vec<u64>,
    predictor: Vec<u64>,
    policy: Vec<u64>,
    publish_to_accept: Vec<u64>,
    due_to_send: Vec<u64>,
    tick_error: Vec<u64>,
    /// (accepted at, needed by) per accepted chunk that answered a request, ns.
    timeline: Vec<(u64, u64)>,
    events: BTreeMap<String, u64>,
    missed_periods: u64,
}

#[derive(Serialize)]
struct Report {
    seconds: f64,
    stages_ns: BTreeMap<&'static str, Percentiles>,
    counts: BTreeMap<String, u64>,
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
    let period_ns = cfg.servo.period_ns();
    let config = dir.path().join("flowrt.toml");
    std::fs::write(&config, cfg.to_toml())?;

    let log = dir.path().join("flowrt-up.log");
    let startup_s = 60.0;
    let mut up = Command::new(bin_dir.join("flowrt"))
        .args([
            "up",
            "--seconds",
            &(args.seconds + startup_s).to_string(),
            "--config",
        ])
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log)?)
        .spawn()
        .context("starting flowrt up (build it: cargo build --release --workspace)")?;

    let bus = Bus::builder()
        .namespace(&namespace)
        .name("e2e-observer")
        .create()?;
    let flow = bus.slice_subscriber::<FlowHeader>(topic::FLOW).create()?;
    let actions = bus
        .subscriber::<msg::ActionChunk>(topic::ACTIONS)
        .create()?;
    let events = bus
        .subscriber::<msg::ServoEvent>(topic::SERVO_EVENTS)
        .create()?;
    let state = bus
        .subscriber::<msg::RobotState>(topic::ROBOT_STATE)
        .create()?;
    let requests = bus
        .subscriber::<msg::InferRequest>(topic::INFER_REQUEST)
        .create()?;

    let mut seen = Observed::default();
    let mut chunks: BTreeMap<u64, (msg::ActionChunk, u64)> = BTreeMap::new(); // id -> (chunk, publish_ns)
    let mut needed_by: BTreeMap<u64, u64> = BTreeMap::new(); // request seq -> needed_by_ns
    let mut last_tick: Option<u64> = None;
    let mut current: Option<(u64, u32)> = None;
    let mut measuring_since: Option<Instant> = None;
    let started = Instant::now();

    loop {
        if let Some(status) = up.try_wait()? {
            if measuring_since.is_none() {
                bail!(
                    "flowrt up exited ({status}) before the pipeline ran; its log: {}",
                    log.display()
                );
            }
            break;
        }
        if measuring_since.is_none() && started.elapsed() > Duration::from_secs_f64(startup_s) {
            let _ = up.kill();
            bail!(
                "no chunk was accepted within {startup_s} s; flowrt up's log: {}",
                log.display()
            );
        }
        while let Some(f) = flow.receive()? {
            let h = *f.header();
            seen.capture_to_predictor
                .push(h.infer_start_ns.saturating_sub(h.t_obs_ns));
            seen.predictor
                .push(h.infer_end_ns.saturating_sub(h.infer_start_ns));
        }
        while let Some(c) = actions.receive()? {
            seen.policy
                .push(c.timing.end_ns.saturating_sub(c.timing.start_ns));
            chunks.insert(c.chunk_id, (*c, c.stamp().publish_ns));
        }
        while let Some(r) = requests.receive()? {
            needed_by.insert(r.seq, r.needed_by_ns);
        }
        while let Some(e) = events.receive()? {
            let Ok(kind) = EventKind::try_from(e.kind) else {
                continue;
            };
            *seen.events.entry(format!("{kind:?}")).or_default() += 1;
            match kind {
                EventKind::Accepted => {
                    measuring_since.get_or_insert_with(Instant::now);
                    if let Some((chunk, publish_ns)) = chunks.get(&e.chunk_id) {
                        seen.publish_to_accept
                            .push(e.t_ns.saturating_sub(*publish_ns));
                        if let Some(nb) = needed_by.get(&chunk.timing.request_seq) {
                            seen.timeline.push((e.t_ns, *nb));
                        }
                    }
                }
                EventKind::Overrun => seen.missed_periods += e.value as u64,
                _ => {}
            }
        }
        while let Some(s) = state.receive()? {
            if let Some(prev) = last_tick.replace(s.host_ns) {
                seen.tick_error
                    .push(s.host_ns.saturating_sub(prev).abs_diff(period_ns));
            }
            if s.action_index != u32::MAX && current != Some((s.chunk_id, s.action_index)) {
                current = Some((s.chunk_id, s.action_index));
                if let Some((chunk, _)) = chunks.get(&s.chunk_id) {
                    let became_current = chunk
                        .due_ns(s.action_index as usize)
                        .saturating_sub(chunk.dt_ns);
                    seen.due_to_send
                        .push(s.host_ns.saturating_sub(became_current));
                }
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }

    let stages: [(&'static str, &Vec<u64>); 6] = [
        ("capture_to_predictor_start", &seen.capture_to_predictor),
        ("predictor", &seen.predictor),
        ("policy", &seen.policy),
        ("chunk_publish_to_servo_accept", &seen.publish_to_accept),
        ("action_due_to_rtde_send", &seen.due_to_send),
        ("servo_tick_interval_error", &seen.tick_error),
    ];
    let mut report = Report {
        seconds: args.seconds,
        stages_ns: BTreeMap::new(),
        counts: seen.events.clone(),
    };
    report
        .counts
        .insert("missed_periods".into(), seen.missed_periods);
    println!(
        "{:<32} {:>8} {:>10} {:>10} {:>10} {:>10}",
        "stage", "samples", "p50_ms", "p99_ms", "p99.9_ms", "max_ms"
    );
    for (name, values) in stages {
        let mut h = latency_histogram();
        for &v in values {
            h.record(v.max(1))?;
        }
        let p = Percentiles::of(&h);
        let ms = |ns: u64| ns as f64 / 1e6;
        println!(
            "{name:<32} {:>8} {:>10.3} {:>10.3} {:>10.3} {:>10.3}",
            p.samples,
            ms(p.p50_ns),
            ms(p.p99_ns),
            ms(p.p999_ns),
            ms(p.max_ns)
        );
        report.stages_ns.insert(name, p);
    }
    for (k, v) in &report.counts {
        println!("{k}: {v}");
    }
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
