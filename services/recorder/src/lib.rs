//! flowrt-recorder: every topic into MCAP episodes ([`flowrt_episode`]'s format), one file per
//! episode.
//!
//! The recorder never holds a publisher up: it drains bounded subscriber queues, and what it
//! cannot keep up with the bus drops and counts (reported in the episode summary). A write error
//! (a full disk) stops recording, is reported, and leaves the rest of flowrt running.
//!
//! Samples become messages through a [`tap::Tap`], the bus and encoder half that flowrt-live
//! shares, so a live viewer gets the same bytes: JPEG and H.264 cameras are encoded on the
//! recorder's thread, between drains of the small topics, so a slow encoder loses frames on the
//! bus (counted), never robot states.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use flowrt_runtime::bus::{Bus, BusError, Subscriber};
use flowrt_runtime::lifecycle::Process;
use flowrt_runtime::msg::{RecorderAction, RecorderCommand, topic};
use rt_config::{Config, Episodes};

use flowrt_episode::encode::Messages;
use flowrt_episode::{EpisodeWriter, RecordError};

pub mod tap;

use tap::{Tap, TapError};

/// After a write error, the first wait before a new episode file is tried, and the longest.
const RETRY_FIRST: Duration = Duration::from_secs(1);
const RETRY_MAX: Duration = Duration::from_secs(30);

/// How long the loop sleeps between drains: well inside the shortest topic queue
/// (robot/state: 64 samples at 500 Hz = 128 ms).
const POLL: Duration = Duration::from_millis(5);

/// The recorder could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The bus.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The first episode file.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The subscriptions and encoders.
    #[error(transparent)]
    Tap(#[from] TapError),
    /// The directory.
    #[error("cannot create recorder.directory {dir}: {source}")]
    Directory {
        /// The directory.
        dir: String,
        /// The OS error.
        source: std::io::Error,
    },
}

/// The episode being written and the recorder's counters: where the tap's messages go.
struct Recorder<'c> {
    cfg: &'c Config,
    writer: Option<EpisodeWriter>,
    episode_started: Instant,
    episode_index: u32,
    /// The tap's skipped frames when this episode started.
    skipped_at_start: u64,
    /// Messages received while no episode could be written (after a write error).
    unwritten: u64,
    /// The newest write error.
    failure: Option<String>,
    /// After a write error: when to try a new episode file, and the wait after that one.
    retry: Option<(Instant, Duration)>,
    finished: Vec<PathBuf>,
    /// The number of the commanded episode being written (`recorder.episodes = "commanded"`).
    commanded: Option<u64>,
}

impl Recorder<'_> {
    fn episode_path(&self) -> PathBuf {
        if let Some(n) = self.commanded {
            return PathBuf::from(&self.cfg.recorder.directory).join(RecorderCommand::file_name(n));
        }
        let unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        PathBuf::from(&self.cfg.recorder.directory).join(format!(
            "episode-{unix_s}-{}-{:03}.mcap",
            std::process::id(),
            self.episode_index
        ))
    }

    fn start_episode(&mut self, tap: &mut Tap) -> Result<(), RecordError> {
        self.episode_index += 1;
        let path = self.episode_path();
        self.writer = Some(EpisodeWriter::create_with(
            &path,
            self.cfg.recorder.compression,
            self.cfg.recorder.chunk_kib,
            &tap.channels(),
        )?);
        // Each file opens with keyframes and a transform, so it plays from its start.
        tap.restart();
        self.episode_started = Instant::now();
        tracing::info!("recording {}", path.display());
        Ok(())
    }

    /// Runs `write` on the current episode; a failure stops recording (reported once, then a new
    /// file tried with backoff) but not the loop, so the pipeline keeps running.
    fn write(&mut self, write: impl FnOnce(&mut EpisodeWriter) -> Result<(), RecordError>) {
        let Some(writer) = self.writer.as_mut() else {
            // Between commanded episodes nothing is meant to be written.
            if self.cfg.recorder.episodes == Episodes::Timed || self.commanded.is_some() {
                self.unwritten += 1;
            }
            return;
        };
        if let Err(e) = write(writer) {
            tracing::error!(
                "{e}; recording stopped, the rest of flowrt keeps running; a new episode file is tried in {} s",
                RETRY_FIRST.as_secs()
            );
            self.failure = Some(e.to_string());
            self.writer = None;
            self.unwritten += 1;
            self.retry = Some((Instant::now() + RETRY_FIRST, RETRY_FIRST));
        }
    }

    /// After a write error, tries a new episode file when its backoff is due (a full disk may
    /// have been cleared); says how much went unwritten meanwhile.
    fn retry(&mut self, tap: &mut Tap) {
        let Some((at, wait)) = self.retry else {
            return;
        };
        if self.cfg.recorder.episodes == Episodes::Commanded && self.commanded.is_none() {
            self.retry = None;
            return;
        }
        if Instant::now() < at {
            return;
        }
        match self.start_episode(tap) {
            Ok(()) => {
                self.retry = None;
                let path = self.writer.as_ref().map(|w| w.path().display().to_string());
                tracing::warn!(
                    "recording resumed into {}; {} messages went unwritten while it was stopped",
                    path.unwrap_or_default(),
                    self.unwritten
                );
            }
            Err(e) => {
                let next = (wait * 2).min(RETRY_MAX);
                tracing::debug!("{e}");
                tracing::warn!(
                    "recording still stopped: a new episode file failed too; next try in {} s",
                    next.as_secs()
                );
                self.retry = Some((Instant::now() + next, next));
            }
        }
    }

    /// Hands the open chunk to the OS ([`EpisodeWriter::flush`]): bounds a crash's loss in time.
    fn flush(&mut self) {
        if self.writer.is_some() {
            self.write(EpisodeWriter::flush);
        }
    }

    /// Writes the messages one sample encoded to; a sample received while no episode can be
    /// written counts once as unwritten.
    fn write_all(&mut self, messages: Messages<'_>) {
        if messages.len() == 0 {
            return;
        }
        self.write(|w| messages.into_iter().try_for_each(|m| w.write_message(&m)));
    }

    fn summary(&self, tap: &Tap) -> BTreeMap<String, String> {
        let mut s = BTreeMap::new();
        let w = &self.cfg.world;
        s.insert("task".to_owned(), w.task.to_string());
        s.insert(
            "scenario".to_owned(),
            format!("{:?}", w.scenario).to_lowercase(),
        );
        s.insert("seed".to_owned(), w.seed.to_string());
        s.insert("h_e".to_owned(), self.cfg.cadence.h_e.to_string());
        s.insert(
            "duration_s".to_owned(),
            format!("{:.3}", self.episode_started.elapsed().as_secs_f64()),
        );
        s.insert("success".to_owned(), "unknown".to_owned());
        s.insert(
            "frame_every".to_owned(),
            self.cfg.recorder.frame_every.to_string(),
        );
        let skipped = tap.skipped_frames() - self.skipped_at_start;
        s.insert("skipped_frames".to_owned(), skipped.to_string());
        s.insert("encode_errors".to_owned(), tap.encode_errors().to_string());
        let camera = |e: rt_config::CameraEncoding| rt_config::Choice::name(e).to_owned();
        s.insert("agent_encoding".to_owned(), camera(self.cfg.recorder.agent));
        s.insert("hand_encoding".to_owned(), camera(self.cfg.recorder.hand));
        s.insert("unwritten".to_owned(), self.unwritten.to_string());
        if let Some(writer) = &self.writer {
            s.insert(
                "episode".to_owned(),
                writer
                    .path()
                    .file_stem()
                    .map_or(String::new(), |f| f.to_string_lossy().into()),
            );
            for (channel, n) in writer.counts() {
                s.insert(format!("messages{}", channel.topic()), n.to_string());
            }
        }
        for (channel, lost) in tap.lost() {
            s.insert(format!("lost{}", channel.topic()), lost.to_string());
        }
        for (channel, missed) in tap.missed_before_start() {
            s.insert(
                format!("missed_before_start{}", channel.topic()),
                missed.to_string(),
            );
        }
        s
    }

    fn finish_episode(&mut self, tap: &Tap) {
        let summary = self.summary(tap);
        if let Some(writer) = self.writer.take() {
            match writer.finish(&summary) {
                Ok(path) => {
                    tracing::info!("episode written: {}", path.display());
                    self.finished.push(path);
                }
                Err(e) => {
                    tracing::error!("{e}");
                    self.failure = Some(e.to_string());
                }
            }
        }
    }
}

impl Recorder<'_> {
    /// Starts or stops a commanded episode; ignored, with a warning, in `timed` mode (a stray
    /// command must not cut a deployment's recording).
    fn command(&mut self, command: &RecorderCommand, tap: &mut Tap) {
        if self.cfg.recorder.episodes != Episodes::Commanded {
            tracing::warn!("recorder/control ignored: recorder.episodes is \"timed\"");
            return;
        }
        match RecorderAction::try_from(command.action) {
            Ok(RecorderAction::Start) => {
                self.finish_episode(tap);
                self.commanded = Some(command.episode);
                // The next episode starts with nothing unwritten or skipped of its own.
                (self.skipped_at_start, self.unwritten) = (tap.skipped_frames(), 0);
                if let Err(e) = self.start_episode(tap) {
                    tracing::error!("{e}");
                    self.failure = Some(e.to_string());
                    self.retry = Some((Instant::now() + RETRY_FIRST, RETRY_FIRST));
                }
            }
            Ok(RecorderAction::Stop) => {
                self.finish_episode(tap);
                self.commanded = None;
            }
            Err(e) => tracing::warn!("recorder/control: {e}"),
        }
    }
}

/// What a recorder run did.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct Report {
    /// Finished episode files.
    pub episodes: Vec<PathBuf>,
    /// Samples lost on the bus, all topics.
    pub lost: u64,
    /// The write error that stopped recording, if one did.
    pub failure: Option<String>,
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "episodes={} lost={}", self.episodes.len(), self.lost)?;
        if let Some(failure) = &self.failure {
            write!(f, " failure={failure:?}")?;
        }
        Ok(())
    }
}

/// Records until the process is asked to stop.
pub fn run(process: &mut Process) -> Result<Report, StartError> {
    let cfg = &process.config().clone();
    let bus = &Bus::builder()
        .namespace(&cfg.bus.namespace)
        .name("flowrt-recorder")
        .create()?;
    std::fs::create_dir_all(&cfg.recorder.directory).map_err(|source| StartError::Directory {
        dir: cfg.recorder.directory.clone(),
        source,
    })?;
    let mut tap = Tap::open(bus, cfg)?;
    let mut rec = Recorder {
        cfg,
        writer: None,
        episode_started: Instant::now(),
        episode_index: 0,
        skipped_at_start: 0,
        unwritten: 0,
        failure: None,
        retry: None,
        finished: Vec::new(),
        commanded: None,
    };
    let control: Subscriber<RecorderCommand> = bus.subscriber(topic::RECORDER_CONTROL).create()?;
    if cfg.recorder.episodes == Episodes::Timed {
        rec.start_episode(&mut tap)?;
    }
    process.ready("");
    let mut last_status = Instant::now();
    let flush_every = Duration::from_secs_f64(cfg.recorder.flush_ms * 1e-3);
    let mut last_flush = Instant::now();
    while !process.stop_requested() {
        while let Ok(Some(command)) = control.receive() {
            tap.drain(&mut |m| rec.write_all(m));
            rec.command(&command, &mut tap);
        }
        tap.drain(&mut |m| rec.write_all(m));
        rec.retry(&mut tap);
        if last_flush.elapsed() >= flush_every {
            last_flush = Instant::now();
            rec.flush();
        }
        if cfg.recorder.episodes == Episodes::Timed
            && cfg.recorder.episode_s > 0.0
            && rec.episode_started.elapsed().as_secs_f64() >= cfg.recorder.episode_s
        {
            rec.finish_episode(&tap);
            if let Err(e) = rec.start_episode(&mut tap) {
                tracing::error!("{e}");
                rec.failure = Some(e.to_string());
                rec.retry = Some((Instant::now() + RETRY_FIRST, RETRY_FIRST));
            }
        }
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            let state = match (&rec.writer, &rec.failure) {
                (None, Some(f)) => format!("STOPPED ({f})"),
                (None, None) => "waiting for an episode".to_owned(),
                _ => "recording".to_owned(),
            };
            let missed: u64 = tap.missed_before_start().iter().map(|(_, n)| n).sum();
            process.health().status(&format!(
                "{state} frames={} lost={} missed_before_start={missed} unwritten={} encode_errors={}",
                tap.frames_seen(),
                tap.lost_total(),
                rec.unwritten,
                tap.encode_errors()
            ));
            process.health().watchdog();
        }
        std::thread::sleep(POLL);
    }
    tap.drain(&mut |m| rec.write_all(m));
    rec.finish_episode(&tap);
    let report = Report {
        episodes: rec.finished,
        lost: tap.lost_total(),
        failure: rec.failure,
    };
    for path in &report.episodes {
        tracing::info!("wrote {}", path.display());
    }
    if report.lost > 0 {
        tracing::warn!(
            "{} samples were lost on the bus (the recorder fell behind)",
            report.lost
        );
    }
    if let Some(f) = &report.failure {
        tracing::error!("recording failed: {f}");
    }
    Ok(report)
}
