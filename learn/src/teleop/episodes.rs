//! Episodes a person starts and stops (button 2, Enter): the recorder is told where each one
//! begins and ends over `recorder/control`, and each file it finishes becomes a demo episode in
//! the output directory: its static head and tail trimmed, the demo's description in its
//! summary, a fault marked so training skips it. Nothing is deleted: a discarded episode moves
//! to `discarded/`, a raw recording stays in the staging directory until its demo is written.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;
use flowrt_episode::Recording;
use flowrt_runtime::bus::{Bus, Publisher};
use flowrt_runtime::msg::{RecorderAction, RecorderCommand, topic};
use flowrt_runtime::time::now_ns;
use rt_config::{Config, Teleop};

use super::trim;
use crate::{Embodiment, EpisodeMeta};

/// How long the recorder may take to close an episode's file.
const CLOSE_TIMEOUT: Duration = Duration::from_secs(60);

/// The episode being recorded.
#[derive(Debug, Clone)]
struct Open {
    number: u64,
    started: Instant,
    fault: Option<String>,
}

/// A demo episode written.
#[derive(Debug, Clone, PartialEq)]
pub struct Saved {
    pub number: u64,
    pub path: PathBuf,
    /// Recorded, and kept after trimming, s.
    pub recorded_s: f64,
    pub kept_s: f64,
    pub fault: Option<String>,
}

/// Starts, stops, writes and discards episodes.
pub struct Episodes {
    control: Publisher<RecorderCommand>,
    seq: u64,
    /// The recorder's directory: raw recordings until their demo is written.
    staging: PathBuf,
    out: PathBuf,
    /// File names start with this (`task1-robot-teleop-20261223-140102`).
    prefix: String,
    describe: EpisodeMeta,
    trim: Teleop,
    /// What an episode records, for the status line.
    records: String,
    open: Option<Open>,
    last_number: u64,
    writing: Vec<JoinHandle<anyhow::Result<Saved>>>,
    saved: Vec<Saved>,
}

impl Episodes {
    /// Episodes described by `describe` (its path is ignored), written to `out` with names
    /// starting `prefix`, recorded by the recorder of `cfg` (writing into its directory, the
    /// staging one) and trimmed as `cfg.teleop` says.
    pub fn new(
        bus: &Bus,
        cfg: &Config,
        out: &Path,
        prefix: String,
        describe: EpisodeMeta,
    ) -> anyhow::Result<Self> {
        let views_hz = f64::from(cfg.cameras.agent.fps) / f64::from(cfg.recorder.frame_every);
        let records = match describe.embodiment {
            Embodiment::Robot => format!("views at {views_hz:.0} Hz, robot state, chunks"),
            Embodiment::Human => format!("views at {views_hz:.0} Hz"),
        };
        std::fs::create_dir_all(out)
            .with_context(|| format!("cannot create the output directory {}", out.display()))?;
        Ok(Self {
            control: bus.publisher(topic::RECORDER_CONTROL).create()?,
            seq: 0,
            staging: PathBuf::from(&cfg.recorder.directory),
            out: out.to_owned(),
            prefix,
            describe,
            trim: cfg.teleop.clone(),
            records,
            open: None,
            last_number: 0,
            writing: Vec::new(),
            saved: Vec::new(),
        })
    }

    fn command(&mut self, action: RecorderAction, number: u64) -> anyhow::Result<()> {
        self.seq += 1;
        self.control
            .send(RecorderCommand::new(action, self.seq, number, now_ns()))?;
        Ok(())
    }

    /// Whether an episode is being recorded.
    pub fn recording(&self) -> bool {
        self.open.is_some()
    }

    /// Starts the next episode (stopping one that is open).
    pub fn start(&mut self) -> anyhow::Result<u64> {
        self.stop()?;
        let number = self.last_number + 1;
        self.command(RecorderAction::Start, number)?;
        self.last_number = number;
        self.open = Some(Open {
            number,
            started: Instant::now(),
            fault: None,
        });
        Ok(number)
    }

    /// Stops the open episode and writes its demo on a thread of its own (the recorder first
    /// has to close the file, and the arm must not wait for that).
    pub fn stop(&mut self) -> anyhow::Result<()> {
        let Some(open) = self.open.take() else {
            return Ok(());
        };
        self.command(RecorderAction::Stop, open.number)?;
        let raw = self.staging.join(RecorderCommand::file_name(open.number));
        let out = self
            .out
            .join(format!("{}-{:03}.mcap", self.prefix, open.number));
        let mut meta = self.describe.clone();
        meta.path = out.clone();
        meta.success = open.fault.is_none();
        meta.fault = open.fault;
        let trim = self.trim.clone();
        let number = open.number;
        self.writing.push(std::thread::spawn(move || {
            write_demo(&raw, &out, number, &meta, &trim)
        }));
        Ok(())
    }

    /// Starts an episode, or stops the open one.
    pub fn toggle(&mut self) -> anyhow::Result<()> {
        if self.recording() {
            self.stop()
        } else {
            self.start().map(drop)
        }
    }

    /// Marks the open episode as ended in `fault` (the first fault counts).
    pub fn fault(&mut self, fault: &str) {
        if let Some(open) = &mut self.open
            && open.fault.is_none()
        {
            open.fault = Some(fault.to_owned());
        }
    }

    /// Moves the newest written demo to `discarded/` in the output directory; None when there
    /// is none (an episode still being written is waited for).
    pub fn discard_last(&mut self) -> anyhow::Result<Option<PathBuf>> {
        self.wait_written();
        let Some(last) = self.saved.pop() else {
            return Ok(None);
        };
        let dir = self.out.join("discarded");
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let to = dir.join(last.path.file_name().unwrap_or_default());
        std::fs::rename(&last.path, &to)
            .with_context(|| format!("cannot move {} to {}", last.path.display(), to.display()))?;
        Ok(Some(to))
    }

    /// Demos finished since the last call, or why one could not be written.
    pub fn written(&mut self) -> Vec<anyhow::Result<Saved>> {
        let (done, running): (Vec<_>, Vec<_>) =
            self.writing.drain(..).partition(JoinHandle::is_finished);
        self.writing = running;
        let results: Vec<anyhow::Result<Saved>> = done.into_iter().map(joined).collect();
        for saved in results.iter().flatten() {
            self.saved.push(saved.clone());
        }
        results
    }

    fn wait_written(&mut self) {
        for handle in std::mem::take(&mut self.writing) {
            match joined(handle) {
                Ok(saved) => self.saved.push(saved),
                Err(e) => eprintln!("flowrt: {e:#}"),
            }
        }
    }

    /// Stops the open episode and waits for every demo to be written.
    pub fn finish(mut self) -> anyhow::Result<Vec<Saved>> {
        self.stop()?;
        let mut failures = Vec::new();
        for handle in std::mem::take(&mut self.writing) {
            match joined(handle) {
                Ok(saved) => self.saved.push(saved),
                Err(e) => failures.push(format!("{e:#}")),
            }
        }
        if !failures.is_empty() {
            anyhow::bail!("{}", failures.join("; "));
        }
        Ok(self.saved)
    }

    /// What the status line says of the episodes.
    pub fn status(&self) -> String {
        match &self.open {
            Some(open) => format!(
                "episode {} RECORDING {:.1} s ({}){}",
                open.number,
                open.started.elapsed().as_secs_f64(),
                self.records,
                open.fault
                    .as_ref()
                    .map_or(String::new(), |f| format!(" (fault: {f})"))
            ),
            None => format!(
                "{} saved{}, not recording",
                self.saved.len(),
                if self.writing.is_empty() {
                    ""
                } else {
                    ", writing"
                }
            ),
        }
    }
}

fn joined(handle: JoinHandle<anyhow::Result<Saved>>) -> anyhow::Result<Saved> {
    handle
        .join()
        .unwrap_or_else(|_| Err(anyhow::anyhow!("writing a demo panicked")))
}

/// Waits for the recorder to close `raw`, then writes the demo `out`: trimmed, described by
/// `meta`. The raw file goes only once the demo is complete.
fn write_demo(
    raw: &Path,
    out: &Path,
    number: u64,
    meta: &EpisodeMeta,
    trim_cfg: &Teleop,
) -> anyhow::Result<Saved> {
    let since = Instant::now();
    let rec = loop {
        if let Ok(rec) = Recording::open(raw)
            && rec.info().is_ok_and(|i| i.complete)
        {
            break rec;
        }
        if since.elapsed() > CLOSE_TIMEOUT {
            anyhow::bail!(
                "episode {number}: the recorder did not close {} within {} s (is flowrt-recorder running? its log says why); the raw recording, if any, stays there",
                raw.display(),
                CLOSE_TIMEOUT.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let info = rec.info()?;
    let (first, last) = info.span_unix_ns;
    let robot = meta.embodiment == Embodiment::Robot;
    let window = trim::window(&rec, trim_cfg, robot)?;
    let mut extra: BTreeMap<String, String> = meta.to_summary();
    let recorded_s = last.saturating_sub(first) as f64 * 1e-9;
    extra.insert("recorded_s".into(), format!("{recorded_s:.3}"));
    let kept_s = match window {
        Some((from, to)) => {
            extra.insert("trimmed_to_unix_ns".into(), format!("{from}..{to}"));
            rec.trimmed(out, (from, to), &extra)?;
            to.min(last).saturating_sub(from.max(first)) as f64 * 1e-9
        }
        None => {
            extra.insert("trimmed".into(), "nothing moved".into());
            rec.with_summary(out, &extra)?;
            recorded_s
        }
    };
    drop(rec);
    std::fs::remove_file(raw).with_context(|| format!("cannot remove {}", raw.display()))?;
    Ok(Saved {
        number,
        path: out.to_owned(),
        recorded_s,
        kept_s,
        fault: meta.fault.clone(),
    })
}
