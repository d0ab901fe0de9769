//! One evaluation run: episode after episode, each on a fresh deployment with its own world seed.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::topic;
use rt_config::{Config, Scenario};

use super::deployment::{Deployment, Variant};
use super::episode::Episodes;
use super::error::EvalError;
use super::report::{EpisodeResult, EvalReport, Totals};

/// Seeds of evaluation episodes start here by default, clear of the demos' (which start at 0).
pub const DEFAULT_SEED: u64 = 1000;

/// The time limit of `task`'s episodes: about four times the paper's average robot demo
/// (6.61 s) for a push, more where the box must go around the obstacle or the towel wipes.
pub fn default_time_limit(task: u32) -> Duration {
    Duration::from_secs(match task {
        1 | 3 => 30,
        _ => 45,
    })
}

/// What to evaluate and how often.
#[derive(Debug, Clone)]
pub struct EvalPlan {
    /// The deployment the evaluation derives its own from (the embedded default, or --config).
    pub base: Config,
    pub variant: Variant,
    pub task: u32,
    pub scenario: Scenario,
    pub episodes: usize,
    /// Episode k's world is drawn from `seed + k`.
    pub seed: u64,
    pub time_limit: Duration,
    /// Keep every episode's configuration and recording here (otherwise a temporary directory).
    pub recordings: Option<PathBuf>,
}

/// Runs `plan`, calling `progress` after each episode.
pub fn evaluate(
    plan: &EvalPlan,
    interrupted: &AtomicBool,
    mut progress: impl FnMut(&EpisodeResult),
) -> Result<EvalReport, EvalError> {
    let deployment = Deployment::new(&plan.base, &plan.variant, plan.task, plan.scenario)?;
    let temporary;
    let dir: &Path = match &plan.recordings {
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(EvalError::io(dir))?;
            dir
        }
        None => {
            temporary = tempfile::Builder::new()
                .prefix("flowrt-eval-")
                .tempdir()
                .map_err(EvalError::io(&std::env::temp_dir()))?;
            temporary.path()
        }
    };
    let bus = Bus::builder()
        .namespace(&deployment.config.bus.namespace)
        .name("flowrt-eval")
        .create()?;
    let world = bus.subscriber(topic::SIM_WORLD).create()?;
    let episodes = Episodes {
        deployment: &deployment,
        world: &world,
        time_limit: plan.time_limit,
        dir,
        keep: plan.recordings.is_some(),
        interrupted,
    };
    let mut results = Vec::with_capacity(plan.episodes);
    for index in 0..plan.episodes {
        let result = episodes.run(index, plan.seed + index as u64)?;
        progress(&result);
        results.push(result);
    }
    Ok(EvalReport {
        task: plan.task,
        scenario: scenario_name(plan.scenario).to_owned(),
        policy: plan.variant.policy_name(),
        predictor: plan.variant.predictor.clone().map(Into::into),
        time_limit_s: plan.time_limit.as_secs_f64(),
        totals: Totals::of(&results),
        episodes: results,
    })
}

/// The scenario as configuration and reports spell it.
pub fn scenario_name(scenario: Scenario) -> &'static str {
    match scenario {
        Scenario::Seen => "seen",
        Scenario::Unseen => "unseen",
    }
}
