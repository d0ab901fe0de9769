//! flowrt-recorder: records every topic of a deployment into MCAP episodes.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::Result;
use clap::Parser;
use flowrt_runtime::bus::Bus;
use flowrt_runtime::health::Health;
use rt_config::Config;

/// Records every topic into one MCAP file per episode.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    /// The deployment file; the embedded default when absent.
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let cfg = Config::load(cli.config.as_deref())?;
    let rt = flowrt_runtime::rt::apply(&cfg.rt.recorder)?;
    for w in &rt.warnings {
        tracing::warn!("{w}");
    }
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))?;
    }
    let bus = Bus::builder()
        .namespace(&cfg.bus.namespace)
        .name("flowrt-recorder")
        .create()?;
    let mut health = Health::from_env();
    let report = flowrt_services::recorder::run(&cfg, &bus, &stop, &mut health)?;
    health.stopping();
    for path in &report.episodes {
        tracing::info!("wrote {}", path.display());
    }
    if report.lost > 0 {
        tracing::warn!(
            "{} samples were lost on the bus (the recorder fell behind)",
            report.lost
        );
    }
    if let Some(f) = report.failure {
        tracing::error!("recording failed: {f}");
    }
    Ok(())
}
