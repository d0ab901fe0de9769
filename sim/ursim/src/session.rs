//! One RTDE client's session: its recipes, whether it streams, and its outgoing packages held
//! back by the injected delay. A leaf: the shared state holds sessions, the server fills them.

use std::io::Write;
use std::net::{Shutdown, TcpStream};
use std::sync::Mutex;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use flowrt_runtime::rtde::{MAX_PACKAGE_LEN, Message, Recipe, TextLevel, encode};

use super::outputs::Source;
use super::registers::Register;

/// What holds a package back before it goes out (the injected delay and jitter).
pub trait Delay {
    /// The delay of the next package.
    fn next_delay(&self) -> Duration;
}

/// One package on its way out, held back until `due` (injected delay).
pub struct Outgoing {
    pub due: Instant,
    pub bytes: Vec<u8>,
}

/// An output recipe and where each of its fields comes from.
pub struct OutputRecipe {
    pub recipe: Recipe,
    pub sources: Vec<Source>,
    /// Sent every this many controller periods (500 Hz / 125 Hz = 4 ...).
    pub every_ticks: u64,
}

pub struct InputRecipe {
    pub recipe: Recipe,
    /// `None` for inputs the simulator accepts but does not model (digital and analog outputs).
    pub targets: Vec<Option<Input>>,
}

/// Where an input field's value goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Input {
    Register(Register),
    /// `speed_slider_mask`: bit 0 set means "set the slider to `speed_slider_fraction`".
    SpeedSliderMask,
    /// `speed_slider_fraction`.
    SpeedSliderFraction,
}

impl Input {
    /// The modelled input called `name`, if it is one.
    pub fn resolve(name: &str) -> Option<Input> {
        match name {
            "speed_slider_mask" => Some(Input::SpeedSliderMask),
            "speed_slider_fraction" => Some(Input::SpeedSliderFraction),
            _ => super::registers::parse_register(name).map(|(_, r)| Input::Register(r)),
        }
    }
}

#[derive(Default)]
pub struct SessionState {
    pub started: bool,
    pub outputs: Vec<OutputRecipe>,
    pub inputs: Vec<InputRecipe>,
}

/// One connected client, shared by its reader thread, its writer thread and the clock.
pub struct Session {
    pub id: u64,
    pub stream: TcpStream,
    pub tx: Mutex<mpsc::Sender<Outgoing>>,
    pub state: Mutex<SessionState>,
}

impl Session {
    /// Queues `bytes` behind the injected delay.
    pub fn send(&self, delay: &impl Delay, bytes: Vec<u8>) {
        let due = Instant::now() + delay.next_delay();
        if let Ok(tx) = self.tx.lock() {
            // A closed channel means the writer is gone and the session is ending anyway.
            let _ = tx.send(Outgoing { due, bytes });
        }
    }

    pub fn close(&self) {
        let _ = self.stream.shutdown(Shutdown::Both);
    }

    pub fn reply(&self, delay: &impl Delay, msg: &Message<'_>) {
        let mut buf = vec![0u8; MAX_PACKAGE_LEN];
        match encode(msg, &mut buf) {
            Ok(n) => {
                buf.truncate(n);
                self.send(delay, buf);
            }
            Err(e) => tracing::error!(session = self.id, error = %e, "cannot encode a reply"),
        }
    }

    pub fn text_message(&self, delay: &impl Delay, level: TextLevel, message: &str) {
        let mut end = message.len().min(255);
        while !message.is_char_boundary(end) {
            end -= 1;
        }
        let message = &message[..end];
        self.reply(
            delay,
            &Message::Text {
                message,
                source: "flowrt-ursim",
                level: level as u8,
            },
        );
    }
}

/// Sends the queued packages, each once it is due, until every sender is gone.
pub fn write_loop(mut stream: TcpStream, rx: mpsc::Receiver<Outgoing>) {
    for out in rx {
        let now = Instant::now();
        if out.due > now {
            std::thread::sleep(out.due - now);
        }
        if stream.write_all(&out.bytes).is_err() {
            let _ = stream.shutdown(Shutdown::Both);
            return;
        }
    }
}
