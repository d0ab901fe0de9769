//! The terminal's keys as a 6-DoF velocity device, for teleoperating without a SpaceMouse.
//!
//! ```
//! use std::time::{Duration, Instant};
//! use flowrt_learn::teleop::input::keyboard::Keys;
//! use flowrt_learn::teleop::input::Event;
//!
//! let mut keys = Keys::new(Duration::from_millis(700), Duration::from_millis(150));
//! let t0 = Instant::now();
//! assert_eq!(keys.byte(b'w', t0), vec![Event::Axes([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])]);
//! assert_eq!(keys.tick(t0 + Duration::from_millis(700)), Some(Event::Axes([0.0; 6])));
//! ```
//!
//! A terminal reports key presses, never releases: a held key is one press, then after the
//! auto-repeat delay (250 to 660 ms by desktop) a repeat every 30 to 40 ms. So a press drives
//! its axis at ±1 for [`super::InputOptions::key_hold`] (longer than the repeat delay, so
//! holding a key moves without a gap), and each repeat of the same key renews it for only
//! [`super::InputOptions::key_repeat_hold`] (longer than the repeat interval): holding moves
//! continuously, and letting go stops within the short window once repeats have begun. A tap
//! moves for the long window. The terminal repeats only the last key pressed, so holding two
//! keys drives only the last one after the first window.
//!
//! Raw mode ([`open`]): no line buffering, no echo, no signals (Ctrl-C arrives as a byte and
//! becomes [`Command::Quit`], so the caller must honour Quit), output processing left on so the
//! caller's status lines still print. The previous terminal settings return when the reader
//! ends, before dropping the [`Input`] returns.

use std::os::fd::{AsRawFd, OwnedFd};
use std::time::{Duration, Instant};

use super::reader::{self, Stream};
use super::{Command, Event, Input, InputError, InputOptions};

/// What a key does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KeyAction {
    /// Drive component `axis` of [`super::AXES`] at `sign` (±1).
    Axis {
        axis: usize,
        sign: f64,
    },
    /// Press and release button `index` (0 toggles the gripper, 1 starts or stops an episode).
    Button(u8),
    Command(Command),
}

/// One key of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    /// The byte the terminal sends (letters also work in upper case).
    pub byte: u8,
    /// How a help line names the key.
    pub label: &'static str,
    pub action: KeyAction,
    /// What it does, for the help line.
    pub what: &'static str,
}

const fn axis(byte: u8, label: &'static str, axis: usize, sign: f64, what: &'static str) -> Key {
    Key {
        byte,
        label,
        action: KeyAction::Axis { axis, sign },
        what,
    }
}

/// The key table, in the order a help screen lists it. Translation keys sit under the left
/// hand (w/s forward and back, a/d left and right, r/f up and down), rotations under the right
/// (i/k tilt, j/l twist, u/o roll), in the frame of [`super::AXES`].
pub const KEYS: &[Key] = &[
    axis(b'w', "w", 1, 1.0, "forward (+ty)"),
    axis(b's', "s", 1, -1.0, "back (-ty)"),
    axis(b'a', "a", 0, -1.0, "left (-tx)"),
    axis(b'd', "d", 0, 1.0, "right (+tx)"),
    axis(b'r', "r", 2, 1.0, "up (+tz)"),
    axis(b'f', "f", 2, -1.0, "down (-tz)"),
    axis(b'i', "i", 3, -1.0, "tilt forward (-rx)"),
    axis(b'k', "k", 3, 1.0, "tilt back (+rx)"),
    axis(b'j', "j", 5, 1.0, "twist left (+rz)"),
    axis(b'l', "l", 5, -1.0, "twist right (-rz)"),
    axis(b'u', "u", 4, -1.0, "roll left (-ry)"),
    axis(b'o', "o", 4, 1.0, "roll right (+ry)"),
    Key {
        byte: b' ',
        label: "space",
        action: KeyAction::Button(0),
        what: "gripper (button 1)",
    },
    Key {
        byte: b'\r',
        label: "enter",
        action: KeyAction::Button(1),
        what: "start/stop episode (button 2)",
    },
    Key {
        byte: b'x',
        label: "x",
        action: KeyAction::Command(Command::Discard),
        what: "discard last episode",
    },
    Key {
        byte: b'q',
        label: "q",
        action: KeyAction::Command(Command::Quit),
        what: "quit",
    },
    Key {
        byte: 0x03,
        label: "ctrl-c",
        action: KeyAction::Command(Command::Quit),
        what: "quit",
    },
];

/// Bytes that also quit: Ctrl-D and Ctrl-\ (raw mode turns them into plain bytes too).
const QUIT_BYTES: [u8; 2] = [0x04, 0x1c];

/// The key table as one line per key, for a help screen.
pub fn help() -> String {
    KEYS.iter()
        .map(|k| format!("{:>6}  {}\n", k.label, k.what))
        .collect()
}

/// The action of byte `b`, if any (`\n` is Enter too; letters in either case).
pub fn action(b: u8) -> Option<KeyAction> {
    let b = match b {
        b'\n' => b'\r',
        b => b.to_ascii_lowercase(),
    };
    if QUIT_BYTES.contains(&b) {
        return Some(KeyAction::Command(Command::Quit));
    }
    KEYS.iter().find(|k| k.byte == b).map(|k| k.action)
}

/// Escape sequences (arrow and function keys) are skipped whole, so their letters move nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Escape {
    None,
    /// After ESC.
    Started,
    /// Inside `ESC [` or `ESC O`, up to a final byte 0x40..=0x7e.
    Sequence,
}

/// The keyboard's state: which axes are driven and until when. Pure: time comes in.
#[derive(Debug, Clone)]
pub struct Keys {
    hold: Duration,
    repeat_hold: Duration,
    axes: [f64; 6],
    until: [Option<Instant>; 6],
    /// The last axis key, to tell a repeat from a new press.
    last: Option<u8>,
    escape: Escape,
    after_cr: bool,
}

impl Keys {
    /// `hold`: how long a press drives its axis; `repeat_hold`: how long a repeat renews it.
    pub fn new(hold: Duration, repeat_hold: Duration) -> Self {
        Keys {
            hold,
            repeat_hold,
            axes: [0.0; 6],
            until: [None; 6],
            last: None,
            escape: Escape::None,
            after_cr: false,
        }
    }

    /// The events byte `b`, arriving at `now`, makes.
    pub fn byte(&mut self, b: u8, now: Instant) -> Vec<Event> {
        let mut out = Vec::new();
        let after_cr = std::mem::replace(&mut self.after_cr, b == b'\r');
        match self.escape {
            Escape::Started if b == b'[' || b == b'O' => {
                self.escape = Escape::Sequence;
                return out;
            }
            Escape::Sequence => {
                if (0x40..=0x7e).contains(&b) {
                    self.escape = Escape::None;
                }
                return out;
            }
            _ => self.escape = Escape::None,
        }
        if b == 0x1b {
            self.escape = Escape::Started;
            return out;
        }
        if b == b'\n' && after_cr {
            return out; // the \n of a \r\n
        }
        match action(b) {
            Some(KeyAction::Axis { axis, sign }) => {
                let key = b.to_ascii_lowercase();
                let repeat = self.last == Some(key) && self.until[axis].is_some_and(|t| now < t);
                self.last = Some(key);
                self.until[axis] = Some(now + if repeat { self.repeat_hold } else { self.hold });
                if self.axes[axis] != sign {
                    self.axes[axis] = sign;
                    out.push(Event::Axes(self.axes));
                }
            }
            Some(KeyAction::Button(index)) => {
                out.push(Event::Button {
                    index,
                    pressed: true,
                });
                out.push(Event::Button {
                    index,
                    pressed: false,
                });
            }
            Some(KeyAction::Command(c)) => out.push(Event::Command(c)),
            None => {}
        }
        out
    }

    /// Stops the axes whose window has passed at `now`: an [`Event::Axes`] if any stopped.
    pub fn tick(&mut self, now: Instant) -> Option<Event> {
        let mut changed = false;
        for i in 0..6 {
            if self.until[i].is_some_and(|t| now >= t) {
                self.until[i] = None;
                self.axes[i] = 0.0;
                changed = true;
            }
        }
        changed.then_some(Event::Axes(self.axes))
    }

    /// When the next axis stops, if one is moving.
    pub fn deadline(&self) -> Option<Instant> {
        self.until.iter().flatten().min().copied()
    }
}

/// The terminal settings to put back, held by the reader thread.
struct RawMode {
    fd: libc::c_int,
    saved: libc::termios,
}

impl RawMode {
    /// Raw mode on `fd` if it is a terminal (None if it is not: a pipe of keys works as is).
    fn enter(fd: &OwnedFd, device: &str) -> Result<Option<RawMode>, InputError> {
        let fd = fd.as_raw_fd();
        let err = |what| InputError::Terminal {
            device: device.to_string(),
            what,
            source: std::io::Error::last_os_error(),
        };
        // SAFETY: isatty only inspects the descriptor.
        if unsafe { libc::isatty(fd) } != 1 {
            return Ok(None);
        }
        // SAFETY: termios is plain data; tcgetattr fills it.
        let mut saved: libc::termios = unsafe { std::mem::zeroed() };
        // SAFETY: `saved` is a valid termios to write.
        if unsafe { libc::tcgetattr(fd, &mut saved) } != 0 {
            return Err(err("tcgetattr"));
        }
        let mut raw = saved;
        raw.c_lflag &= !(libc::ICANON | libc::ECHO | libc::ISIG | libc::IEXTEN);
        raw.c_iflag &= !(libc::IXON | libc::ICRNL | libc::INLCR);
        raw.c_cc[libc::VMIN] = 1;
        raw.c_cc[libc::VTIME] = 0;
        // SAFETY: `raw` is a valid termios.
        if unsafe { libc::tcsetattr(fd, libc::TCSANOW, &raw) } != 0 {
            return Err(err("tcsetattr"));
        }
        Ok(Some(RawMode { fd, saved }))
    }
}

impl Drop for RawMode {
    fn drop(&mut self) {
        // SAFETY: `saved` came from tcgetattr on this fd, which the reader still owns.
        unsafe { libc::tcsetattr(self.fd, libc::TCSANOW, &self.saved) };
    }
}

struct KeyboardStream {
    keys: Keys,
    /// Restores the terminal when the reader drops its stream, which it does before closing
    /// the fd.
    _raw: Option<RawMode>,
}

impl Stream for KeyboardStream {
    fn bytes(&mut self, bytes: &[u8], now: Instant, out: &mut Vec<Event>) {
        for &b in bytes {
            out.extend(self.keys.byte(b, now));
        }
    }

    fn tick(&mut self, now: Instant, out: &mut Vec<Event>) {
        out.extend(self.keys.tick(now));
    }

    fn deadline(&self) -> Option<Instant> {
        self.keys.deadline()
    }

    fn end(&mut self) -> String {
        "the terminal closed (end of input)".to_string()
    }
}

/// Reads keys from `tty` (a terminal, put in raw mode until the reader ends; or a pipe), named
/// `device` in [`Input::name`] and errors, e.g. "stdin".
pub fn open(tty: OwnedFd, device: &str, options: &InputOptions) -> Result<Input, InputError> {
    options.check()?;
    let raw = RawMode::enter(&tty, device)?;
    let stream = KeyboardStream {
        keys: Keys::new(options.key_hold, options.key_repeat_hold),
        _raw: raw,
    };
    let name = format!("keyboard ({device})");
    reader::spawn(name, tty, Box::new(stream), options.poll_interval)
}

/// Reads keys from this process's standard input (a duplicate of fd 0, so stdin stays open).
pub fn open_stdin(options: &InputOptions) -> Result<Input, InputError> {
    use std::os::fd::AsFd;
    let fd = std::io::stdin()
        .as_fd()
        .try_clone_to_owned()
        .map_err(|source| InputError::Terminal {
            device: "stdin".to_string(),
            what: "dup",
            source,
        })?;
    open(fd, "stdin", options)
}

#[cfg(test)]
mod tests;
