//! The servo's normal thread: starts the servo thread, then turns its records into logs,
//! histograms, health reports and program restarts until it ends.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use flowrt_runtime::lifecycle::Process;
use flowrt_runtime::msg::{EventKind, Reason, ServoEvent};
use flowrt_runtime::robot_program;
use rtrb::RingBuffer;

use super::record::{RING_CAPACITY, Record};
use super::startup::{Endpoints, IO_TIMEOUT};
use super::stats::{Stats, Summary};
use super::{ServoError, bus_thread, servo_loop};

/// How often the summary is logged and the health status updated.
const SUMMARY_EVERY: Duration = Duration::from_secs(1);
/// How often the ring is drained.
const DRAIN_EVERY: Duration = Duration::from_millis(10);
/// Least time between two uploads of the servo program.
const UPLOAD_EVERY: Duration = Duration::from_secs(2);

/// Runs the servo until `stop` is set (SIGTERM/SIGINT) and the arm has stopped; returns what it
/// counted. Call it from the main thread.
pub fn run(process: &mut Process) -> Result<Summary, ServoError> {
    let cfg = process.config().clone();
    let cfg = &cfg;
    for warning in cfg.warnings() {
        tracing::warn!("{warning}");
    }
    let stop = process.stop().flag();
    let ep = Endpoints::from_config(&cfg.robot)?;
    let (producer, mut consumer) = RingBuffer::<Record>::new(RING_CAPACITY);
    let dropped = Arc::new(AtomicU64::new(0));
    let heartbeat = Arc::new(AtomicU64::new(0));
    let thread_cfg = cfg.clone();
    let shared = servo_loop::Shared {
        stop,
        dropped: Arc::clone(&dropped),
        heartbeat: Arc::clone(&heartbeat),
    };
    let bus_done = Arc::new(AtomicBool::new(false));
    let (outbox, inbox, bus) = bus_thread::start(cfg.bus.namespace.clone(), Arc::clone(&bus_done))?;
    let servo = std::thread::Builder::new()
        .name("flowrt-servo".into())
        .spawn(move || servo_loop::run(&thread_cfg, ep, shared, producer, inbox, outbox))
        .map_err(|source| ServoError::Spawn {
            what: "servo",
            source,
        })?;
    let mut monitor = Monitor {
        process,
        stats: Stats::new("other"),
        script: ep.script,
        last_upload: None,
        upload: None,
        ready: false,
    };
    let mut last_summary = Instant::now();
    let mut last_beat = heartbeat.load(Ordering::Relaxed);
    loop {
        let finished = servo.is_finished();
        while let Ok(record) = consumer.pop() {
            monitor.handle(&record);
        }
        if finished {
            break;
        }
        if last_summary.elapsed() >= SUMMARY_EVERY {
            last_summary = Instant::now();
            monitor.report(dropped.swap(0, Ordering::Relaxed));
        }
        // The service watchdog watches the servo thread: once it runs its loop, a ping needs a
        // tick (or a reconnect step) since the last look. Start-up is bounded by its timeouts.
        let beat = heartbeat.load(Ordering::Relaxed);
        if !monitor.ready || beat != last_beat {
            monitor.process.health().watchdog();
        }
        last_beat = beat;
        std::thread::sleep(DRAIN_EVERY);
    }
    let result = servo.join().map_err(|_| ServoError::Panicked)?;
    // The servo thread is gone: let the bus thread drain what it left and end.
    bus_done.store(true, Ordering::Release);
    bus.join().map_err(|_| ServoError::Panicked)?;
    monitor.stats.dropped(dropped.swap(0, Ordering::Relaxed));
    let summary = monitor.stats.summary();
    result.map(|_| summary)
}

struct Monitor<'p> {
    process: &'p mut Process,
    stats: Stats,
    script: std::net::SocketAddr,
    last_upload: Option<Instant>,
    /// A program upload in flight: it blocks for up to its timeouts, so not on this thread.
    upload: Option<std::thread::JoinHandle<()>>,
    /// The servo thread reported `Ready` (its loop runs).
    ready: bool,
}

impl Monitor<'_> {
    fn handle(&mut self, record: &Record) {
        self.stats.record(record);
        match *record {
            Record::Ready {
                pose,
                fifo_priority,
                ..
            } => {
                if fifo_priority > 0 {
                    self.stats.set_sched("fifo");
                }
                tracing::info!(?pose, fifo_priority, "holding the pose; taking chunks");
                self.ready = true;
                self.process.ready("");
            }
            Record::Event(e) => log_event(&e),
            Record::ProgramNeeded => self.restart_program(),
            Record::Reconnected { attempts } => {
                tracing::info!(
                    attempts,
                    "RTDE link back; motion resumes on fresh state and a fresh chunk"
                );
            }
            Record::Tick(_) => {}
        }
    }

    /// Sends the servo program again (a protective stop ended it), at most every few seconds, on
    /// a thread of its own so that the watchdog pings go on.
    fn restart_program(&mut self) {
        let busy = self.upload.as_ref().is_some_and(|u| !u.is_finished());
        if busy || self.last_upload.is_some_and(|t| t.elapsed() < UPLOAD_EVERY) {
            return;
        }
        self.last_upload = Some(Instant::now());
        let script = self.script;
        let upload = std::thread::Builder::new()
            .name("flowrt-upload".into())
            .spawn(move || match robot_program::upload(script, IO_TIMEOUT) {
                Ok(()) => tracing::info!("servo program sent again after the stop was cleared"),
                Err(e) => tracing::warn!("restarting the servo program: {e}"),
            });
        match upload {
            Ok(handle) => self.upload = Some(handle),
            Err(e) => tracing::warn!("cannot start the program upload thread: {e}"),
        }
    }

    fn report(&mut self, dropped: u64) {
        self.stats.dropped(dropped);
        let summary = self.stats.summary();
        tracing::info!("{summary}");
        self.process.health().status(&summary.to_string());
    }
}

fn log_event(e: &ServoEvent) {
    let kind = EventKind::try_from(e.kind);
    let reason = Reason::try_from(e.reason);
    let (kind, reason, chunk, value) = (kind.ok(), reason.ok(), e.chunk_id, e.value);
    match kind {
        Some(EventKind::Requested | EventKind::Accepted) => {
            tracing::debug!(?kind, chunk, value, "servo event");
        }
        Some(EventKind::Rejected | EventKind::Fault | EventKind::Overrun) => {
            tracing::warn!(?kind, ?reason, chunk, value, "servo event");
        }
        _ => tracing::info!(?kind, ?reason, chunk, value, "servo event"),
    }
}
