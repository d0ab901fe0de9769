//! `flowrt`: the launcher and the user's tool (configuration checks, and later `up`, episodes,
//! training and evaluation).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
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
    /// Run the deployment (the embedded default without --config).
    Up {
        /// The deployment file; the embedded default when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        seconds: Option<f64>,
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
        Command::Up { config, seconds } => with_config(config.as_deref(), |cfg| up(cfg, seconds)),
    }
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

/// Until the services exist (issues 3-8), `up` validates the deployment and shows what it runs.
fn up(cfg: &Config, seconds: Option<f64>) {
    let origin = if cfg == &Config::embedded() {
        "embedded default"
    } else {
        "given file"
    };
    println!("flowrt up: configuration valid ({origin})");
    println!(
        "  robot: {:?} {:?} at {}:{} | servo {} Hz, {:?} clock",
        cfg.robot.kind,
        cfg.robot.model,
        cfg.robot.host,
        cfg.robot.rtde_port,
        cfg.servo.rate_hz,
        cfg.servo.clock
    );
    println!(
        "  cadence: h_o={} h_f={} h_a={} h_e={} action_dt={} ms, {:?}",
        cfg.cadence.h_o,
        cfg.cadence.h_f,
        cfg.cadence.h_a,
        cfg.cadence.h_e,
        cfg.cadence.action_dt_ms,
        cfg.cadence.mode
    );
    println!(
        "  cameras: agent {:?} {}x{}@{} | hand {:?} {}x{}@{}",
        cfg.cameras.agent.backend,
        cfg.cameras.agent.width,
        cfg.cameras.agent.height,
        cfg.cameras.agent.fps,
        cfg.cameras.hand.backend,
        cfg.cameras.hand.width,
        cfg.cameras.hand.height,
        cfg.cameras.hand.fps
    );
    println!(
        "  models: predictor {:?} ({}) | policy {:?} ({}), {} DDIM steps",
        cfg.predictor.model.preset,
        cfg.predictor.model.weights,
        cfg.policy.model.preset,
        cfg.policy.model.weights,
        cfg.policy.ddim_steps
    );
    println!("  bus namespace: {}", cfg.bus.namespace);
    if let Some(s) = seconds {
        println!("  (--seconds {s} noted)");
    }
    println!(
        "the services are not built yet: flowrt up starts them once they exist (see the open issues)"
    );
}
