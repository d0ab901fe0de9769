//! The URScript ports (30001-30003): the controller streams its state there, and a program
//! arrives as text; flowrt's servo program is recognised and emulated, anything else is refused
//! with a text message.

use super::secondary;
use super::state::Sim;
use flowrt_runtime::robot_program::SCRIPT;
use flowrt_runtime::rtde::TextLevel;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A program is complete when the sender half-closes or pauses this long.
const IDLE: Duration = Duration::from_millis(300);
/// The controller's state stream on these ports.
const STATE_EVERY: Duration = Duration::from_millis(100);
/// Larger programs are not flowrt's.
const MAX_PROGRAM_LEN: usize = 64 * 1024;

/// Program text compared line by line, without trailing whitespace or blank lines.
fn normalized(text: &str) -> impl Iterator<Item = &str> {
    text.lines().map(str::trim_end).filter(|l| !l.is_empty())
}

pub fn is_flowrt_servo(text: &str) -> bool {
    normalized(text).eq(normalized(SCRIPT))
}

/// One client of a script port, as the controller serves it: the version message, then robot
/// state at 10 Hz until the client goes; the program text it sends meanwhile is complete when it
/// half-closes or pauses for [`IDLE`], and is run (or refused with a text message).
pub fn serve(sim: Arc<Sim>, mut stream: TcpStream) {
    let _ = stream.set_read_timeout(Some(STATE_EVERY));
    let send = |stream: &mut TcpStream, bytes: &[u8]| stream.write_all(bytes).is_ok();
    let now_us = || (sim.controller().snapshot().time_s * 1e6) as u64;
    if !send(
        &mut stream,
        &secondary::version_message(sim.version(), now_us()),
    ) {
        return;
    }
    let mut program = Vec::new();
    let (mut received, mut last_byte) = (false, Instant::now());
    let mut buf = [0u8; 4096];
    let mut next_state = Instant::now();
    loop {
        if Instant::now() >= next_state {
            next_state += STATE_EVERY;
            let state = secondary::robot_state(&sim.controller().snapshot());
            if !send(&mut stream, &state) {
                return;
            }
        }
        if !received {
            match stream.read(&mut buf) {
                Ok(0) => received = true,
                Ok(n) => {
                    program.extend_from_slice(&buf[..n]);
                    last_byte = Instant::now();
                    received = program.len() > MAX_PROGRAM_LEN;
                }
                Err(_) => received = !program.is_empty() && last_byte.elapsed() >= IDLE,
            }
            if received && !program.is_empty() {
                run(&sim, &mut stream, &String::from_utf8_lossy(&program));
            }
        } else {
            std::thread::sleep(next_state.saturating_duration_since(Instant::now()));
        }
    }
}

/// Runs flowrt's servo program, or refuses the text with a message to every client.
fn run(sim: &Sim, stream: &mut TcpStream, text: &str) {
    let refusal = if is_flowrt_servo(text) {
        match sim.controller().start_program() {
            Ok(()) => {
                tracing::info!("flowrt_servo started");
                return;
            }
            Err(why) => why,
        }
    } else {
        "program rejected: flowrt-ursim runs only flowrt's servo program (flowrt_runtime::robot_program::SCRIPT)".to_string()
    };
    tracing::warn!(answer = refusal, "script refused");
    sim.broadcast_text(TextLevel::Error, &refusal);
    let t_us = (sim.controller().snapshot().time_s * 1e6) as u64;
    let _ = stream.write_all(&secondary::text_message(&refusal, t_us));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recognises_the_servo_program_despite_line_endings() {
        assert!(is_flowrt_servo(SCRIPT));
        assert!(is_flowrt_servo(&SCRIPT.replace('\n', "\r\n")));
        assert!(!is_flowrt_servo(
            "def prog():\n  movej([0,0,0,0,0,0])\nend\n"
        ));
        assert!(!is_flowrt_servo(&SCRIPT.replace("stopj", "stopl")));
    }
}
