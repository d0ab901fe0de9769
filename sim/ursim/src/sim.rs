//! The running simulator: shared state, the controller clock on absolute deadlines, and the
//! listeners of every port.

use super::controller::{Controller, ControllerConfig, Snapshot};
use super::faults::Faults;
use super::registers::Register;
use super::rtde_server::{self, Session};
use super::{control, dashboard_server, script_server};
use flowrt_runtime::rtde::{ControllerVersion, TextLevel, Value};
use flowrt_runtime::time::{now_ns, sleep_until_ns};
use std::collections::HashMap;
use std::io;
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

/// Where the simulator listens; port 0 takes any free port (reported in [`Running`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Ports {
    pub rtde: u16,
    pub dashboard: u16,
    /// Ports that accept URScript: the secondary interface first, then primary and real-time.
    pub script: Vec<u16>,
    pub control: Option<u16>,
}

impl Default for Ports {
    /// The controller's standard ports; no control channel.
    fn default() -> Self {
        Ports {
            rtde: 30004,
            dashboard: 29999,
            script: vec![30002, 30001, 30003],
            control: None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(
        "cannot listen for {what} on {addr}: {source}; pick another port or stop what holds it"
    )]
    Bind {
        what: &'static str,
        addr: SocketAddr,
        source: io::Error,
    },
    #[error("cannot start the controller clock thread: {0}")]
    Spawn(io::Error),
}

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

    pub fn write_inputs(&self, values: impl Iterator<Item = (Register, Value)>) {
        let mut c = self.controller();
        for (reg, v) in values {
            c.registers_mut().write_input(reg, v);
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
    fn run_clock(&self) {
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

/// The bound addresses of a started simulator.
#[derive(Clone, Debug, PartialEq)]
pub struct Running {
    pub rtde: SocketAddr,
    pub dashboard: SocketAddr,
    pub script: Vec<SocketAddr>,
    pub control: Option<SocketAddr>,
}

fn bind(host: IpAddr, port: u16, what: &'static str) -> Result<TcpListener, StartError> {
    let addr = SocketAddr::new(host, port);
    TcpListener::bind(addr).map_err(|source| StartError::Bind { what, addr, source })
}

/// Accepts connections forever, each served on its own thread.
fn accept_loop(listener: TcpListener, sim: Arc<Sim>, serve: fn(Arc<Sim>, TcpStream)) {
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            match stream {
                Ok(stream) => {
                    let sim = sim.clone();
                    std::thread::spawn(move || serve(sim, stream));
                }
                Err(e) => tracing::warn!(error = %e, "accept failed"),
            }
        }
    });
}

fn serve_rtde(sim: Arc<Sim>, stream: TcpStream) {
    if sim.faults().refuse {
        sim.counters.refused.fetch_add(1, Ordering::Relaxed);
        drop(stream);
        return;
    }
    rtde_server::serve(sim, stream);
}

/// Binds every port, starts the clock and the servers, and returns at once.
pub fn start(
    host: IpAddr,
    ports: &Ports,
    cfg: ControllerConfig,
    faults: Faults,
) -> Result<(Arc<Sim>, Running), StartError> {
    let rtde = bind(host, ports.rtde, "RTDE")?;
    let dashboard = bind(host, ports.dashboard, "the dashboard")?;
    let script = ports
        .script
        .iter()
        .map(|&p| bind(host, p, "URScript"))
        .collect::<Result<Vec<_>, _>>()?;
    let control = ports
        .control
        .map(|p| bind(host, p, "the fault-injection control channel"))
        .transpose()?;
    let local = |l: &TcpListener| l.local_addr().unwrap_or(SocketAddr::new(host, 0));
    let running = Running {
        rtde: local(&rtde),
        dashboard: local(&dashboard),
        script: script.iter().map(local).collect(),
        control: control.as_ref().map(local),
    };
    let sim = Arc::new(Sim {
        controller: Mutex::new(Controller::new(cfg)),
        faults: Mutex::new(faults),
        sessions: Mutex::new(Vec::new()),
        owners: Mutex::new(HashMap::new()),
        next_id: AtomicU64::new(1),
        counters: Counters::default(),
    });
    accept_loop(rtde, sim.clone(), serve_rtde);
    accept_loop(dashboard, sim.clone(), dashboard_server::serve);
    for l in script {
        accept_loop(l, sim.clone(), script_server::serve);
    }
    if let Some(l) = control {
        accept_loop(l, sim.clone(), control::serve);
    }
    let clock = sim.clone();
    std::thread::Builder::new()
        .name("ursim-clock".into())
        .spawn(move || clock.run_clock())
        .map_err(StartError::Spawn)?;
    Ok((sim, running))
}
