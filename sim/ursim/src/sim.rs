//! Starting the simulator: the controller clock and the listeners of every port, each serving
//! the shared [`Sim`] state.

use super::controller::{Controller, ControllerConfig};
use super::faults::Faults;
pub use super::state::Sim;
use super::{control, dashboard_server, rtde_server, script_server};
use std::io;
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// Where the simulator listens; port 0 takes any free port (reported in [`Running`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Listen {
    pub rtde: u16,
    pub dashboard: u16,
    /// Listen that accept URScript: the secondary interface first, then primary and real-time.
    pub script: Vec<u16>,
    pub control: Option<u16>,
}

impl Default for Listen {
    /// The controller's standard ports; no control channel.
    fn default() -> Self {
        Listen {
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
    ports: &Listen,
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
    let sim = Arc::new(Sim::new(Controller::new(cfg), faults));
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
