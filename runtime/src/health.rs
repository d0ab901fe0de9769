//! Service health for the process manager: readiness, the watchdog and a one-line status.
//!
//! Every flowrt service speaks systemd's notify protocol (`READY=1`, `WATCHDOG=1`, `STATUS=...`
//! on the datagram socket named by `$NOTIFY_SOCKET`). Under systemd that drives `Type=notify`,
//! `WatchdogSec=` and `systemctl status`; under `flowrt up` the launcher binds the socket itself
//! and reads the same messages, so one code path serves both. Without `$NOTIFY_SOCKET` every call
//! is a no-op.
//!
//! Call these from a service's main loop, never from a real-time thread (a notification
//! allocates and makes a syscall).
//!
//! ```
//! let mut health = flowrt_runtime::health::Health::from_env();
//! health.ready();
//! health.status("chunks=12 late=0");
//! health.watchdog(); // each loop iteration; sent at half the watchdog period
//! ```

use std::time::{Duration, Instant};

use sd_notify::NotifyState;

/// Notifications to the process manager.
#[derive(Debug)]
pub struct Health {
    watchdog_period: Option<Duration>,
    last_ping: Option<Instant>,
}

impl Health {
    /// Reads `$WATCHDOG_USEC` (set by systemd's `WatchdogSec=` or by `flowrt up`).
    pub fn from_env() -> Self {
        Self {
            watchdog_period: sd_notify::watchdog_enabled(),
            last_ping: None,
        }
    }

    /// The watchdog period the manager expects, if any.
    pub fn watchdog_period(&self) -> Option<Duration> {
        self.watchdog_period
    }

    /// Start-up is finished: the service is doing its job.
    pub fn ready(&self) {
        send(&[NotifyState::Ready]);
    }

    /// A one-line status (shown by `systemctl status` and by `flowrt up`'s status line).
    pub fn status(&self, line: &str) {
        send(&[NotifyState::Status(line)]);
    }

    /// Pets the watchdog, at most every half period (a no-op without a watchdog).
    pub fn watchdog(&mut self) {
        let Some(period) = self.watchdog_period else {
            return;
        };
        let now = Instant::now();
        if self
            .last_ping
            .is_none_or(|t| now.duration_since(t) >= period / 2)
        {
            self.last_ping = Some(now);
            send(&[NotifyState::Watchdog]);
        }
    }

    /// The service is shutting down.
    pub fn stopping(&self) {
        send(&[NotifyState::Stopping]);
    }
}

fn send(state: &[NotifyState<'_>]) {
    // A manager that went away cannot be told anything; the service carries on regardless.
    if let Err(e) = sd_notify::notify(state) {
        tracing::debug!("notify socket: {e}");
    }
}
