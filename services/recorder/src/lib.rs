//! flowrt-recorder: every topic into MCAP episodes ([`flowrt_episode`]'s format), one file per
//! episode.
//!
//! The recorder never holds a publisher up: it drains bounded subscriber queues, and what it
//! cannot keep up with the bus drops and counts (reported in the episode summary). A write error
//! (a full disk) stops recording, is reported, and leaves the rest of flowrt running.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use flowrt_runtime::bus::{Bus, BusError, Header, SliceSubscriber, Subscriber};
use flowrt_runtime::lifecycle::Process;
use flowrt_runtime::msg::{
    self, FlowHeader, FrameHeader, PixelFormat, RecorderAction, RecorderCommand, topic,
};
use flowrt_runtime::time::now_ns;
use rt_config::{Config, Episodes};

use flowrt_episode::{Channel, EpisodeWriter, RawImage, RecordError, json};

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
    /// The directory.
    #[error("cannot create recorder.directory {dir}: {source}")]
    Directory {
        /// The directory.
        dir: String,
        /// The OS error.
        source: std::io::Error,
    },
}

struct Subscriptions {
    agent: SliceSubscriber<FrameHeader>,
    hand: SliceSubscriber<FrameHeader>,
    masks: SliceSubscriber<FrameHeader>,
    flow: SliceSubscriber<FlowHeader>,
    actions: Subscriber<msg::ActionChunk>,
    state: Subscriber<msg::RobotState>,
    events: Subscriber<msg::ServoEvent>,
    requests: Subscriber<msg::InferRequest>,
}

impl Subscriptions {
    fn open(bus: &Bus) -> Result<Self, BusError> {
        Ok(Self {
            agent: bus.slice_subscriber(topic::FRAMES_AGENT).create()?,
            hand: bus.slice_subscriber(topic::FRAMES_HAND).create()?,
            masks: bus.slice_subscriber(topic::WORLD_MASKS).create()?,
            flow: bus.slice_subscriber(topic::FLOW).create()?,
            actions: bus.subscriber(topic::ACTIONS).create()?,
            state: bus.subscriber(topic::ROBOT_STATE).create()?,
            events: bus.subscriber(topic::SERVO_EVENTS).create()?,
            requests: bus.subscriber(topic::INFER_REQUEST).create()?,
        })
    }

    /// Samples per channel published before the recorder received their publisher's first one:
    /// a restarted recorder's gap.
    fn missed_before_start(&self) -> [(Channel, u64); 8] {
        [
            (Channel::FramesAgent, self.agent.missed_before_join()),
            (Channel::FramesHand, self.hand.missed_before_join()),
            (Channel::WorldMasks, self.masks.missed_before_join()),
            (Channel::Flow, self.flow.missed_before_join()),
            (Channel::Actions, self.actions.missed_before_join()),
            (Channel::RobotState, self.state.missed_before_join()),
            (Channel::ServoEvents, self.events.missed_before_join()),
            (Channel::InferRequest, self.requests.missed_before_join()),
        ]
    }

    /// Samples lost on the bus per channel (the recorder fell behind a publisher).
    fn lost(&self) -> [(Channel, u64); 8] {
        [
            (Channel::FramesAgent, self.agent.lost()),
            (Channel::FramesHand, self.hand.lost()),
            (Channel::WorldMasks, self.masks.lost()),
            (Channel::Flow, self.flow.lost()),
            (Channel::Actions, self.actions.lost()),
            (Channel::RobotState, self.state.lost()),
            (Channel::ServoEvents, self.events.lost()),
            (Channel::InferRequest, self.requests.lost()),
        ]
    }
}

/// The episode being written and the recorder's counters.
struct Recorder<'c> {
    cfg: &'c Config,
    writer: Option<EpisodeWriter>,
    episode_started: Instant,
    episode_index: u32,
    frames_seen: u64,
    skipped_frames: u64,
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

impl<'c> Recorder<'c> {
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

    fn start_episode(&mut self) -> Result<(), RecordError> {
        self.episode_index += 1;
        let path = self.episode_path();
        self.writer = Some(EpisodeWriter::create(
            &path,
            self.cfg.recorder.compression,
            self.cfg.recorder.chunk_kib,
        )?);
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
    fn retry(&mut self) {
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
        match self.start_episode() {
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

    fn frame(&mut self, channel: Channel, frame: &flowrt_runtime::bus::ReceivedSlice<FrameHeader>) {
        let h = *frame.header();
        let every = u64::from(self.cfg.recorder.frame_every);
        if channel != Channel::WorldMasks {
            self.frames_seen += 1;
        }
        if h.seq() % every != 0 {
            self.skipped_frames += 1;
            return;
        }
        let (frame_id, encoding) = match (channel, PixelFormat::try_from(h.format)) {
            (Channel::FramesAgent, _) => ("agent", "rgb8"),
            (Channel::FramesHand, _) => ("hand", "rgb8"),
            (_, Ok(PixelFormat::Label8)) => ("agent_labels", "mono8"),
            _ => ("agent_labels", "mono8"),
        };
        let image = RawImage {
            stamp_unix_ns: 0,
            frame_id,
            width: h.width,
            height: h.height,
            encoding,
            step: h.stride_bytes,
            data: frame.payload(),
        };
        self.write(|w| w.write_image(channel, image, now_ns(), h.capture_ns));
    }

    fn summary(&self, ports: &Subscriptions) -> BTreeMap<String, String> {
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
        s.insert("skipped_frames".to_owned(), self.skipped_frames.to_string());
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
        for (channel, lost) in ports.lost() {
            s.insert(format!("lost{}", channel.topic()), lost.to_string());
        }
        for (channel, missed) in ports.missed_before_start() {
            s.insert(
                format!("missed_before_start{}", channel.topic()),
                missed.to_string(),
            );
        }
        s
    }

    fn finish_episode(&mut self, ports: &Subscriptions) {
        let summary = self.summary(ports);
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
    fn command(&mut self, command: &RecorderCommand, ports: &Subscriptions) {
        if self.cfg.recorder.episodes != Episodes::Commanded {
            tracing::warn!("recorder/control ignored: recorder.episodes is \"timed\"");
            return;
        }
        match RecorderAction::try_from(command.action) {
            Ok(RecorderAction::Start) => {
                self.finish_episode(ports);
                self.commanded = Some(command.episode);
                // The next episode starts with nothing unwritten or skipped of its own.
                (self.skipped_frames, self.unwritten) = (0, 0);
                if let Err(e) = self.start_episode() {
                    tracing::error!("{e}");
                    self.failure = Some(e.to_string());
                    self.retry = Some((Instant::now() + RETRY_FIRST, RETRY_FIRST));
                }
            }
            Ok(RecorderAction::Stop) => {
                self.finish_episode(ports);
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
    let ports = Subscriptions::open(bus)?;
    let mut rec = Recorder {
        cfg,
        writer: None,
        episode_started: Instant::now(),
        episode_index: 0,
        frames_seen: 0,
        skipped_frames: 0,
        unwritten: 0,
        failure: None,
        retry: None,
        finished: Vec::new(),
        commanded: None,
    };
    let control: Subscriber<RecorderCommand> = bus.subscriber(topic::RECORDER_CONTROL).create()?;
    if cfg.recorder.episodes == Episodes::Timed {
        rec.start_episode()?;
    }
    process.ready("");
    let mut last_status = Instant::now();
    let flush_every = Duration::from_secs_f64(cfg.recorder.flush_ms * 1e-3);
    let mut last_flush = Instant::now();
    while !process.stop_requested() {
        while let Ok(Some(command)) = control.receive() {
            drain(&mut rec, &ports);
            rec.command(&command, &ports);
        }
        drain(&mut rec, &ports);
        rec.retry();
        if last_flush.elapsed() >= flush_every {
            last_flush = Instant::now();
            rec.flush();
        }
        if cfg.recorder.episodes == Episodes::Timed
            && cfg.recorder.episode_s > 0.0
            && rec.episode_started.elapsed().as_secs_f64() >= cfg.recorder.episode_s
        {
            rec.finish_episode(&ports);
            if let Err(e) = rec.start_episode() {
                tracing::error!("{e}");
                rec.failure = Some(e.to_string());
                rec.retry = Some((Instant::now() + RETRY_FIRST, RETRY_FIRST));
            }
        }
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            let lost: u64 = ports.lost().iter().map(|(_, n)| n).sum();
            let state = match (&rec.writer, &rec.failure) {
                (None, Some(f)) => format!("STOPPED ({f})"),
                (None, None) => "waiting for an episode".to_owned(),
                _ => "recording".to_owned(),
            };
            let missed: u64 = ports.missed_before_start().iter().map(|(_, n)| n).sum();
            process.health().status(&format!(
                "{state} frames={} lost={lost} missed_before_start={missed} unwritten={}",
                rec.frames_seen, rec.unwritten
            ));
            process.health().watchdog();
        }
        std::thread::sleep(POLL);
    }
    drain(&mut rec, &ports);
    rec.finish_episode(&ports);
    let report = Report {
        episodes: rec.finished,
        lost: ports.lost().iter().map(|(_, n)| n).sum(),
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

/// Reads everything that arrived since the last drain.
fn drain(rec: &mut Recorder<'_>, ports: &Subscriptions) {
    for (channel, sub) in [
        (Channel::FramesAgent, &ports.agent),
        (Channel::FramesHand, &ports.hand),
        (Channel::WorldMasks, &ports.masks),
    ] {
        while let Ok(Some(frame)) = sub.receive() {
            rec.frame(channel, &frame);
        }
    }
    while let Ok(Some(flow)) = ports.flow.receive() {
        let h = *flow.header();
        let image = RawImage {
            stamp_unix_ns: 0,
            frame_id: "flow",
            width: h.width,
            height: h.height * h.h_f,
            encoding: "mono8",
            step: h.width,
            data: flow.payload(),
        };
        rec.write(|w| w.write_image(Channel::Flow, image, now_ns(), h.t_obs_ns));
    }
    while let Ok(Some(s)) = ports.actions.receive() {
        let publish = s.stamp().publish_ns;
        rec.write(|w| {
            w.write_json(
                Channel::Actions,
                &json::ActionChunk::from(&*s),
                now_ns(),
                publish,
            )
        });
    }
    while let Ok(Some(s)) = ports.state.receive() {
        let publish = s.stamp().publish_ns;
        rec.write(|w| {
            w.write_json(
                Channel::RobotState,
                &json::RobotState::from(&*s),
                now_ns(),
                publish,
            )
        });
    }
    while let Ok(Some(s)) = ports.events.receive() {
        let publish = s.stamp().publish_ns;
        rec.write(|w| {
            w.write_json(
                Channel::ServoEvents,
                &json::ServoEvent::from(&*s),
                now_ns(),
                publish,
            )
        });
    }
    while let Ok(Some(s)) = ports.requests.receive() {
        let publish = s.stamp().publish_ns;
        rec.write(|w| {
            w.write_json(
                Channel::InferRequest,
                &json::InferRequest::from(&*s),
                now_ns(),
                publish,
            )
        });
    }
}
