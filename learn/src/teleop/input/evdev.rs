//! A SpaceMouse through the Linux input subsystem: `struct input_event` records from a
//! `/dev/input/eventN` node, or from any file or FIFO carrying records in the same layout.
//!
//! ```
//! use flowrt_learn::teleop::input::evdev::{Decoder, RawEvent, EV_ABS, EV_SYN, SYN_REPORT};
//! use flowrt_learn::teleop::input::Event;
//!
//! let mut bytes = Vec::new();
//! bytes.extend(RawEvent::new(EV_ABS, 2, -175).to_bytes()); // push the cap down, half way
//! bytes.extend(RawEvent::new(EV_SYN, SYN_REPORT, 0).to_bytes());
//! let mut decoder = Decoder::new([350.0; 6]);
//! assert_eq!(decoder.push(&bytes), vec![Event::Axes([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])]);
//! ```
//!
//! Axes: the kernel reports the device's own frame (evdev codes 0..=5: x right, y towards the
//! operator, z down, and the rotations about those); the decoder turns it into the frame of
//! [`super::AXES`] by negating y, z, ry and rz ([`EVDEV_TO_AXES`]). spacenavd's table of
//! devices flags every USB 3Dconnexion model `DF_SWAPYZ | DF_INVYZ` (spacenavd src/dev.c,
//! lines 64-84; applied at lines 341-349) to turn that frame into its own x right, y up, z into
//! the screen (libspnav src/util.c lines 53-60 negate z to reach OpenGL's frame).
//!
//! EV_ABS devices (every current HID SpaceMouse) report an axis only when it changes: values
//! are state and persist. EV_REL devices (the old SpaceNavigator, 046d:c626) report deflections
//! as relative events, and the kernel drops relative events of value 0, so a released cap may
//! never say so: a REL axis keeps its last value until the next report, and
//! [`Decoder::release_rel`] (the reader calls it after
//! [`super::InputOptions::rel_release`] without data) returns it to 0.

use std::fs::OpenOptions;
use std::os::fd::{AsRawFd, OwnedFd};
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;
use std::time::{Duration, Instant};

use super::reader::{self, Stream};
use super::{Event, Input, InputError, InputOptions};

/// Size of one 64-bit Linux `struct input_event`: tv_sec i64, tv_usec i64, type u16, code u16,
/// value i32, native endian.
pub const RECORD_BYTES: usize = 24;

/// Event types (linux/input-event-codes.h).
pub const EV_SYN: u16 = 0x00;
pub const EV_KEY: u16 = 0x01;
pub const EV_REL: u16 = 0x02;
pub const EV_ABS: u16 = 0x03;
pub const EV_MSC: u16 = 0x04;
/// The largest event type the kernel defines; anything above is not an input_event stream.
pub const EV_MAX: u16 = 0x1f;
/// EV_SYN codes: the end of one frame of changes, and "the kernel's buffer overflowed".
pub const SYN_REPORT: u16 = 0;
pub const SYN_DROPPED: u16 = 3;
/// EV_KEY code of button 1 (button 2 is `BTN_0 + 1`). 3Dconnexion's HID devices report their
/// buttons from BTN_0 = 256 up (spacenavd src/dev.c lines 448-449: on the SpaceMouse Pro
/// 256 is "menu", 257 "fit"; spacenavd numbers a device's buttons from its lowest key code,
/// src/dev_usb_linux.c lines 132-143 and 316).
pub const BTN_0: u16 = 0x100;
/// Key codes `BTN_0..BTN_0 + BUTTONS` become [`Event::Button`] `0..BUTTONS`; others are ignored.
pub const BUTTONS: u16 = 16;

/// The full scale a SpaceMouse reports (its HID logical range is ±350) where the device does
/// not say (a FIFO, an EV_REL device).
pub const DEFAULT_FULL_SCALE: f64 = 350.0;

/// Sign that turns evdev axis code `i` into component `i` of [`super::AXES`].
pub const EVDEV_TO_AXES: [f64; 6] = [1.0, -1.0, -1.0, 1.0, -1.0, -1.0];

/// One `struct input_event` record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawEvent {
    pub time_s: i64,
    pub time_us: i64,
    pub kind: u16,
    pub code: u16,
    pub value: i32,
}

impl RawEvent {
    /// A record stamped at time 0 (the decoder does not use timestamps beyond checking them).
    pub fn new(kind: u16, code: u16, value: i32) -> Self {
        RawEvent {
            time_s: 0,
            time_us: 0,
            kind,
            code,
            value,
        }
    }

    /// The record's bytes, as the kernel writes them (and as a test feeds a FIFO).
    pub fn to_bytes(&self) -> [u8; RECORD_BYTES] {
        let mut b = [0u8; RECORD_BYTES];
        b[0..8].copy_from_slice(&self.time_s.to_ne_bytes());
        b[8..16].copy_from_slice(&self.time_us.to_ne_bytes());
        b[16..18].copy_from_slice(&self.kind.to_ne_bytes());
        b[18..20].copy_from_slice(&self.code.to_ne_bytes());
        b[20..24].copy_from_slice(&self.value.to_ne_bytes());
        b
    }

    /// Reads one record.
    pub fn from_bytes(b: &[u8; RECORD_BYTES]) -> Self {
        let i64_at = |at: usize| {
            let mut x = [0u8; 8];
            x.copy_from_slice(&b[at..at + 8]);
            i64::from_ne_bytes(x)
        };
        RawEvent {
            time_s: i64_at(0),
            time_us: i64_at(8),
            kind: u16::from_ne_bytes([b[16], b[17]]),
            code: u16::from_ne_bytes([b[18], b[19]]),
            value: i32::from_ne_bytes([b[20], b[21], b[22], b[23]]),
        }
    }

    /// Why this cannot be a record the kernel wrote (a misaligned or foreign stream), if so.
    fn implausible(&self) -> Option<&'static str> {
        if self.kind > EV_MAX {
            Some("event type above EV_MAX")
        } else if self.time_s < 0 || !(0..1_000_000).contains(&self.time_us) {
            Some("timestamp out of range (tv_usec must be 0..1e6, tv_sec >= 0)")
        } else {
            None
        }
    }
}

/// Turns the bytes of an input_event stream into [`Event`]s: pure, no I/O, any split of the
/// bytes gives the same events.
#[derive(Debug, Clone)]
pub struct Decoder {
    full_scale: [f64; 6],
    partial: [u8; RECORD_BYTES],
    partial_len: usize,
    /// Bytes taken so far, to say where a bad record starts.
    offset_bytes: u64,
    /// The latest value of each evdev axis, in counts.
    raw: [i32; 6],
    /// Which axes were last set by EV_REL (and so need [`Decoder::release_rel`]).
    from_rel: [bool; 6],
    /// The axes last sent, in the [`super::AXES`] frame.
    sent: [f64; 6],
    /// After SYN_DROPPED: ignore records up to the next SYN_REPORT (the kernel's rule).
    dropping: bool,
    /// A Lost was returned; nothing more decodes.
    dead: bool,
}

impl Decoder {
    /// A decoder normalising evdev axis `i` by `full_scale[i]` counts (a value that is not
    /// positive and finite falls back to [`DEFAULT_FULL_SCALE`]).
    pub fn new(full_scale: [f64; 6]) -> Self {
        let full_scale = full_scale.map(|s| {
            if s.is_finite() && s > 0.0 {
                s
            } else {
                DEFAULT_FULL_SCALE
            }
        });
        Decoder {
            full_scale,
            partial: [0; RECORD_BYTES],
            partial_len: 0,
            offset_bytes: 0,
            raw: [0; 6],
            from_rel: [false; 6],
            sent: [0.0; 6],
            dropping: false,
            dead: false,
        }
    }

    /// Decodes `bytes`: an [`Event::Axes`] per SYN_REPORT that changed an axis, a
    /// [`Event::Button`] per key press or release of BTN_0.., and an [`Event::Lost`] (the last
    /// thing ever returned) at a record no kernel would write.
    pub fn push(&mut self, mut bytes: &[u8]) -> Vec<Event> {
        let mut out = Vec::new();
        while !self.dead && !bytes.is_empty() {
            let take = (RECORD_BYTES - self.partial_len).min(bytes.len());
            self.partial[self.partial_len..self.partial_len + take].copy_from_slice(&bytes[..take]);
            self.partial_len += take;
            bytes = &bytes[take..];
            if self.partial_len == RECORD_BYTES {
                self.partial_len = 0;
                let record = RawEvent::from_bytes(&self.partial);
                self.record(record, &mut out);
                self.offset_bytes += RECORD_BYTES as u64;
            }
        }
        out
    }

    /// Returns every axis last set by an EV_REL event to 0: an [`Event::Axes`] if that changed
    /// anything.
    pub fn release_rel(&mut self) -> Option<Event> {
        if self.dead || !self.from_rel.iter().any(|&r| r) {
            return None;
        }
        for i in 0..6 {
            if self.from_rel[i] {
                self.raw[i] = 0;
                self.from_rel[i] = false;
            }
        }
        self.changed_axes()
    }

    /// Whether an axis set by EV_REL is away from 0 (so [`Decoder::release_rel`] would act).
    pub fn rel_active(&self) -> bool {
        (0..6).any(|i| self.from_rel[i] && self.raw[i] != 0)
    }

    /// Why the stream is over, at its end of file: "stream ended", or that it stopped inside a
    /// record.
    pub fn finish(&self) -> String {
        if self.partial_len == 0 {
            "stream ended".to_string()
        } else {
            format!(
                "stream ended inside a record ({} of {RECORD_BYTES} bytes at byte {}): not a \
                 stream of 64-bit struct input_event records",
                self.partial_len, self.offset_bytes
            )
        }
    }

    fn record(&mut self, r: RawEvent, out: &mut Vec<Event>) {
        if let Some(why) = r.implausible() {
            self.dead = true;
            out.push(Event::Lost(format!(
                "malformed input_event at byte {} (type {:#x}, code {:#x}, tv_usec {}): {why}; \
                 expected 24-byte 64-bit struct input_event records",
                self.offset_bytes, r.kind, r.code, r.time_us
            )));
            return;
        }
        if self.dropping {
            if r.kind == EV_SYN && r.code == SYN_REPORT {
                self.dropping = false;
            }
            return;
        }
        match (r.kind, r.code) {
            (EV_SYN, SYN_REPORT) => out.extend(self.changed_axes()),
            (EV_SYN, SYN_DROPPED) => self.dropping = true,
            (EV_ABS | EV_REL, code) if code < 6 => {
                self.raw[code as usize] = r.value;
                self.from_rel[code as usize] = r.kind == EV_REL;
            }
            (EV_KEY, code) if (BTN_0..BTN_0 + BUTTONS).contains(&code) => {
                // 2 is auto-repeat: not a change.
                if r.value == 0 || r.value == 1 {
                    // As spacenavd does (src/event.c lines 230-234), motion pending in this
                    // frame goes out before the button.
                    out.extend(self.changed_axes());
                    out.push(Event::Button {
                        index: (code - BTN_0) as u8,
                        pressed: r.value == 1,
                    });
                }
            }
            // Other axes, keys, EV_MSC (the SpaceMouse Enterprise sends one with every button,
            // spacenavd src/dev_usb_linux.c lines 327-331), LEDs: nothing to do.
            _ => {}
        }
    }

    /// The axes in the [`super::AXES`] frame, if they differ from those last sent.
    fn changed_axes(&mut self) -> Option<Event> {
        let axes: [f64; 6] = std::array::from_fn(|i| {
            (self.raw[i] as f64 / self.full_scale[i]).clamp(-1.0, 1.0) * EVDEV_TO_AXES[i] + 0.0
        });
        if axes == self.sent {
            return None;
        }
        self.sent = axes;
        Some(Event::Axes(axes))
    }
}

/// The reader's side of a [`Decoder`].
struct EvdevStream {
    decoder: Decoder,
    rel_release: Duration,
    last_data: Instant,
}

impl Stream for EvdevStream {
    fn bytes(&mut self, bytes: &[u8], now: Instant, out: &mut Vec<Event>) {
        self.last_data = now;
        out.extend(self.decoder.push(bytes));
    }

    fn tick(&mut self, now: Instant, out: &mut Vec<Event>) {
        if self.decoder.rel_active() && now.duration_since(self.last_data) >= self.rel_release {
            out.extend(self.decoder.release_rel());
        }
    }

    fn deadline(&self) -> Option<Instant> {
        self.decoder
            .rel_active()
            .then(|| self.last_data + self.rel_release)
    }

    fn end(&mut self) -> String {
        self.decoder.finish()
    }
}

/// Opens `path`, an evdev node (`/dev/input/eventN`) or a file or FIFO of input_event records,
/// and starts reading it.
///
/// On a character device it asks the kernel for the name (EVIOCGNAME) and each axis's range
/// (EVIOCGABS, unless [`InputOptions::full_scale_counts`] is set), and grabs the device
/// (EVIOCGRAB) if [`InputOptions::grab`], so the desktop does not also act on it.
pub fn open(path: &Path, options: &InputOptions) -> Result<Input, InputError> {
    options.check()?;
    let file = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_CLOEXEC)
        .open(path)
        .map_err(|e| InputError::from_open(path.to_path_buf(), e))?;
    let file_type = file
        .metadata()
        .map_err(|source| InputError::Open {
            path: path.to_path_buf(),
            source,
        })?
        .file_type();
    let fd = OwnedFd::from(file);
    let default_scale = options.full_scale_counts.unwrap_or(DEFAULT_FULL_SCALE);
    let mut full_scale = [default_scale; 6];
    let name;
    if file_type.is_char_device() {
        let device = device_name(&fd).unwrap_or_else(|| "evdev device".to_string());
        name = format!("{device} ({})", path.display());
        if options.full_scale_counts.is_none() {
            for (axis, scale) in full_scale.iter_mut().enumerate() {
                if let Some(s) = abs_full_scale(&fd, axis) {
                    *scale = s;
                }
            }
        }
        if options.grab {
            grab(&fd).map_err(|e| match e.raw_os_error() {
                Some(libc::ENOTTY) | Some(libc::EINVAL) => InputError::Open {
                    path: path.to_path_buf(),
                    source: std::io::Error::other(format!("not an evdev device (EVIOCGRAB: {e})")),
                },
                _ => InputError::from_open(path.to_path_buf(), e),
            })?;
        }
    } else {
        name = format!("input_event stream ({})", path.display());
    }
    let stream = EvdevStream {
        decoder: Decoder::new(full_scale),
        rel_release: options.rel_release,
        last_data: Instant::now(),
    };
    reader::spawn(name, fd, Box::new(stream), options.poll_interval)
}

// ioctl numbers of linux/input.h: _IOC(dir, 'E', nr, size) = dir << 30 | size << 16 | 'E' << 8 | nr.
const IOC_WRITE: u64 = 1;
const IOC_READ: u64 = 2;
const fn ioc(dir: u64, nr: u64, size: u64) -> u64 {
    dir << 30 | size << 16 | (b'E' as u64) << 8 | nr
}
const NAME_BYTES: usize = 256;
/// EVIOCGNAME(len): the device's name.
const EVIOCGNAME: u64 = ioc(IOC_READ, 0x06, NAME_BYTES as u64);
/// EVIOCGABS(axis): `struct input_absinfo` (value, minimum, maximum, fuzz, flat, resolution).
const fn eviocgabs(axis: u64) -> u64 {
    ioc(IOC_READ, 0x40 + axis, 24)
}
/// EVIOCGRAB: exclusive access (int argument).
const EVIOCGRAB: u64 = ioc(IOC_WRITE, 0x90, 4);

fn device_name(fd: &OwnedFd) -> Option<String> {
    let mut buf = [0u8; NAME_BYTES];
    // SAFETY: EVIOCGNAME writes at most NAME_BYTES bytes (encoded in the request) into `buf`.
    let n = unsafe { libc::ioctl(fd.as_raw_fd(), EVIOCGNAME as _, buf.as_mut_ptr()) };
    if n <= 0 {
        return None;
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    let name = String::from_utf8_lossy(&buf[..end]).trim().to_string();
    (!name.is_empty()).then_some(name)
}

/// The larger magnitude of an EV_ABS axis's range, if the device has that axis.
fn abs_full_scale(fd: &OwnedFd, axis: usize) -> Option<f64> {
    let mut info = [0i32; 6];
    // SAFETY: EVIOCGABS writes one 24-byte struct input_absinfo, the size of `info`.
    let r = unsafe {
        libc::ioctl(
            fd.as_raw_fd(),
            eviocgabs(axis as u64) as _,
            info.as_mut_ptr(),
        )
    };
    let (min, max) = (info[1] as f64, info[2] as f64);
    (r == 0 && max > min)
        .then(|| min.abs().max(max.abs()))
        .filter(|s| *s > 0.0)
}

fn grab(fd: &OwnedFd) -> std::io::Result<()> {
    let on: libc::c_int = 1;
    // SAFETY: EVIOCGRAB takes its argument by value (an int); nothing is written.
    let r = unsafe { libc::ioctl(fd.as_raw_fd(), EVIOCGRAB as _, on as libc::c_long) };
    if r < 0 {
        Err(std::io::Error::last_os_error())
    } else {
        Ok(())
    }
}

#[cfg(test)]
mod tests;
