//! The one lifecycle of every flowrt process: configure, ready, run, stop.
//!
//! [`main`] is a service's whole `main`: it sets up logging ([`logging`]), loads and validates the
//! deployment file, installs the stop signal ([`Stop`]), applies the service's `[rt.<service>]`
//! before any worker thread exists (so they inherit it), runs the service's body with a
//! [`Process`], and writes the body's summary: `NAME summary key=value ...` on stdout and, with
//! `--summary-json FILE`, as JSON. The body says [`Process::ready`] once its ports are open and
//! its model is warm (stdout's `NAME ready`, systemd's `READY=1`) and runs until
//! [`Process::stop_requested`]. Errors end the process with exit code 1 and their whole chain of
//! causes on stderr. copper-rs's task lifecycle (new, start, process, stop) is the model.
//!
//! ```no_run
//! use flowrt_runtime::lifecycle::{self, Service};
//!
//! #[derive(serde::Serialize)]
//! struct Counted { loops: u64 }
//! impl std::fmt::Display for Counted {
//!     fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
//!         write!(f, "loops={}", self.loops)
//!     }
//! }
//!
//! fn main() -> std::process::ExitCode {
//!     let service = Service::new("flowrt-example", "recorder").about("counts until stopped");
//!     lifecycle::main(service, |process| {
//!         process.ready("");
//!         let mut loops = 0;
//!         while !process.stop_requested() {
//!             loops += 1;
//!             std::thread::sleep(std::time::Duration::from_millis(10));
//!         }
//!         Ok::<_, std::io::Error>(Counted { loops })
//!     })
//! }
//! ```

pub mod logging;
mod stop;

use std::error::Error;
use std::fmt::Display;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use rt_config::{Config, ConfigErrors, RtService};
use serde::Serialize;

use crate::health::Health;
use crate::rt::{RtError, RtReport};

pub use stop::{Stop, StopError};

/// The command line every service shares.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Args {
    /// flowrt.toml of the deployment (default: the embedded one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Write the run's summary here as JSON when the service stops.
    #[arg(long, value_name = "FILE")]
    pub summary_json: Option<PathBuf>,
}

/// A service's identity: its binary name and its `[rt.<section>]`.
#[derive(Debug, Clone, Copy)]
pub struct Service {
    name: &'static str,
    section: &'static str,
    about: &'static str,
    rt_on_own_thread: bool,
}

impl Service {
    /// `name` is the binary (`flowrt-camera`), `section` its key under `[rt]` (`camera`).
    pub const fn new(name: &'static str, section: &'static str) -> Self {
        Self {
            name,
            section,
            about: "",
            rt_on_own_thread: false,
        }
    }

    /// What `--help` says the service is.
    pub const fn about(mut self, about: &'static str) -> Self {
        self.about = about;
        self
    }

    /// The service applies `[rt.<section>]` on one thread of its own with [`Process::apply_rt`]
    /// (the servo: only its 500 Hz thread runs SCHED_FIFO, not its bus and logging threads).
    pub const fn rt_on_own_thread(mut self) -> Self {
        self.rt_on_own_thread = true;
        self
    }
}

/// A service could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The deployment file is missing or invalid.
    #[error(transparent)]
    Config(#[from] ConfigErrors),
    /// The stop signal could not be installed.
    #[error(transparent)]
    Stop(#[from] StopError),
    /// `[rt.<section>]` is required and could not be applied.
    #[error("[rt.{section}]: {source}")]
    Rt {
        /// The section's key under `[rt]`.
        section: &'static str,
        /// What failed.
        #[source]
        source: RtError,
    },
}

/// A running service, as its body sees it.
#[derive(Debug)]
pub struct Process {
    service: Service,
    config: Config,
    stop: Stop,
    health: Health,
}

impl Process {
    /// Configure: logging, the deployment file, the stop signal and `[rt.<section>]`.
    pub fn start(service: Service, args: &Args) -> Result<Self, StartError> {
        logging::init();
        let config = Config::load(args.config.as_deref())?;
        let stop = Stop::install()?;
        let process = Self {
            service,
            config,
            stop,
            health: Health::from_env(),
        };
        if !service.rt_on_own_thread {
            process.apply_rt().map_err(|source| StartError::Rt {
                section: service.section,
                source,
            })?;
        }
        Ok(process)
    }

    /// The effective deployment.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The stop signal (SIGTERM, SIGINT).
    pub fn stop(&self) -> Stop {
        self.stop
    }

    /// Whether SIGTERM or SIGINT asked the service to stop.
    pub fn stop_requested(&self) -> bool {
        self.stop.requested()
    }

    /// Readiness, watchdog and status for the process manager.
    pub fn health(&mut self) -> &mut Health {
        &mut self.health
    }

    /// The service's `[rt.<section>]`.
    pub fn rt_settings(&self) -> &RtService {
        self.config
            .rt
            .service(self.service.section)
            .expect("a service's section is one of [rt]'s keys")
    }

    /// Applies `[rt.<section>]` to the calling thread (and the threads it starts later); a
    /// setting that is not required and fails is logged as `[rt.<section>] not applied: ...`.
    pub fn apply_rt(&self) -> Result<RtReport, RtError> {
        apply_rt(self.service.section, self.rt_settings())
    }

    /// Ready: ports open, model warm. Prints `NAME ready[ detail]` on stdout (flushed; tests and
    /// scripts wait for it), logs it and tells the process manager (`READY=1`).
    pub fn ready(&mut self, detail: &str) {
        let line = if detail.is_empty() {
            format!("{} ready", self.service.name)
        } else {
            format!("{} ready {detail}", self.service.name)
        };
        tracing::info!("{line}");
        self.health.ready();
        let mut out = std::io::stdout().lock();
        // A closed stdout (a service under systemd without a terminal) must not stop the service.
        let _ = writeln!(out, "{line}");
        let _ = out.flush();
    }

    /// Stop: tells the manager, prints `NAME summary ...` and writes `--summary-json`.
    fn finish<S: Display + Serialize>(&self, summary: &S, args: &Args) -> std::io::Result<()> {
        self.health.stopping();
        tracing::info!("stopped: {summary}");
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{} summary {summary}", self.service.name);
        let _ = out.flush();
        if let Some(path) = &args.summary_json {
            let json = serde_json::to_string_pretty(summary).map_err(std::io::Error::other)?;
            std::fs::write(path, json).map_err(|e| {
                std::io::Error::new(e.kind(), format!("writing {}: {e}", path.display()))
            })?;
        }
        Ok(())
    }
}

/// Applies `[rt.<section>]` to the calling thread; see [`Process::apply_rt`].
pub fn apply_rt(section: &str, settings: &RtService) -> Result<RtReport, RtError> {
    let report = crate::rt::apply(settings)?;
    for warning in &report.warnings {
        tracing::warn!("[rt.{section}] not applied: {warning}");
    }
    Ok(report)
}

// No flags beyond `Args` (a doc comment here would become every service's `--help` text).
#[derive(Debug, clap::Args)]
struct NoFlags {}

/// A service's whole `main`: parses [`Args`], [`Process::start`], `body`, then its summary; exit
/// code 0 on a clean stop, 1 (with the error and its causes on stderr) otherwise.
pub fn main<S, E>(service: Service, body: impl FnOnce(&mut Process) -> Result<S, E>) -> ExitCode
where
    S: Display + Serialize,
    E: Into<Box<dyn Error + Send + Sync>>,
{
    main_with(service, |process, _: NoFlags| body(process))
}

/// [`main`] for a service with flags of its own (`F`) beside [`Args`].
pub fn main_with<F, S, E>(
    service: Service,
    body: impl FnOnce(&mut Process, F) -> Result<S, E>,
) -> ExitCode
where
    F: clap::FromArgMatches + clap::Args,
    S: Display + Serialize,
    E: Into<Box<dyn Error + Send + Sync>>,
{
    use clap::FromArgMatches as _;
    let command = F::augment_args(<Args as clap::Args>::augment_args(clap::Command::new(
        service.name,
    )))
    // After the flags: their structs' doc comments must not become the service's description.
    .version(env!("CARGO_PKG_VERSION"))
    .about(service.about);
    let matches = command.get_matches();
    let parsed =
        Args::from_arg_matches(&matches).and_then(|a| Ok((a, F::from_arg_matches(&matches)?)));
    let (args, flags) = match parsed {
        Ok(parsed) => parsed,
        Err(e) => e.exit(),
    };
    let mut process = match Process::start(service, &args) {
        Ok(p) => p,
        Err(e) => return fail(service.name, &e),
    };
    match body(&mut process, flags) {
        Ok(summary) => match process.finish(&summary, &args) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(service.name, &e),
        },
        Err(e) => fail(service.name, e.into().as_ref()),
    }
}

/// Says `name: error: cause: cause` on stderr (as an error-priority line under systemd); exit
/// code 1.
fn fail(name: &str, error: &(dyn Error + 'static)) -> ExitCode {
    let chain = error_chain(error);
    match logging::Sink::detect() {
        logging::Sink::Journal => tracing::error!("{chain}"),
        logging::Sink::Terminal | logging::Sink::Plain => eprintln!("{name}: {chain}"),
    }
    ExitCode::FAILURE
}

/// An error and its sources, `: `-separated, each said once (a cause that a message already
/// quotes in full is not repeated).
pub fn error_chain(error: &(dyn Error + 'static)) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(cause) = source {
        let said = cause.to_string();
        if !text.contains(&said) {
            text.push_str(": ");
            text.push_str(&said);
        }
        source = cause.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("opening the bus")]
    struct Outer(#[source] std::io::Error);

    #[test]
    fn an_error_chain_names_every_cause_once() {
        let e = Outer(std::io::Error::other("permission denied"));
        assert_eq!(error_chain(&e), "opening the bus: permission denied");
        let quoted = StartError::Rt {
            section: "servo",
            source: RtError::Mlock {
                errno: "EPERM".into(),
            },
        };
        let text = error_chain(&quoted);
        assert_eq!(text.matches("cannot lock memory").count(), 1, "{text}");
    }
}
