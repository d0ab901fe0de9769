//! `flowrt`: the command-line tool. It parses arguments and dispatches to the libraries that do
//! the work: `rt-config` (config), `flowrt-up` (up), `flowrt-episode` (episode) and
//! `flowrt-learn` (demos, train, eval).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use flowrt_episode::Recording;
use flowrt_learn::{demos, eval, train};
use flowrt_up::UpOptions;
use rt_config::Config;

/// Examples shown under the subcommand list of `flowrt --help`.
const EXAMPLES: &str = "\
Examples:
  flowrt up                                   run the embedded default (simulated UR5e, tiny models)
  flowrt up --config my.toml --seconds 30     run a deployment for 30 s
  flowrt config check my.toml                 validate a deployment file
  flowrt episode info recordings/*.mcap       summarise recordings
  flowrt demos --task 1 --episodes 20 --out demos/task1
  flowrt label demos/real/*.mcap              click the task objects' masks in the browser
  flowrt train policy --data demos/task1 --predictor p.safetensors --out policy.safetensors
  flowrt eval --policy policy.safetensors --task 1 --scenario seen --episodes 20";

/// flowrt: an object-flow-guided manipulation policy on a Universal Robots arm, in hard real time.
///
/// Cameras, an object-flow predictor and a diffusion policy feed a 500 Hz servo over iceoryx2
/// shared memory; the servo drives the arm over RTDE (or flowrt-ursim, its simulator). Each
/// subcommand has its own --help.
#[derive(Debug, Parser)]
#[command(name = "flowrt", version, after_help = EXAMPLES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Validate a deployment file or print the effective configuration.
    Config {
        #[command(subcommand)]
        action: ConfigAction,
    },
    /// Run a deployment: every service it needs, supervised, with a live status line.
    Up {
        /// The deployment file (default: the embedded one).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        seconds: Option<f64>,
        /// Stream every service's log here instead of a log file per service.
        #[arg(short, long)]
        verbose: bool,
        /// Where the per-service logs go (default: $XDG_STATE_HOME/flowrt/up/<UTC time>).
        #[arg(long, value_name = "DIR")]
        log_dir: Option<PathBuf>,
        /// Serve a live view to Foxglove (flowrt-live on `[live] host:port`, loopback by
        /// default): open ws://127.0.0.1:8765 in Foxglove with docs/foxglove/flowrt.json.
        #[arg(long)]
        live: bool,
    },
    /// Inspect recorded episodes (MCAP files of flowrt-recorder).
    Episode {
        #[command(subcommand)]
        action: EpisodeAction,
    },
    /// Record demonstrations in the synthetic world (robot: a scripted expert drives the servo).
    Demos(demos::DemosOptions),
    /// Drive the arm from a SpaceMouse or the keyboard and record robot demos (button 2 or
    /// Enter starts and stops an episode, button 1 or space toggles the gripper).
    Teleop(flowrt_learn::teleop::TeleopArgs),
    /// Record human demos from the cameras (no robot): Enter starts and stops an episode.
    Record(flowrt_learn::record::RecordArgs),
    /// Label the objects of demo episodes in the browser: clicks, propagated, saved as masks.
    Label(flowrt_learn::label::cli::LabelArgs),
    /// Train the flow predictor or the policy on demo episodes.
    Train {
        #[command(subcommand)]
        model: TrainModel,
    },
    /// Closed-loop evaluation in the synthetic world (success, jerkiness, late/starved; --table).
    Eval(eval::EvalArgs),
    /// Write demo episodes in another format (`flowrt export lerobot EPISODES... --out DIR`).
    Export {
        #[command(subcommand)]
        format: flowrt_learn::lerobot::ExportFormat,
    },
    /// Read another format into demo episodes (`flowrt import lerobot DIR --out DEMOS`).
    Import {
        #[command(subcommand)]
        format: flowrt_learn::lerobot::ImportFormat,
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
        /// The deployment file (default: the embedded one).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
    },
}

#[derive(Debug, Subcommand)]
enum EpisodeAction {
    /// Each episode's summary and per-topic message counts.
    Info {
        /// The recordings.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Action jerkiness (Eq. 14), chunk cadence and late/starved/rejected counts per episode.
    Metrics {
        /// The recordings.
        #[arg(required = true)]
        files: Vec<PathBuf>,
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
enum TrainModel {
    /// The object-flow predictor (L_flow, augmentation, held-out Dice/focal/IoU report).
    Predictor(train::cli::PredictorArgs),
    /// The diffusion policy (Eq. 13) on predicted, ground-truth or no flow (BC-0).
    Policy(train::cli::PolicyArgs),
}

fn main() -> ExitCode {
    let command = Cli::parse().command;
    if !matches!(command, Command::Config { .. } | Command::Episode { .. }) {
        flowrt_runtime::lifecycle::logging::init();
    }
    let (name, result) = match command {
        Command::Config { action } => return config(action),
        Command::Up {
            config,
            seconds,
            verbose,
            log_dir,
            live,
        } => {
            let options = UpOptions {
                seconds,
                verbose,
                log_dir,
            };
            let result = Config::load(config.as_deref())
                .map_err(anyhow::Error::from)
                .and_then(|mut cfg| {
                    cfg.live.enabled |= live;
                    flowrt_up::up(&cfg, &options)
                });
            match result {
                Ok(outcome) if outcome.clean => return ExitCode::SUCCESS,
                Ok(_) => return ExitCode::FAILURE,
                Err(e) => ("up", Err(e)),
            }
        }
        Command::Episode { action } => ("episode", episode(action)),
        Command::Demos(options) => ("demos", demos::run(&options).map(drop)),
        Command::Teleop(args) => ("teleop", teleop(&args)),
        Command::Record(args) => ("record", record(&args)),
        Command::Label(args) => ("label", flowrt_learn::label::cli::main(&args)),
        Command::Train { model } => ("train", train_and_print(&model)),
        // These errors say their causes themselves.
        Command::Eval(args) => ("eval", eval::main(args).map_err(|e| anyhow::anyhow!("{e}"))),
        Command::Export { format } => (
            "export",
            flowrt_learn::lerobot::export_main(&format).map_err(anyhow::Error::from),
        ),
        Command::Import { format } => (
            "import",
            flowrt_learn::lerobot::import_main(&format).map_err(anyhow::Error::from),
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("flowrt {name}: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn config(action: ConfigAction) -> ExitCode {
    let mut failed = false;
    match action {
        ConfigAction::Check { files } => {
            for file in &files {
                let config = Config::from_file(file);
                for warning in config.iter().flat_map(Config::warnings) {
                    eprintln!("{}: warning: {warning}", file.display());
                }
                match config {
                    Ok(_) if files.len() == 1 => println!("ok"),
                    Ok(_) => println!("{}: ok", file.display()),
                    Err(e) => {
                        failed = true;
                        eprintln!("{e}");
                    }
                }
            }
        }
        ConfigAction::Show { config } => match Config::load(config.as_deref()) {
            Ok(cfg) => print!("{}", cfg.to_toml()),
            Err(e) => {
                failed = true;
                eprintln!("{e}");
            }
        },
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

fn episode(action: EpisodeAction) -> anyhow::Result<()> {
    match action {
        EpisodeAction::Info { files } => {
            for file in &files {
                print!("{}", Recording::open(file)?.info()?.report(file));
            }
        }
        EpisodeAction::Metrics { files, h_e } => {
            for file in &files {
                let rec = Recording::open(file)?;
                let h_e = h_e
                    .or_else(|| rec.info().ok().and_then(|i| i.h_e()))
                    .unwrap_or(4);
                if files.len() > 1 {
                    println!("{}", file.display());
                }
                print!("{}", flowrt_episode::metrics(&rec, h_e)?.report(h_e));
            }
        }
        EpisodeAction::Recover { file, out } => recover(&file, &out)?,
    }
    Ok(())
}

fn recover(file: &Path, out: &Path) -> anyhow::Result<()> {
    let stats = Recording::open(file)?.recover(out)?;
    println!(
        "recovered {} messages into {}; skipped {} corrupt region(s), {} bytes",
        stats.messages,
        out.display(),
        stats.corrupt_regions,
        stats.skipped_bytes
    );
    Ok(())
}

/// Teleoperates; a lost input device is a failure (the arm was stopped), after the summary.
fn teleop(args: &flowrt_learn::teleop::TeleopArgs) -> anyhow::Result<()> {
    let report = flowrt_learn::teleop::run(args)?;
    print_saved(&report.saved);
    match report.lost {
        Some(why) => anyhow::bail!("the input device was lost ({why}); the arm was stopped"),
        None => Ok(()),
    }
}

fn record(args: &flowrt_learn::record::RecordArgs) -> anyhow::Result<()> {
    print_saved(&flowrt_learn::record::run(args)?);
    Ok(())
}

/// One line per demo written, for scripts.
fn print_saved(saved: &[flowrt_learn::teleop::episodes::Saved]) {
    for s in saved {
        println!(
            "{} kept_s={:.2} recorded_s={:.2}{}",
            s.path.display(),
            s.kept_s,
            s.recorded_s,
            s.fault
                .as_ref()
                .map_or(String::new(), |f| format!(" fault={f:?}"))
        );
    }
}

/// Runs a training and prints its report as JSON.
fn train_and_print(model: &TrainModel) -> anyhow::Result<()> {
    // Training errors say their causes themselves.
    let said = |e: train::TrainError| anyhow::anyhow!("{e}");
    let json = match model {
        TrainModel::Predictor(args) => {
            serde_json::to_string_pretty(&train::cli::run_predictor(args).map_err(said)?)
        }
        TrainModel::Policy(args) => {
            serde_json::to_string_pretty(&train::cli::run_policy(args).map_err(said)?)
        }
    }?;
    println!("{json}");
    Ok(())
}
