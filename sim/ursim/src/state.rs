//! The state every thread of the simulator shares: the controller, the injected faults, the
//! RTDE sessions and input ownership, and the controller clock on absolute deadlines that
//! streams each session's output packages.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use flowrt_runtime::rtde::{ControllerVersion, TextLevel, Value};
use flowrt_runtime::time::{now_ns, sleep_until_ns};

use super::controller::{Controller, Snapshot};
use super::faults::Faults;
use super::session::{Delay, Input, Session};

/// Server-wide counters, readable through the control channel.
#[derive(Debug, Default)]
pub struct Counters {
    /// Malformed or nonsensical packages from clients.
    pub garbage: AtomicU64,
    pub sessions: AtomicU64,
    pub data_sent: AtomicU64,
    pub data_dropped: AtomicU64,
    pub refused: AtomicU64,
}

/// State shared by every thread of the simulator.
pub struct Sim {
    controller: Mutex<Controller>,
    faults: Mutex<Faults>,
    sessions: Mutex<Vec<Arc<Session>>>,
    /// Input field name -> the session that holds it.
    owners: Mutex<HashMap<String, u64>>,
    next_id: AtomicU64,
    pub counters: Counters,
}

/// Locks, ignoring poisoning: a panicked connection thread must not take the controller down.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Sim {
    /// The state of a simulator that has not served anyone yet.
    pub fn new(controller: Controller, faults: Faults) -> Self {
        Self {
            controller: Mutex::new(controller),
            faults: Mutex::new(faults),
            sessions: Mutex::new(Vec::new()),
            owners: Mutex::new(HashMap::new()),
            next_id: AtomicU64::new(1),
            counters: Counters::default(),
        }
    }

    pub fn controller(&self) -> MutexGuard<'_, Controller> {
        lock(&self.controller)
    }

    pub fn faults(&self) -> MutexGuard<'_, Faults> {
        lock(&self.faults)
    }

    pub fn version(&self) -> ControllerVersion {
        self.controller().version()
    }

    pub fn next_session_id(&self) -> u64 {
        self.counters.sessions.fetch_add(1, Ordering::Relaxed);
        self.next_id.fetch_add(1, Ordering::Relaxed)
    }

    pub fn add_session(&self, s: Arc<Session>) {
        lock(&self.sessions).push(s);
    }

    /// RTDE clients connected now.
    pub fn session_count(&self) -> usize {
        lock(&self.sessions).len()
    }

    /// Forgets a session and frees the inputs it held.
    pub fn remove_session(&self, id: u64) {
        lock(&self.sessions).retain(|s| s.id != id);
        lock(&self.owners).retain(|_, owner| *owner != id);
    }

    /// Whether `session` may write input `name` (free, or already its own).
    pub fn may_claim(&self, name: &str, session: u64) -> bool {
        lock(&self.owners)
            .get(name)
            .is_none_or(|&owner| owner == session)
    }

    pub fn claim(&self, name: &str, session: u64) {
        lock(&self.owners).insert(name.to_string(), session);
    }

    /// Writes one input package: its registers, and the speed slider when its mask says so (as
    /// on the controller, a fraction outside 0..=1 is ignored).
    pub fn write_inputs(&self, values: impl Iterator<Item = (Input, Value)>) {
        let mut c = self.controller();
        let (mut mask, mut fraction) = (0, None);
        for (input, v) in values {
            match (input, v) {
                (Input::Register(reg), v) => c.registers_mut().write_input(reg, v),
                (Input::SpeedSliderMask, Value::Uint32(m)) => mask = m,
                (Input::SpeedSliderFraction, Value::Double(f)) => fraction = Some(f),
                _ => {}
            }
        }
        if let (1, Some(f)) = (mask & 1, fraction) {
            let _ = c.set_speed_slider(f);
        }
    }

    /// Hangs up on every RTDE client.
    pub fn close_sessions(&self) {
        for s in lock(&self.sessions).iter() {
            s.close();
        }
    }

    /// A text message to every RTDE client.
    pub fn broadcast_text(&self, level: TextLevel, message: &str) {
        let sessions: Vec<_> = lock(&self.sessions).clone();
        for s in sessions {
            s.text_message(self, level, message);
        }
    }

    /// Sends each started session the output packages due at `tick`.
    fn stream(&self, snap: &Snapshot, tick: u64) {
        let sessions: Vec<_> = lock(&self.sessions).clone();
        for s in sessions {
            let state = lock(&s.state);
            if !state.started {
                continue;
            }
            for out in state
                .outputs
                .iter()
                .filter(|o| tick.is_multiple_of(o.every_ticks))
            {
                if self.faults().take_drop() {
                    self.counters.data_dropped.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
                let mut bytes = vec![0u8; out.recipe.package_len()];
                match out
                    .recipe
                    .encode(&mut bytes, |i, _| out.sources[i].value(snap))
                {
                    Ok(_) => {
                        if self.faults().garbage {
                            // The recipe id follows the 3-byte header; ids count up from 1.
                            bytes[3] = u8::MAX;
                        }
                        s.send(self, bytes);
                        self.counters.data_sent.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => {
                        tracing::error!(session = s.id, error = %e, "cannot encode an output package")
                    }
                }
            }
        }
    }

    /// The controller clock: one step per period on absolute deadlines `start + n * period`, so
    /// the stream neither drifts nor loses a period when a wake-up comes late (late ticks run
    /// back to back until the clock has caught up, as the controller's own time never skips).
    pub(crate) fn run_clock(&self) {
        let period_ns = (self.controller().period_s() * 1e9).round() as u64;
        let start_ns = now_ns();
        for tick in 1.. {
            sleep_until_ns(start_ns + tick * period_ns);
            let snap = {
                let mut c = self.controller();
                c.step();
                c.snapshot()
            };
            self.stream(&snap, tick);
        }
    }
}

impl Delay for Sim {
    fn next_delay(&self) -> Duration {
        self.faults().next_delay()
    }
}
