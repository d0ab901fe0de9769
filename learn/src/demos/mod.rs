//! `flowrt demos`: demonstrations recorded in the synthetic world, one MCAP episode per file in
//! the recorder's format with the demo's description in its summary ([`crate::meta`]).
//!
//! Robot demos ([`episode`]) drive the real servo through flowrt-ursim with a scripted expert
//! ([`expert`]), so their actions are real delta-pose actions and their frames, proprioception
//! and masks are what deployment sees.

pub mod episode;
pub mod expert;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use flowrt_world::Task;
use rt_config::Config;

use crate::Embodiment;
use crate::human::{self, HumanDemos};

/// What `flowrt demos` was asked for.
#[derive(Debug, Clone, clap::Args)]
pub struct DemosOptions {
    /// The paper's task number (the robot expert pushes: 1 to 4).
    #[arg(long)]
    pub task: u32,
    /// Episodes to record.
    #[arg(long = "episodes", alias = "count", default_value_t = 1)]
    pub count: u32,
    /// robot (the scripted expert through the real servo) or human.
    #[arg(long, default_value = "robot")]
    pub embodiment: Embodiment,
    /// How the objects move: `push` (the default) or `recover` (gives up once 3.5-8 cm short,
    /// backs off, and pushes again) for the robot; grasp-carry, flick, slide, fast-push or
    /// `mixed` (the default: cycle) for a human.
    #[arg(long)]
    pub behavior: Option<String>,
    /// Directory the episodes go to (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the first episode; episode i uses `seed + i`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// seen (start on a marker) or unseen.
    #[arg(long, default_value = "seen", value_parser = parse_scenario)]
    pub scenario: rt_config::Scenario,
    /// Seconds of expert control per episode before it counts as failed.
    #[arg(long, default_value = "30", value_parser = parse_seconds)]
    pub time_limit: Duration,
    /// The deployment the services run with (the embedded default without one).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

fn parse_scenario(s: &str) -> Result<rt_config::Scenario, String> {
    match s {
        "seen" => Ok(rt_config::Scenario::Seen),
        "unseen" => Ok(rt_config::Scenario::Unseen),
        _ => Err(format!("{s:?}: must be \"seen\" or \"unseen\"")),
    }
}

fn parse_seconds(s: &str) -> Result<Duration, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && *v > 0.0)
        .map(Duration::from_secs_f64)
        .ok_or_else(|| format!("{s:?}: expected a positive number of seconds"))
}

/// How the robot expert moves the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotBehavior {
    /// Straight to the goal.
    Push,
    /// Gives up once, short of the goal, and pushes again.
    Recover,
}

impl RobotBehavior {
    fn parse(s: &str) -> anyhow::Result<Self> {
        match s {
            "push" => Ok(Self::Push),
            "recover" => Ok(Self::Recover),
            b => anyhow::bail!(
                "the robot expert pushes: --behavior {b} is not push or recover (a human behaviour needs --embodiment human)"
            ),
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Push => "push",
            Self::Recover => "recover",
        }
    }
}

/// What a run recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct DemosReport {
    pub episodes: Vec<episode::EpisodeResult>,
}

impl DemosReport {
    /// Episodes that succeeded.
    pub fn successes(&self) -> usize {
        self.episodes.iter().filter(|e| e.success).count()
    }
}

/// Records the demos of `options`, printing one line per episode.
pub fn run(options: &DemosOptions) -> anyhow::Result<DemosReport> {
    let task = Task::try_from(options.task)?;
    if task.goal_is_left().is_none() {
        anyhow::bail!(
            "demos move the black box: task {} is not one of tasks 1..=4",
            options.task
        );
    }
    let base = Config::load(options.config.as_deref())?;
    if options.embodiment == Embodiment::Robot {
        flowrt_up::service_binaries(&base, &flowrt_up::Plan::for_config(&base))?;
    }
    if options.embodiment == Embodiment::Human {
        let demos = HumanDemos {
            task,
            scenario: options.scenario,
            count: options.count,
            behavior: HumanDemos::parse_behavior(options.behavior.as_deref().unwrap_or("mixed"))?,
            seed: options.seed,
            out: options.out.clone(),
        };
        human::run(&base, &demos)?;
        return Ok(DemosReport {
            episodes: Vec::new(),
        });
    }
    let convention = (base.robot.action_frame, base.robot.rotation);
    if convention != expert::CONVENTION {
        anyhow::bail!(
            "the robot expert plans {:?} actions; --config sets robot.action_frame and robot.rotation to {convention:?}: record demos with the expert's convention (training re-expresses them in yours)",
            expert::CONVENTION
        );
    }
    let behavior = RobotBehavior::parse(options.behavior.as_deref().unwrap_or("push"))?;
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("cannot create --out {}", options.out.display()))?;
    let scenario = format!("{:?}", options.scenario).to_lowercase();
    let mut report = DemosReport {
        episodes: Vec::new(),
    };
    for i in 0..u64::from(options.count) {
        let seed = options.seed + i;
        let spec = episode::EpisodeSpec {
            task,
            scenario: options.scenario,
            seed,
            behavior,
            time_limit: options.time_limit,
            out: options.out.join(format!(
                "task{}-robot-{}-{scenario}-seed{seed:05}.mcap",
                options.task,
                behavior.as_str()
            )),
        };
        let result =
            episode::record(&base, &spec).with_context(|| format!("episode with seed {seed}"))?;
        println!(
            "{} success={} demo_s={:.2} chunks={}",
            result.path.display(),
            result.success,
            result.demo_s,
            result.chunks
        );
        report.episodes.push(result);
    }
    let n = report.episodes.len().max(1);
    let mean_s = report.episodes.iter().map(|e| e.demo_s).sum::<f64>() / n as f64;
    println!(
        "{}/{} episodes succeeded, {mean_s:.2} s on average",
        report.successes(),
        report.episodes.len()
    );
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::RobotBehavior;

    #[test]
    fn the_robot_behaviours_parse_and_a_human_one_is_refused_by_name() {
        for b in [RobotBehavior::Push, RobotBehavior::Recover] {
            assert_eq!(RobotBehavior::parse(b.as_str()).unwrap(), b);
        }
        let e = RobotBehavior::parse("flick").unwrap_err().to_string();
        assert!(
            e.contains("flick") && e.contains("--embodiment human"),
            "{e}"
        );
    }
}
