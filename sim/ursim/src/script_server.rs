//! The URScript ports (30001-30003): a program arrives as text; flowrt's servo program is
//! recognised and emulated, anything else is refused with a text message.

use super::state::Sim;
use flowrt_runtime::robot_program::SCRIPT;
use flowrt_runtime::rtde::TextLevel;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::time::Duration;

/// A program is complete when the sender half-closes or pauses this long.
const IDLE: Duration = Duration::from_millis(300);
/// Larger programs are not flowrt's.
const MAX_PROGRAM_LEN: usize = 64 * 1024;

/// Program text compared line by line, without trailing whitespace or blank lines.
fn normalized(text: &str) -> impl Iterator<Item = &str> {
    text.lines().map(str::trim_end).filter(|l| !l.is_empty())
}

pub fn is_flowrt_servo(text: &str) -> bool {
    normalized(text).eq(normalized(SCRIPT))
}

pub fn serve(sim: Arc<Sim>, mut stream: TcpStream) {
    let _ = stream.set_read_timeout(Some(IDLE));
    let mut program = Vec::new();
    let mut buf = [0u8; 4096];
    while program.len() <= MAX_PROGRAM_LEN {
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => program.extend_from_slice(&buf[..n]),
        }
    }
    if program.is_empty() {
        return;
    }
    let text = String::from_utf8_lossy(&program);
    let answer = if is_flowrt_servo(&text) {
        match sim.controller().start_program() {
            Ok(()) => {
                tracing::info!("flowrt_servo started");
                "flowrt_servo started".to_string()
            }
            Err(why) => why,
        }
    } else {
        "program rejected: flowrt-ursim runs only flowrt's servo program (flowrt_runtime::robot_program::SCRIPT)".to_string()
    };
    if answer != "flowrt_servo started" {
        tracing::warn!(answer, "script refused");
        sim.broadcast_text(TextLevel::Error, &answer);
    }
    let _ = writeln!(stream, "{answer}");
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
