//! flowrt-camera: the agent and hand views at the cameras' rate (see `flowrt_services::camera`).
//!
//! `flowrt-camera [--config flowrt.toml]`: prints `flowrt-camera ready` once both cameras and
//! their topics are open, and `flowrt-camera summary key=value ...` (frames, empty ticks,
//! dropped frames and stalls per camera, masks, late and dropped ticks) when SIGTERM or SIGINT stops it.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;

#[derive(Debug, Parser)]
#[command(
    version,
    about = "flowrt's cameras: synthetic world, V4L2 or replay, zero-copy on the bus"
)]
struct Cli {
    /// flowrt.toml of the deployment (default: the embedded one).
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let cli = Cli::parse();
    let cfg = rt_config::Config::load(cli.config.as_deref())?;
    let stats = flowrt_services::camera::service::run(&cfg).context("flowrt-camera")?;
    tracing::info!(%stats, "stopped");
    println!("flowrt-camera summary {stats}");
    Ok(())
}
