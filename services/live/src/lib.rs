//! flowrt-live: the live view of a running deployment. It taps the bus as the recorder does and
//! serves the very channels the recorder writes (same topics, schemas and bytes, so the shipped
//! Foxglove layout opens a live run as it opens an episode) over Foxglove's WebSocket protocol.
//!
//! It never holds anything up: it is one more subscriber on the bus, which drops a slow
//! subscriber's oldest samples and counts them, and each viewer has a bounded queue of its own
//! ([`viewer`]). With no viewer connected it reads the bus and encodes nothing.

mod viewer;

use std::time::{Duration, Instant};

use flowrt_recorder::tap::Tap;
use flowrt_runtime::bus::{Bus, BusError};
use flowrt_runtime::lifecycle::Process;

pub use viewer::{ServeError, Viewer};

/// How long the loop sleeps between drains (as the recorder: inside the shortest topic queue).
const POLL: Duration = Duration::from_millis(5);

/// The live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Serve(#[from] ServeError),
    #[error(transparent)]
    Tap(#[from] flowrt_recorder::tap::TapError),
}

/// What a run served.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct Report {
    /// Messages handed to the server.
    pub logged: u64,
    /// Samples lost on the bus, all topics (flowrt-live fell behind a publisher).
    pub lost: u64,
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "logged={} lost={}", self.logged, self.lost)
    }
}

/// Serves until the process is asked to stop.
pub fn run(process: &mut Process) -> Result<Report, StartError> {
    let cfg = &process.config().clone();
    let bus = &Bus::builder()
        .namespace(&cfg.bus.namespace)
        .name("flowrt-live")
        .create()?;
    let mut tap = Tap::open(bus, cfg)?;
    let mut viewer = Viewer::start(&cfg.live, tap.channels())?;
    let url = format!("ws://{}:{}", cfg.live.host, viewer.port());
    tracing::info!("serving the live view on {url} (open it in Foxglove)");
    process.ready(&url);
    let mut last_status = Instant::now();
    while !process.stop_requested() {
        if viewer.take_subscribed() {
            tap.restart();
        }
        if viewer.viewers() == 0 {
            tap.discard();
        } else {
            tap.drain(&mut |messages| messages.for_each(|m| viewer.log(&m)));
        }
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            process.health().status(&format!(
                "serving {url} viewers={} logged={} lost={}",
                viewer.viewers(),
                viewer.logged(),
                tap.lost_total()
            ));
            process.health().watchdog();
        }
        std::thread::sleep(POLL);
    }
    let report = Report {
        logged: viewer.logged(),
        lost: tap.lost_total(),
    };
    viewer.stop();
    Ok(report)
}
