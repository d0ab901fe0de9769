//! `flowrt`: the launcher and the user's tool (configuration checks, and later `up`, episodes,
//! training and evaluation).

use std::path::PathBuf;
use std::process::ExitCode;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use clap::{Parser, Subcommand};
use flowrt_services::recorder::Recording;
use flowrt_services::up::{Plan, Supervisor, SupervisorOptions, own_dir};
use rt_config::Config;

/// flowrt: an object-flow manipulation policy on a UR arm, in hard real time.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect and validate deployment files.
    Config {
        #[command(subcommand)]
        action: ConfigAction,
    },
    /// Inspect recorded episodes (MCAP files of flowrt-recorder).
    Episode {
        #[command(subcommand)]
        action: EpisodeAction,
    },
    /// Closed-loop evaluation in the synthetic world (success, jerkiness, late/starved; --table).
    Eval(flowrt_services::eval::EvalArgs),
    /// Record demonstrations in the synthetic world (robot: a scripted expert drives the real servo).
    Demos(flowrt_services::demos::DemosOptions),
    /// Run the deployment (the embedded default without --config).
    Up {
        /// The deployment file; the embedded default when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        seconds: Option<f64>,
    },
    /// Train the flow predictor or the policy on demo episodes.
    Train {
        #[command(subcommand)]
        model: TrainModel,
    },
}

#[derive(Debug, Subcommand)]
enum TrainModel {
    /// The object-flow predictor (L_flow, augmentation, held-out Dice/focal/IoU report).
    Predictor(flowrt_services::train::cli::PredictorArgs),
    /// The diffusion policy (Eq. 13) on predicted, ground-truth or no flow (BC-0).
    Policy(flowrt_services::train::cli::PolicyArgs),
}

#[derive(Debug, Subcommand)]
enum EpisodeAction {
    /// The episode's summary and per-topic message counts.
    Info {
        /// The recording.
        file: PathBuf,
    },
    /// Action jerkiness (Eq. 14), chunk cadence and late/starved/rejected counts.
    Metrics {
        /// The recording.
        file: PathBuf,
        /// Actions each chunk should contribute (default: the recording's h_e, else 4).
        #[arg(long)]
        h_e: Option<usize>,
    },
    /// Rewrite a recording whose recorder died (no index) into a complete file.
    Recover {
        /// The damaged recording.
        file: PathBuf,
        /// Where to write the recovered one.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Debug, Subcommand)]
enum ConfigAction {
    /// Validate files: prints "ok" per file, or every error, and exits non-zero on any error.
    Check {
        /// Files to check.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Print the effective configuration (every key, defaults included).
    Show {
        /// The deployment file; the embedded default when absent.
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Config {
            action: ConfigAction::Check { files },
        } => check(&files),
        Command::Config {
            action: ConfigAction::Show { config },
        } => with_config(config.as_deref(), |cfg| print!("{}", cfg.to_toml())),
        Command::Demos(options) => {
            init_logging();
            match flowrt_services::demos::run(&options) {
                Ok(_) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("flowrt demos: {e:#}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Episode { action } => match episode(action) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("flowrt episode: {e:#}");
                ExitCode::FAILURE
            }
        },
        Command::Train { model } => train(&model),
        Command::Eval(args) => {
            init_logging();
            match flowrt_services::eval::main(args) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("flowrt eval: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Up { config, seconds } => {
            init_logging();
            match Config::load(config.as_deref())
                .map_err(anyhow::Error::from)
                .and_then(|cfg| up(&cfg, seconds))
            {
                Ok(code) => code,
                Err(e) => {
                    eprintln!("flowrt up: {e:#}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}

fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
}

fn episode(action: EpisodeAction) -> anyhow::Result<()> {
    match action {
        EpisodeAction::Info { file } => {
            let info = Recording::open(&file)?.info()?;
            println!("{}", file.display());
            if info.complete {
                for (k, v) in &info.summary {
                    println!("  {k}: {v}");
                }
            } else {
                println!(
                    "  incomplete: the recorder stopped before writing its index and summary; \
                     `flowrt episode recover {} --out FIXED.mcap` rewrites it (or `mcap recover`)",
                    file.display()
                );
            }
            let (first, last) = info.span_unix_ns;
            println!("  span_s: {:.3}", last.saturating_sub(first) as f64 / 1e9);
            for (topic, n) in &info.messages {
                println!("  {topic}: {n} messages");
            }
        }
        EpisodeAction::Metrics { file, h_e } => {
            let rec = Recording::open(&file)?;
            let h_e = h_e
                .or_else(|| {
                    rec.info()
                        .ok()
                        .and_then(|i| i.summary.get("h_e").and_then(|v| v.parse().ok()))
                })
                .unwrap_or(4);
            let m = flowrt_services::recorder::metrics(&rec, h_e)?;
            match m.jerkiness {
                Some(j) => println!(
                    "jerkiness: {j:.6e} over {} executed actions",
                    m.executed_actions
                ),
                None => println!(
                    "jerkiness: n/a ({} executed actions, 3 needed)",
                    m.executed_actions
                ),
            }
            let (lo, hi) = m.actions_per_chunk_min_max;
            println!(
                "cadence: {} chunks executed, {} with exactly h_e = {h_e} actions (min {lo}, max {hi}); accepted every {:.1} ms (p50), max gap {:.1} ms",
                m.chunks_executed,
                m.chunks_with_h_e,
                m.accept_interval_ms_p50_max.0,
                m.accept_interval_ms_p50_max.1
            );
            let count = |k: &str| m.events.get(k).copied().unwrap_or(0);
            println!(
                "events: accepted {}, rejected {}, late {}, starved {}, resumed {}, faults {}",
                count("Accepted"),
                count("Rejected"),
                count("Late"),
                count("Starved"),
                count("Resumed"),
                count("Fault")
            );
            for (reason, n) in &m.rejections {
                println!("  rejected {reason}: {n}");
            }
        }
        EpisodeAction::Recover { file, out } => {
            let n = Recording::open(&file)?.recover(&out)?;
            println!("recovered {n} messages into {}", out.display());
        }
    }
    Ok(())
}

fn check(files: &[PathBuf]) -> ExitCode {
    let mut failed = false;
    for file in files {
        match Config::from_file(file) {
            Ok(_) if files.len() == 1 => println!("ok"),
            Ok(_) => println!("{}: ok", file.display()),
            Err(e) => {
                failed = true;
                eprintln!("{e}");
            }
        }
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

fn with_config(path: Option<&std::path::Path>, run: impl FnOnce(&Config)) -> ExitCode {
    match Config::load(path) {
        Ok(cfg) => {
            run(&cfg);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}

/// Runs a training and prints its report as JSON.
fn train(model: &TrainModel) -> ExitCode {
    use flowrt_services::train::cli::{run_policy, run_predictor};
    let report = match model {
        TrainModel::Predictor(args) => {
            run_predictor(args).map(|r| serde_json::to_string_pretty(&r))
        }
        TrainModel::Policy(args) => run_policy(args).map(|r| serde_json::to_string_pretty(&r)),
    };
    match report {
        Ok(json) => {
            println!("{}", json.unwrap_or_default());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("flowrt train: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Starts the deployment's services under supervision until `seconds` pass or a signal arrives.
fn up(cfg: &Config, seconds: Option<f64>) -> anyhow::Result<ExitCode> {
    let plan = Plan::for_config(cfg);
    flowrt_services::up::check_models(cfg)?;
    let run_dir = tempfile::Builder::new().prefix("flowrt-up-").tempdir()?;
    // Every child reads the same effective configuration, embedded default or not.
    let config = run_dir.path().join("flowrt.toml");
    std::fs::write(&config, cfg.to_toml())?;
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))?;
    }
    let names: Vec<&str> = plan.services.iter().map(|s| s.name).collect();
    eprintln!("flowrt up: starting {}", names.join(", "));
    let options = SupervisorOptions {
        config,
        bin_dir: own_dir()?,
        run_dir: run_dir.path().to_owned(),
        duration: seconds.map(Duration::from_secs_f64),
    };
    let outcome = Supervisor::new(&plan, options, stop)?.run()?;
    let restarts: Vec<String> = outcome
        .restarts
        .iter()
        .map(|(n, r)| format!("{n} {r}"))
        .collect();
    eprintln!("flowrt up: stopped (restarts: {})", restarts.join(", "));
    Ok(if outcome.clean {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
