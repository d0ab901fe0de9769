//! The `flowrt eval` command line: one run (policy, predictor, task, scenario) or `--table`.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use flowrt_runtime::lifecycle::Stop;
use rt_config::{Config, Scenario};

use super::deployment::{Variant, Weights};
use super::error::EvalError;
use super::run::{DEFAULT_SEED, EvalPlan, default_time_limit, evaluate, scenario_name};
use super::table::{Cell, TableSpec, render};

/// Closed-loop rollouts through the real services in the synthetic world: success, action
/// jerkiness (Eq. 14), late/starved counts per episode and overall.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The policy's weights (.safetensors from `flowrt train policy`, or "random"), or
    /// "external": a node of your own answers on the --config's bus namespace (no flowrt-policy).
    #[arg(long, required_unless_present = "table")]
    pub policy: Option<String>,
    /// The predictor's weights (or "random"); without it no predictor runs and the policy sees
    /// no flow (BC-0).
    #[arg(long)]
    pub predictor: Option<String>,
    /// The paper's task, 1..=5.
    #[arg(long, required_unless_present = "table")]
    pub task: Option<u32>,
    /// Where the box starts: on the demos' markers (seen) or elsewhere (unseen).
    #[arg(long = "scenario", alias = "scenarios", value_parser = ["seen", "unseen"], default_value = "seen")]
    pub scenarios: String,
    /// Episodes to run.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Episode k's world is drawn from seed + k.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Seconds an episode may take (default: 30 for tasks 1 and 3, 45 for the others).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Write the report (every episode and the totals) as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Keep each episode's configuration and MCAP recording under this directory.
    #[arg(long)]
    pub recordings: Option<PathBuf>,
    /// The deployment to derive the evaluation's from (default: the embedded one).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print a Table I analogue for the checkpoints and reports a TOML file lists
    /// (see `flowrt_learn::eval::table`).
    #[arg(long, conflicts_with_all = ["policy", "predictor", "task"])]
    pub table: Option<PathBuf>,
}

/// Runs the command; per-episode lines and the report go to stdout.
pub fn main(args: EvalArgs) -> Result<(), EvalError> {
    let interrupted = Stop::install()
        .map_err(|e| EvalError::io(Path::new("a signal handler"))(std::io::Error::other(e)))?
        .flag();
    let base = Config::load(args.config.as_deref())?;
    flowrt_up::service_binaries(&base, &flowrt_up::Plan::for_config(&base)).map_err(|e| {
        EvalError::Services {
            stage: "building the services".into(),
            message: format!("{e:#}"),
        }
    })?;
    if let Some(table) = &args.table {
        return run_table(&args, &base, table, interrupted);
    }
    let (Some(policy), Some(task)) = (&args.policy, args.task) else {
        return Err(EvalError::Flag {
            flag: "--policy/--task",
            message: "both are needed unless --table is given".into(),
        });
    };
    let variant = Variant {
        policy: parse_policy(policy)?,
        predictor: args
            .predictor
            .as_deref()
            .map(|p| Weights::parse("predictor", p))
            .transpose()?,
    };
    let scenario = parse_scenario(&args.scenarios);
    let plan = EvalPlan {
        base,
        variant,
        task,
        scenario,
        episodes: args.episodes,
        seed: args.seed,
        time_limit: time_limit(args.time_limit, task)?,
        recordings: args.recordings.clone(),
    };
    let report = evaluate(&plan, interrupted, |e| println!("{e}"))?;
    println!("{report}");
    if let Some(path) = &args.json {
        write_json(path, &report)?;
    }
    Ok(())
}

fn run_table(
    args: &EvalArgs,
    base: &Config,
    table: &Path,
    interrupted: &AtomicBool,
) -> Result<(), EvalError> {
    let spec = TableSpec::load(table)?;
    let mut cells = spec.measured()?;
    for checkpoint in &spec.checkpoint {
        let variant = Variant {
            policy: parse_policy(&checkpoint.policy)?,
            predictor: checkpoint
                .predictor
                .as_deref()
                .map(|p| Weights::parse("predictor", p))
                .transpose()?,
        };
        for scenario in &spec.scenarios {
            let key: Cell = (checkpoint.method, checkpoint.task, scenario.clone());
            if cells.contains_key(&key) {
                continue;
            }
            let name = format!("task{}-{:?}-{scenario}", checkpoint.task, checkpoint.method);
            println!("# {name}");
            let plan = EvalPlan {
                base: base.clone(),
                variant: variant.clone(),
                task: checkpoint.task,
                scenario: parse_scenario(scenario),
                episodes: spec.episodes,
                seed: spec.seed,
                time_limit: time_limit(args.time_limit, checkpoint.task)?,
                recordings: args.recordings.as_ref().map(|d| d.join(&name)),
            };
            let report = evaluate(&plan, interrupted, |e| println!("{e}"))?;
            println!("{report}");
            cells.insert(key, report);
        }
    }
    println!("\n{}", render(&spec.scenarios, &cells));
    if let Some(path) = &args.json {
        let listed: Vec<serde_json::Value> = cells
            .iter()
            .map(|((method, _, _), report)| serde_json::json!({ "method": method, "report": report }))
            .collect();
        write_json(path, &listed)?;
    }
    Ok(())
}

fn parse_policy(value: &str) -> Result<Option<Weights>, EvalError> {
    match value {
        "external" => Ok(None),
        _ => Weights::parse("policy", value).map(Some),
    }
}

fn parse_scenario(name: &str) -> Scenario {
    if name == scenario_name(Scenario::Unseen) {
        Scenario::Unseen
    } else {
        Scenario::Seen
    }
}

fn time_limit(seconds: Option<f64>, task: u32) -> Result<Duration, EvalError> {
    match seconds {
        None => Ok(default_time_limit(task)),
        Some(s) => Duration::try_from_secs_f64(s)
            .ok()
            .filter(|d| !d.is_zero())
            .ok_or_else(|| EvalError::Flag {
                flag: "--time-limit",
                message: format!("{s}: must be a positive number of seconds"),
            }),
    }
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), EvalError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| EvalError::Io {
        path: path.to_owned(),
        source: e.into(),
    })?;
    std::fs::write(path, text + "\n").map_err(EvalError::io(path))
}
