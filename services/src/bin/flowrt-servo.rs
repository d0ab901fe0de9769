//! flowrt-servo: the 500 Hz hard-real-time servo that owns the robot link (see
//! `flowrt_services::servo`). Runs until SIGTERM/SIGINT, then decelerates, stops the robot
//! program, closes the link and exits 0.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use clap::Parser;
use flowrt_runtime::alloc::CountingAllocator;
use flowrt_services::servo;

/// Counts heap allocations per thread (a thread-local increment on top of the system allocator),
/// so the summary can say what the servo thread allocated after start-up: zero is the claim.
#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

#[derive(Parser, Debug)]
#[command(version, about = "flowrt's 500 Hz servo: chunks in, RTDE commands out")]
struct Cli {
    /// flowrt.toml (default: the embedded deployment).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Write the run's summary (ticks, latency percentiles, cadence counters) here as JSON at exit.
    #[arg(long)]
    summary_json: Option<PathBuf>,
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let cli = Cli::parse();
    let cfg = rt_config::Config::load(cli.config.as_deref()).map_err(|e| anyhow::anyhow!("{e}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("installing the SIGINT/SIGTERM handler")?;
    }
    let summary = servo::run(&cfg, stop)?;
    if let Some(path) = &cli.summary_json {
        let json = serde_json::to_string_pretty(&summary).context("encoding the summary")?;
        std::fs::write(path, json)
            .with_context(|| format!("writing the summary to {}", path.display()))?;
    }
    Ok(())
}
