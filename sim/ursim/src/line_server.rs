//! The text protocols (dashboard, control channel): one command line in, one answer line out,
//! with lines bounded so a peer that never sends a newline cannot exhaust memory.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;

/// Longer lines are not commands: the connection is closed.
const MAX_LINE: u64 = 4096;

/// What to do after answering a line.
pub enum After {
    Continue,
    Close,
}

/// Writes one line in a single segment: with Nagle's algorithm on, a line written in two pieces
/// waits for the peer's delayed ACK (40 ms on Linux), which made every poll of the control
/// channel take 48 ms.
fn send_line(writer: &mut TcpStream, line: &str) -> std::io::Result<()> {
    let mut bytes = Vec::with_capacity(line.len() + 1);
    bytes.extend_from_slice(line.as_bytes());
    bytes.push(b'\n');
    writer.write_all(&bytes)
}

/// Writes `greeting` (if any), then answers each line with `answer` until the peer leaves.
pub fn serve(
    stream: TcpStream,
    greeting: Option<&str>,
    mut answer: impl FnMut(&str) -> (String, After),
) {
    let _ = stream.set_nodelay(true);
    let Ok(mut writer) = stream.try_clone() else {
        return;
    };
    if let Some(g) = greeting
        && send_line(&mut writer, g).is_err()
    {
        return;
    }
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    loop {
        line.clear();
        match reader.by_ref().take(MAX_LINE).read_line(&mut line) {
            Ok(0) | Err(_) => return,
            Ok(_) if !line.ends_with('\n') && line.len() as u64 >= MAX_LINE => {
                let _ = send_line(
                    &mut writer,
                    &format!("error: line longer than {MAX_LINE} bytes"),
                );
                return;
            }
            Ok(_) => {}
        }
        let (reply, after) = answer(line.trim());
        if send_line(&mut writer, &reply).is_err() || matches!(after, After::Close) {
            return;
        }
    }
}
