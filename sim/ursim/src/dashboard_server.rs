//! The dashboard server (port 29999): a greeting, then one answer line per command line.

use super::line_server::{self, After};
use super::state::Sim;
use flowrt_runtime::rtde::dashboard::GREETING;
use std::net::TcpStream;
use std::sync::Arc;

pub fn serve(sim: Arc<Sim>, stream: TcpStream) {
    line_server::serve(stream, Some(GREETING), |line| {
        let answer = sim.controller().dashboard(line);
        tracing::info!(command = line, answer, "dashboard");
        let after = if line == "quit" {
            After::Close
        } else {
            After::Continue
        };
        (answer, after)
    });
}
