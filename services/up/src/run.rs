//! `flowrt up` as a whole: check the models, find (or build) the binaries, hand every service the
//! same effective configuration, supervise them until the time is up or a signal arrives.

use std::path::PathBuf;
use std::time::Duration;

use flowrt_runtime::lifecycle::Stop;
use rt_config::Config;

use super::binaries::service_binaries;
use super::plan::Plan;
use super::preflight::check_models;
use super::supervisor::{Outcome, Supervisor, SupervisorOptions};

/// How `flowrt up` runs.
#[derive(Debug, Clone, Default)]
pub struct UpOptions {
    /// Stop after this many seconds (None: until Ctrl-C or SIGTERM).
    pub seconds: Option<f64>,
    /// Stream every service's log to stderr instead of a log file per service.
    pub verbose: bool,
    /// Where the per-service logs go (default: [`default_log_dir`]).
    pub log_dir: Option<PathBuf>,
}

/// `$XDG_STATE_HOME/flowrt/up/<UTC time>` (`~/.local/state/...`; the temp dir without a home).
pub fn default_log_dir() -> PathBuf {
    let base = std::env::var_os("XDG_STATE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/state")))
        .unwrap_or_else(std::env::temp_dir);
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    base.join("flowrt/up").join(utc_stamp(secs))
}

/// `YYYYMMDD-HHMMSS` of a Unix time, UTC.
pub fn utc_stamp(unix_s: u64) -> String {
    let (days, rem) = (unix_s / 86_400, unix_s % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Runs the deployment `cfg` until the time is up or a signal arrives.
pub fn up(cfg: &Config, options: &UpOptions) -> anyhow::Result<Outcome> {
    let plan = Plan::for_config(cfg);
    check_models(cfg)?;
    let bin_dir = service_binaries(cfg, &plan)?;
    let run_dir = tempfile::Builder::new().prefix("flowrt-up-").tempdir()?;
    // Every child reads the same effective configuration, embedded default or not.
    let config = run_dir.path().join("flowrt.toml");
    std::fs::write(&config, cfg.to_toml())?;
    let stop = Stop::install()?;
    let logs = if options.verbose {
        None
    } else {
        let dir = options.log_dir.clone().unwrap_or_else(default_log_dir);
        std::fs::create_dir_all(&dir).map_err(|e| {
            anyhow::anyhow!("cannot create the log directory {}: {e}", dir.display())
        })?;
        Some(dir)
    };
    let names: Vec<&str> = plan.services.iter().map(|s| s.name).collect();
    match &logs {
        Some(dir) => eprintln!(
            "flowrt up: starting {}; each service logs to {}/NAME.log (-v shows them here)",
            names.join(", "),
            dir.display()
        ),
        None => eprintln!("flowrt up: starting {}", names.join(", ")),
    }
    let supervisor_options = SupervisorOptions {
        config,
        bin_dir,
        run_dir: run_dir.path().to_owned(),
        duration: options.seconds.map(Duration::from_secs_f64),
        logs: logs.clone(),
        status_line: true,
    };
    let outcome = Supervisor::new(&plan, supervisor_options, move || stop.requested())?.run()?;
    let restarts: Vec<String> = outcome
        .restarts
        .iter()
        .map(|(n, r)| format!("{n} {r}"))
        .collect();
    eprintln!("flowrt up: stopped (restarts: {})", restarts.join(", "));
    if let Some(dir) = logs {
        eprintln!("flowrt up: logs in {}", dir.display());
    }
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_directories_are_named_by_their_utc_start() {
        assert_eq!(utc_stamp(0), "19700101-000000");
        // 2026-12-21 14:28:48 UTC.
        assert_eq!(utc_stamp(1_797_863_328), "20261221-142848");
        assert_eq!(utc_stamp(951_782_400), "20000229-000000");
    }
}
