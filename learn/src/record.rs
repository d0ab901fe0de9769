//! `flowrt record --embodiment human`: the cameras and the recorder only, for a person
//! demonstrating with their own hand (or a litter picker) in the cameras' view. Episodes start
//! and stop on button 2 or Enter like teleoperated ones and are written in the same demo format,
//! without robot actions, so `flowrt train predictor` takes them beside robot demos.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use flowrt_runtime::bus::Bus;
use flowrt_runtime::lifecycle::Stop;
use flowrt_up::default_log_dir;
use flowrt_world::Task;
use rt_config::{Config, Episodes as RecorderEpisodes};

use crate::teleop::episodes::{Episodes, Saved};
use crate::teleop::input::{Command, Event};
use crate::teleop::{print_written, start_services, utc_stamp};
use crate::{Embodiment, EpisodeMeta, Labels, instruction};

/// What `flowrt record` was asked for.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// `human`: the cameras only (robot demos are recorded with `flowrt teleop`).
    #[arg(long)]
    pub embodiment: Embodiment,
    /// The paper's task number (1-5).
    #[arg(long)]
    pub task: u32,
    /// Directory the demo episodes go to (created).
    #[arg(long)]
    pub out: PathBuf,
    /// The deployment whose cameras record (default: the embedded one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// What starts and stops episodes: `keyboard` (Enter; x discards, q quits), or a
    /// SpaceMouse (`auto`, `spacenav`, an event device: button 2).
    #[arg(long, default_value = "keyboard")]
    pub device: String,
    /// The instruction recorded with each episode (default: the paper's for the task).
    #[arg(long)]
    pub instruction: Option<String>,
    /// Start the first episode at once instead of waiting for Enter.
    #[arg(long)]
    pub start: bool,
    /// Stop after this many seconds.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Where the services' logs go (default: $XDG_STATE_HOME/flowrt/up/<UTC time>).
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
}

/// Records human demonstrations until the time is up, `q`, or Ctrl-C.
pub fn run(args: &RecordArgs) -> anyhow::Result<Vec<Saved>> {
    if args.embodiment == Embodiment::Robot {
        anyhow::bail!(
            "robot demos need a teleoperator: record them with `flowrt teleop --task {} --out {}`",
            args.task,
            args.out.display()
        );
    }
    let task = Task::try_from(args.task)?;
    let base = Config::load(args.config.as_deref())?;
    let input = crate::teleop::open_device(&args.device, &base.teleop)
        .with_context(|| format!("cannot open {:?} to start and stop episodes", args.device))?;
    let stamp = utc_stamp();
    let staging = args.out.join(format!(".recording-{stamp}"));
    let mut cfg = base.clone();
    cfg.world.task = u32::from(task.number());
    cfg.recorder.enabled = true;
    cfg.recorder.episodes = RecorderEpisodes::Commanded;
    cfg.recorder.directory = staging.display().to_string();
    cfg.predictor.instruction = args.instruction.clone().unwrap_or_else(|| instruction(task).to_owned());
    let log_dir = args.log_dir.clone().unwrap_or_else(default_log_dir);
    let run_dir = tempfile::Builder::new().prefix("flowrt-record-").tempdir()?;
    let services = start_services(&cfg, run_dir.path(), &log_dir, |name| {
        matches!(name, "camera" | "recorder")
    })?;
    let bus = Bus::builder()
        .namespace(&cfg.bus.namespace)
        .name("flowrt-record")
        .create()?;
    let describe = EpisodeMeta {
        path: PathBuf::new(),
        task: args.task,
        scenario: "recorded".into(),
        seed: 0,
        embodiment: Embodiment::Human,
        behavior: "human".into(),
        instruction: cfg.predictor.instruction.clone(),
        success: true,
        action_dt_ms: cfg.cadence.action_dt_ms,
        h_e: cfg.cadence.h_e,
        labels: Labels::Planned,
        convention: (cfg.robot.action_frame, cfg.robot.rotation),
        fault: None,
    };
    let prefix = format!("task{}-human-{stamp}", args.task);
    let mut episodes = Episodes::new(&bus, &cfg, &args.out, prefix, describe)?;
    eprintln!(
        "flowrt record: {} starts and stops episodes; services log to {}",
        input.name(),
        log_dir.display()
    );
    let stop = Stop::install()?;
    let started = Instant::now();
    if args.start {
        episodes.start()?;
    }
    let mut last_status = Instant::now();
    'session: loop {
        if stop.requested() || args.seconds.is_some_and(|s| started.elapsed().as_secs_f64() >= s) {
            break;
        }
        if services.ended() {
            anyhow::bail!("the services stopped (a service failed; its log says why)");
        }
        while let Ok(Some(event)) = input.try_recv() {
            match event {
                Event::Button { index: 1, pressed: true } => episodes.toggle()?,
                Event::Command(Command::Discard) => {
                    if let Some(to) = episodes.discard_last()? {
                        eprintln!("\nflowrt record: discarded, moved to {}", to.display());
                    }
                }
                Event::Command(Command::Quit) => break 'session,
                // The device only starts and stops episodes: with a time limit the recording
                // goes on without it.
                Event::Lost(why) if args.seconds.is_some() => {
                    eprintln!("\nflowrt record: {why}; recording on until --seconds");
                }
                Event::Lost(why) => {
                    eprintln!("\nflowrt record: {why}; stopping");
                    break 'session;
                }
                _ => {}
            }
        }
        print_written("record", &mut episodes);
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            eprintln!("[{:6.1} s] {}", started.elapsed().as_secs_f64(), episodes.status());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let saved = episodes.finish();
    services.stop()?;
    let _ = std::fs::remove_dir(&staging);
    saved
}
