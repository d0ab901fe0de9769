//! `flowrt label`: `flowrt label EPISODES...` serves the labelling page on 127.0.0.1;
//! `flowrt label measure EPISODES...` scores the segmenter and tracker where the truth is known
//! ([`super::measure`]).
//!
//! The page is the command's main use, so it takes no subcommand name; `measure` is a
//! subcommand that the episode list cannot be confused with (clap's
//! `args_conflicts_with_subcommands`: a file called `measure` is given as `./measure`).

use std::net::{Ipv4Addr, SocketAddr};
use std::path::PathBuf;

use super::plugin::{Plugin, Timeouts};
use super::queue::Queue;
use super::segment::ClickSegmenter;
use super::server::Server;
use super::session::{Labelling, Named};
use super::track::FlowTracker;
use super::{Segmenter, Tracker};

/// Label the task objects of demo episodes in the browser: a few clicks on a frame, propagated
/// through the episode and saved as NAME.masks/ beside it, where `flowrt train predictor` reads
/// them (docs/demos.md).
#[derive(Debug, Clone, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct LabelArgs {
    #[command(subcommand)]
    pub mode: Option<LabelMode>,
    #[command(flatten)]
    pub serve: ServeArgs,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum LabelMode {
    /// Score the segmenter and tracker on synthetic episodes (`flowrt demos`), whose recorded
    /// label images are the truth: simulated clicks, IoU per frame, time per call (JSON).
    Measure(MeasureArgs),
}

/// `flowrt label EPISODES...`.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// The episodes (.mcap files, or directories of them), labelled in this order.
    #[arg(required = true, value_name = "EPISODES")]
    pub episodes: Vec<PathBuf>,
    /// Port on 127.0.0.1 (the page is served nowhere else); 0 takes any free one.
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    #[command(flatten)]
    pub labellers: LabellerArgs,
    /// Open the page in the desktop's browser (xdg-open).
    #[arg(long)]
    pub open: bool,
}

/// `flowrt label measure EPISODES...`.
#[derive(Debug, Clone, clap::Args)]
pub struct MeasureArgs {
    /// Synthetic episodes (.mcap files, or directories of them).
    #[arg(required = true, value_name = "EPISODES")]
    pub episodes: Vec<PathBuf>,
    #[command(flatten)]
    pub labellers: LabellerArgs,
}

/// Which segmenter and tracker to use.
#[derive(Debug, Clone, clap::Args)]
pub struct LabellerArgs {
    /// Segment clicks with this program and its arguments (split at spaces) instead of the
    /// built-in graph cut; it speaks the protocol of `flowrt_learn::label::plugin`.
    #[arg(long, value_name = "CMD")]
    pub segmenter_cmd: Option<String>,
    /// Propagate masks with this program instead of the built-in optical-flow tracker; the same
    /// command as --segmenter-cmd runs one process for both.
    #[arg(long, value_name = "CMD")]
    pub tracker_cmd: Option<String>,
}

/// Runs `flowrt label`: serves until the process is stopped (a bad episode or a port in use is
/// an error before anything is served), or prints the measurement.
pub fn main(args: &LabelArgs) -> anyhow::Result<()> {
    match &args.mode {
        Some(LabelMode::Measure(m)) => {
            let (mut segmenter, mut tracker) = labellers(&m.labellers)?;
            let report = super::measure::measure(
                &m.episodes,
                segmenter.inner.as_mut(),
                tracker.inner.as_mut(),
            )?;
            println!("{}", serde_json::to_string_pretty(&report)?);
            Ok(())
        }
        None => serve(&args.serve),
    }
}

fn serve(args: &ServeArgs) -> anyhow::Result<()> {
    if let Some(missing) = args.episodes.iter().find(|p| !p.exists()) {
        anyhow::bail!("{}: no such episode file or directory", missing.display());
    }
    let paths = crate::dataset::episode_paths(&args.episodes)?;
    let queue = Queue::open(&paths)?;
    let frames: usize = queue.entries().iter().map(|e| e.frames).sum();
    let (segmenter, tracker) = labellers(&args.labellers)?;
    let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, args.port));
    let server = Server::bind(addr, Labelling::new(queue, segmenter, tracker))?;
    let url = server.url();
    println!(
        "flowrt label: {} episodes, {frames} frames; open {url} (Ctrl-C to stop)",
        paths.len()
    );
    if args.open
        && let Err(e) = std::process::Command::new("xdg-open").arg(&url).spawn()
    {
        eprintln!("flowrt label: cannot open a browser ({e}); open {url} yourself");
    }
    server.run();
    Ok(())
}

type Labellers = (Named<dyn Segmenter + Send>, Named<dyn Tracker + Send>);

/// The built-in segmenter and tracker, or the plugin programs given instead (one process where
/// both commands are the same).
fn labellers(args: &LabellerArgs) -> anyhow::Result<Labellers> {
    let spawn = |cmd: &str| {
        let words: Vec<String> = cmd.split_whitespace().map(str::to_owned).collect();
        Plugin::spawn(&words, Timeouts::default())
            .map(Plugin::split)
            .map_err(|e| anyhow::anyhow!("plugin `{cmd}`: {e}"))
    };
    let (s, t) = (args.segmenter_cmd.as_deref(), args.tracker_cmd.as_deref());
    let (segmenter, tracker): (Box<dyn Segmenter + Send>, Box<dyn Tracker + Send>) = match (s, t) {
        (Some(s), Some(t)) if s == t => {
            let (segmenter, tracker) = spawn(s)?;
            (Box::new(segmenter), Box::new(tracker))
        }
        _ => (
            match s {
                Some(s) => Box::new(spawn(s)?.0),
                None => Box::new(ClickSegmenter::default()),
            },
            match t {
                Some(t) => Box::new(spawn(t)?.1),
                None => Box::new(FlowTracker::default()),
            },
        ),
    };
    let name = |cmd: Option<&str>, builtin: &str| {
        cmd.map_or_else(|| builtin.to_owned(), |c| format!("plugin `{c}`"))
    };
    Ok((
        Named {
            name: name(s, "ClickSegmenter (built-in graph cut)"),
            inner: segmenter,
        },
        Named {
            name: name(t, "FlowTracker (built-in optical flow)"),
            inner: tracker,
        },
    ))
}
