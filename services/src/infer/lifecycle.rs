//! The lifecycle both inference services share: configure (logging, signals, the config file),
//! ready (model warmed up, ports open), run, stop (on SIGTERM/SIGINT, with a summary).

use std::io::Write;
use std::path::PathBuf;

use clap::Parser;

use super::shutdown::{self, SignalError};

/// Command line of an inference service.
#[derive(Debug, Parser)]
struct Cli {
    /// flowrt.toml of the deployment (default: the embedded one).
    #[arg(long)]
    config: Option<PathBuf>,
}

/// A service could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Config(#[from] rt_config::ConfigErrors),
    #[error(transparent)]
    Signal(#[from] SignalError),
    #[error("[rt.{section}]: {source}")]
    Rt {
        section: &'static str,
        source: flowrt_runtime::rt::RtError,
    },
}

/// Logs to stderr (`RUST_LOG` filters, default info), routes SIGTERM/SIGINT to
/// [`shutdown::requested`], loads the config named by `--config` and applies the service's
/// `[rt.<section>]` before any model thread exists, so those threads inherit it.
pub fn configure(
    section: &'static str,
    rt: fn(&rt_config::Rt) -> &rt_config::RtService,
) -> Result<rt_config::Config, StartError> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let cli = Cli::parse();
    shutdown::install()?;
    let cfg = rt_config::Config::load(cli.config.as_deref())?;
    let report = flowrt_runtime::rt::apply(rt(&cfg.rt))
        .map_err(|source| StartError::Rt { section, source })?;
    for warning in &report.warnings {
        tracing::warn!("[rt.{section}] not applied: {warning}");
    }
    Ok(cfg)
}

/// The one place a service says it is ready, after its model is warmed up and its ports are
/// open: prints `SERVICE ready` on stdout (flushed; tests wait for it) and logs it. systemd's
/// notify (READY=1) goes out here too, and the returned handle pets the watchdog.
pub fn ready(service: &str) -> flowrt_runtime::health::Health {
    tracing::info!(service, "ready");
    // systemd (Type=notify) and `flowrt up` wait for this; the caller pets the watchdog.
    let health = flowrt_runtime::health::Health::from_env();
    health.ready();
    let mut out = std::io::stdout().lock();
    // A closed stdout (a service under systemd without a terminal) must not stop the service.
    let _ = writeln!(out, "{service} ready");
    let _ = out.flush();
    health
}
