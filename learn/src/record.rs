//! `flowrt record --embodiment human`: the cameras and the recorder only, for a person
//! demonstrating with their own hand (or a litter picker) in the cameras' view. Episodes start
//! and stop on button 2 or Enter like teleoperated ones and are written in the same demo format,
//! without robot actions, so `flowrt train predictor` takes them beside robot demos.

use std::time::{Duration, Instant};

use anyhow::Context;
use flowrt_runtime::lifecycle::Stop;

use crate::Embodiment;
use crate::teleop::episodes::Saved;
use crate::teleop::front::{DemoArgs, Front};
use crate::teleop::input::{Command, Event, Input};
use crate::teleop::print_written;

/// What `flowrt record` was asked for.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// `human`: the cameras only (robot demos are recorded with `flowrt teleop`).
    #[arg(long)]
    pub embodiment: Embodiment,
    #[command(flatten)]
    pub demo: DemoArgs,
    /// What starts and stops episodes: `keyboard` (Enter; x discards, q quits), or a
    /// SpaceMouse (`auto`, `spacenav`, an event device: button 2).
    #[arg(long, default_value = "keyboard")]
    pub device: String,
    /// Start the first episode at once instead of waiting for Enter.
    #[arg(long)]
    pub start: bool,
}

/// Records human demonstrations until the time is up, `q`, or Ctrl-C.
pub fn run(args: &RecordArgs) -> anyhow::Result<Vec<Saved>> {
    let demo = &args.demo;
    if args.embodiment == Embodiment::Robot {
        anyhow::bail!(
            "robot demos need a teleoperator: record them with `flowrt teleop --task {} --out {}`",
            demo.task,
            demo.out.display()
        );
    }
    let base = demo.base()?;
    let input = crate::teleop::open_device(&args.device, &base.teleop)
        .with_context(|| format!("cannot open {:?} to start and stop episodes", args.device))?;
    let mut front = Front::start("record", &base, demo, Embodiment::Human, |name| {
        matches!(name, "camera" | "recorder")
    })?;
    eprintln!("flowrt record: {} starts and stops episodes", input.name());
    let outcome = record(&mut front, &input, args);
    // Whatever ended the loop, the open episode is written and the services stopped.
    let saved = front.finish();
    outcome?;
    saved
}

/// Takes the device's commands until the time is up, `q`, or Ctrl-C.
fn record(front: &mut Front, input: &Input, args: &RecordArgs) -> anyhow::Result<()> {
    let stop = Stop::install()?;
    let started = Instant::now();
    let limit = args.demo.time_limit();
    if args.start {
        front.episodes.start()?;
    }
    let mut last_status = Instant::now();
    while !stop.requested() && limit.is_none_or(|l| started.elapsed() < l) {
        if front.services_ended() {
            anyhow::bail!("the services stopped (a service failed; its log says why)");
        }
        while let Ok(Some(event)) = input.try_recv() {
            match event {
                Event::Button {
                    index: 1,
                    pressed: true,
                } => front.episodes.toggle()?,
                Event::Command(Command::Discard) => {
                    if let Some(to) = front.episodes.discard_last()? {
                        eprintln!("\nflowrt record: discarded, moved to {}", to.display());
                    }
                }
                Event::Command(Command::Quit) => return Ok(()),
                // The device only starts and stops episodes: with a time limit the recording
                // goes on without it.
                Event::Lost(why) if limit.is_some() => {
                    eprintln!("\nflowrt record: {why}; recording on until --seconds");
                }
                Event::Lost(why) => {
                    eprintln!("\nflowrt record: {why}; stopping");
                    return Ok(());
                }
                _ => {}
            }
        }
        print_written("record", &mut front.episodes);
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            eprintln!(
                "[{:6.1} s] {}",
                started.elapsed().as_secs_f64(),
                front.episodes.status()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}
