//! `[live]`: the live view of a running deployment (`flowrt up --live`): flowrt-live serves the
//! recorder's channels to Foxglove over its WebSocket protocol.

use serde::Serialize;

use crate::reader::{Reader, Section};

/// `[live]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Live {
    /// Whether `flowrt up` starts flowrt-live (`flowrt up --live` turns it on for one run).
    pub enabled: bool,
    /// The address it listens on: loopback by default, since the protocol has no authentication
    /// (reach it from another machine through an SSH tunnel, or name an interface's address).
    pub host: String,
    /// The TCP port (Foxglove's default is 8765; 0 picks a free one and logs it).
    pub port: u16,
    /// Messages queued per viewer before its oldest are dropped: a viewer that cannot keep up
    /// loses samples, it never holds up flowrt-live or a publisher.
    pub backlog: u32,
}

impl Section for Live {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            enabled: r.boolean("enabled", false),
            host: r.string("host", "127.0.0.1", true),
            port: r.uint("port", 8765, 0..=65_535) as u16,
            // Two 30 Hz views and 500 Hz robot states: about a second of everything.
            backlog: r.uint("backlog", 1024, 16..=1 << 20) as u32,
        }
    }
}
