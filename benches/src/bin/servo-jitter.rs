//! Servo jitter: runs the real flowrt-servo against flowrt-ursim with a scripted chunk stream (a
//! producer answering each inference request after 60 ms) and reports the servo's own summary:
//! ticks, missed periods, wake-up latency and tick compute time (HdrHistogram percentiles, ns),
//! late and starved events. Runs once on the normal scheduler and, when this process may use it,
//! once more with SCHED_FIFO; the top level holds the FIFO run when there is one, and `runs` both.
//!
//! `cargo run --release -p flowrt-benches --bin servo-jitter -- --seconds 10 --json servo.json`
//! (build the binaries first: `cargo build --release -p flowrt-servo -p flowrt-ursim`).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Parser;
use flowrt_tests::servo::{Producer, Rig};
use serde_json::Value;

/// The producer's action: 20 mm/s along +x, 10 mm/s along -y.
const ACTION: [f64; 7] = [0.002, -0.001, 0.0, 0.0, 0.0, 0.0, 0.04];
/// SCHED_FIFO priority of the FIFO run (the `[rt.servo]` default).
const FIFO_PRIORITY: u32 = 80;

#[derive(Parser, Debug)]
#[command(about = "flowrt-servo wake-up latency and compute time against flowrt-ursim")]
struct Cli {
    /// Seconds of chunk stream per run.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Write the result here as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Whether a thread of this process may switch to SCHED_FIFO.
fn fifo_permitted() -> bool {
    std::thread::spawn(|| flowrt_runtime::rt::set_fifo(1).is_ok())
        .join()
        .unwrap_or(false)
}

/// One run of `seconds`; returns the servo's summary.
fn run(seconds: f64, rt_servo: &str) -> Result<Value> {
    let mut rig = Rig::start_with("jitter", "", rt_servo, &[]);
    let mut producer = Producer::new(Duration::from_millis(60), ACTION);
    // Back and forth, so a long run stays inside the workspace box.
    let leg = Duration::from_secs(2);
    let mut left = Duration::try_from_secs_f64(seconds).context("--seconds must be >= 0")?;
    while !left.is_zero() {
        let d = left.min(leg);
        rig.run_for(d, Some(&mut producer));
        left -= d;
        producer.action[0] = -producer.action[0];
        producer.action[1] = -producer.action[1];
    }
    let status = rig.stop();
    if !status.success() {
        bail!("flowrt-servo exited with {status}");
    }
    let text = std::fs::read_to_string(&rig.summary)
        .with_context(|| format!("reading {}", rig.summary.display()))?;
    serde_json::from_str(&text).context("parsing the servo's summary")
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let mut runs = vec![run(
        cli.seconds,
        "priority = 0\nmlock = true\nrequired = false",
    )?];
    if fifo_permitted() {
        let rt = format!("priority = {FIFO_PRIORITY}\nmlock = true\nrequired = true");
        runs.push(run(cli.seconds, &rt)?);
    } else {
        eprintln!("SCHED_FIFO is not permitted here: only the normal-scheduler run");
    }
    let best = runs.last().cloned().unwrap_or(Value::Null);
    let pick = |key: &str| best.get(key).cloned().unwrap_or(Value::Null);
    let out = serde_json::json!({
        "ticks": pick("ticks"),
        "missed_periods": pick("missed_periods"),
        "wake_latency_ns": pick("wake_latency_ns"),
        "compute_ns": pick("compute_ns"),
        "late": pick("late"),
        "starved": pick("starved"),
        "sched": pick("sched"),
        "seconds": cli.seconds,
        "runs": runs,
    });
    let text = serde_json::to_string_pretty(&out)?;
    println!("{text}");
    if let Some(path) = &cli.json {
        std::fs::write(path, &text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
