//! What `flowrt teleop` and `flowrt record` share: the arguments of a demonstration session,
//! the deployment it runs (the services a person's demos need, the recorder taking episodes on
//! command), and its episodes.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use flowrt_runtime::bus::Bus;
use flowrt_up::{Background, Plan, SupervisorOptions, default_log_dir, own_dir};
use flowrt_world::Task;
use rt_config::{Config, Episodes as RecorderEpisodes};
use tempfile::TempDir;

use super::episodes::{Episodes, Saved};
use super::utc_stamp;
use crate::{Embodiment, EpisodeMeta, Labels, instruction};

/// How long the services may take to come up on a loaded 2-core machine.
const START_TIMEOUT: Duration = Duration::from_secs(240);

/// The arguments every demonstration session takes.
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// The paper's task number (1-5): recorded with each episode, with its instruction.
    #[arg(long)]
    pub task: u32,
    /// Directory the demo episodes go to (created).
    #[arg(long)]
    pub out: PathBuf,
    /// The deployment (default: the embedded one, a simulated UR5e and synthetic cameras).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The instruction recorded with each episode (default: the paper's for the task).
    #[arg(long)]
    pub instruction: Option<String>,
    /// Stop after this many seconds (default: until `q` or Ctrl-C).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Where the services' logs go (default: $XDG_STATE_HOME/flowrt/up/<UTC time>).
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
}

impl DemoArgs {
    /// The deployment file's configuration, or the embedded one.
    pub fn base(&self) -> anyhow::Result<Config> {
        Ok(Config::load(self.config.as_deref())?)
    }

    pub fn time_limit(&self) -> Option<Duration> {
        self.seconds.map(Duration::from_secs_f64)
    }
}

/// A running session: its configuration, services, bus node and episodes.
pub struct Front {
    pub cfg: Config,
    pub bus: Bus,
    pub episodes: Episodes,
    services: Background,
    /// The recorder's directory: raw recordings until their demos are written.
    staging: PathBuf,
    _run_dir: TempDir,
}

impl Front {
    /// Starts the services of `base` that `keep` names for `embodiment`'s demos of `args.task`,
    /// and says so under `name` (`teleop`, `record`).
    pub fn start(
        name: &str,
        base: &Config,
        args: &DemoArgs,
        embodiment: Embodiment,
        keep: impl Fn(&str) -> bool,
    ) -> anyhow::Result<Self> {
        let task = Task::try_from(args.task)?;
        let stamp = utc_stamp();
        let staging = args.out.join(format!(".recording-{stamp}"));
        let cfg = session_config(
            base,
            task,
            args.instruction.as_deref(),
            &staging,
            embodiment,
        )?;
        let log_dir = args.log_dir.clone().unwrap_or_else(default_log_dir);
        let run_dir = tempfile::Builder::new()
            .prefix(&format!("flowrt-{name}-"))
            .tempdir()?;
        let services = start_services(&cfg, run_dir.path(), &log_dir, keep)?;
        eprintln!("flowrt {name}: services log to {}", log_dir.display());
        let bus = Bus::builder()
            .namespace(&cfg.bus.namespace)
            .name(&format!("flowrt-{name}"))
            .create()?;
        let prefix = match embodiment {
            Embodiment::Robot => format!("task{}-robot-teleop-{stamp}", args.task),
            Embodiment::Human => format!("task{}-human-{stamp}", args.task),
        };
        let describe = describe(&cfg, args.task, embodiment);
        let episodes = Episodes::new(&bus, &cfg, &args.out, prefix, describe)?;
        Ok(Self {
            cfg,
            bus,
            episodes,
            services,
            staging,
            _run_dir: run_dir,
        })
    }

    /// Whether the services stopped on their own (a service failed to start).
    pub fn services_ended(&self) -> bool {
        self.services.ended()
    }

    /// Writes the open episode and every demo still being written, then stops the services
    /// (the servo first), whatever failed on the way.
    pub fn finish(self) -> anyhow::Result<Vec<Saved>> {
        let saved = self.episodes.finish();
        let stopped = self.services.stop();
        let _ = std::fs::remove_dir(&self.staging);
        let saved = saved?;
        stopped?;
        Ok(saved)
    }
}

/// `base` as a demonstration session runs it: the task and instruction of the demos, episodes on
/// command into `staging`, and for the robot chunks at the teleop cadence.
fn session_config(
    base: &Config,
    task: Task,
    instruction_text: Option<&str>,
    staging: &Path,
    embodiment: Embodiment,
) -> anyhow::Result<Config> {
    let mut cfg = base.clone();
    if embodiment == Embodiment::Robot {
        cfg.cadence.h_e = cfg.teleop.h_e;
    }
    cfg.world.task = u32::from(task.number());
    cfg.recorder.enabled = true;
    cfg.recorder.episodes = RecorderEpisodes::Commanded;
    cfg.recorder.directory = staging.display().to_string();
    cfg.predictor.instruction = instruction_text.unwrap_or(instruction(task)).to_owned();
    // Read back as the services will: a contradiction shows here.
    Config::from_toml_str(&cfg.to_toml(), "the session's configuration")
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// What every demo of the session is.
fn describe(cfg: &Config, task: u32, embodiment: Embodiment) -> EpisodeMeta {
    let (scenario, behavior, labels) = match embodiment {
        Embodiment::Robot => ("teleop", "teleop", Labels::Executed),
        Embodiment::Human => ("recorded", "human", Labels::Planned),
    };
    EpisodeMeta {
        path: PathBuf::new(),
        task,
        scenario: scenario.into(),
        seed: 0,
        embodiment,
        behavior: behavior.into(),
        instruction: cfg.predictor.instruction.clone(),
        success: true,
        action_dt_ms: cfg.cadence.action_dt_ms,
        h_e: cfg.cadence.h_e,
        labels,
        convention: (cfg.robot.action_frame, cfg.robot.rotation),
        fault: None,
    }
}

/// The services of `cfg` that `keep` names, started and ready, logging into `log_dir`.
fn start_services(
    cfg: &Config,
    run_dir: &Path,
    log_dir: &Path,
    keep: impl Fn(&str) -> bool,
) -> anyhow::Result<Background> {
    let mut plan = Plan::for_config(cfg);
    plan.services.retain(|s| keep(s.name));
    flowrt_up::service_binaries(cfg, &plan)?;
    let config = run_dir.join("flowrt.toml");
    std::fs::write(&config, cfg.to_toml())?;
    std::fs::create_dir_all(log_dir)
        .with_context(|| format!("cannot create the log directory {}", log_dir.display()))?;
    let options = SupervisorOptions {
        config,
        bin_dir: own_dir()?,
        run_dir: run_dir.to_owned(),
        duration: None,
        logs: Some(log_dir.to_owned()),
        status_line: false,
    };
    let services = Background::start(&plan, options)?;
    let since = Instant::now();
    while !services.ready() {
        if services.ended() {
            return Err(services.failure("during start-up"));
        }
        if since.elapsed() > START_TIMEOUT {
            anyhow::bail!(
                "the services did not come up within {} s",
                START_TIMEOUT.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(services)
}
