//! The dashboard server (port 29999): a greeting, then one answer line per command line.

use super::sim::Sim;
use flowrt_runtime::rtde::dashboard::GREETING;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::sync::Arc;

pub fn serve(sim: Arc<Sim>, stream: TcpStream) {
    let Ok(mut writer) = stream.try_clone() else {
        return;
    };
    if writeln!(writer, "{GREETING}").is_err() {
        return;
    }
    for line in BufReader::new(stream).lines() {
        let Ok(line) = line else { return };
        let answer = sim.controller().dashboard(&line);
        tracing::info!(command = line.trim(), answer, "dashboard");
        if writeln!(writer, "{answer}").is_err() || line.trim() == "quit" {
            return;
        }
    }
}
