//! A SpaceMouse through spacenavd, the free 6-DoF driver: a client of its AF_UNIX socket, for
//! when spacenavd already owns (and grabs) the device.
//!
//! ```
//! use flowrt_learn::teleop::input::spacenav::{Decoder, UEV_PRESS};
//! use flowrt_learn::teleop::input::Event;
//!
//! let press: Vec<u8> = [UEV_PRESS, 1, 1, 0, 0, 0, 0, 0].iter().flat_map(|w| w.to_ne_bytes()).collect();
//! assert_eq!(Decoder::new(500.0).push(&press), vec![Event::button(1, true)]);
//! ```
//!
//! The protocol used is spacenavd's original one ("v0"), which is what a client speaks until it
//! sends a protocol-change request: a new client starts at `proto = 0` with the motion and
//! button events selected (spacenavd src/client.c lines 63-66), the daemon writes every event
//! as 8 native-endian `int32` (src/proto_unix.c lines 102-171): `[0, x, y, z, rx, ry, rz,
//! period_ms]` for motion, `[1 or 2, button, pressed, 0...]` for a press or release (the
//! numbering of src/proto.h lines 15-25). A v0 client's writes would be read as a sensitivity
//! float (src/proto_unix.c lines 244-248), so this client writes nothing: libspnav's handshake
//! (libspnav src/spnav.c lines 155-166) is what moves a client to v1, and skipping it keeps v0.
//!
//! Motion values are spacenavd's per-axis state (it keeps each axis's last value,
//! src/event.c line 198) scaled by its sensitivity (default 1, src/cfgfile.c line 88): an
//! EV_ABS device's range is mapped onto ±500 (src/dev_usb_linux.c lines 39-41, 261-269), an
//! EV_REL device's counts pass through (±350 on a SpaceNavigator), hence
//! [`DEFAULT_FULL_SCALE`] 500. The frame is spacenavd's (x right, y up, z away from the
//! operator, libspnav src/util.c lines 53-60) unless spnavrc remaps axes;
//! [`SPNAV_TO_AXES`] turns it into [`super::AXES`].

use std::os::fd::OwnedFd;
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::Instant;

use super::reader::{self, Stream};
use super::{Event, Input, InputError, InputOptions};

/// Where spacenavd listens (spacenavd src/spnavd.h line 30; libspnav src/spnav.c line 44).
pub const DEFAULT_SOCKET: &str = "/var/run/spnav.sock";
/// Bytes of one event: 8 × int32.
pub const EVENT_BYTES: usize = 32;
/// Event types of the original protocol (spacenavd src/proto.h lines 15-25).
pub const UEV_MOTION: i32 = 0;
pub const UEV_PRESS: i32 = 1;
pub const UEV_RELEASE: i32 = 2;
/// Full scale of spacenavd's motion values for a current (EV_ABS) SpaceMouse.
pub const DEFAULT_FULL_SCALE: f64 = 500.0;
/// Component `i` of [`super::AXES`] is spacenavd's motion value `SPNAV_TO_AXES[i]`: its y (up)
/// and z (away) swap places, and so do ry and rz; no sign changes (spacenavd's own frame is
/// the evdev frame with y, z swapped and negated, spacenavd src/dev.c lines 341-349).
pub const SPNAV_TO_AXES: [usize; 6] = [0, 2, 1, 3, 5, 4];

/// Turns the bytes spacenavd sends into [`Event`]s: pure, any split gives the same events.
#[derive(Debug, Clone)]
pub struct Decoder {
    full_scale: f64,
    partial: [u8; EVENT_BYTES],
    partial_len: usize,
    sent: [f64; 6],
}

impl Decoder {
    /// A decoder normalising by `full_scale` (not positive and finite: [`DEFAULT_FULL_SCALE`]).
    pub fn new(full_scale: f64) -> Self {
        let full_scale = if full_scale.is_finite() && full_scale > 0.0 {
            full_scale
        } else {
            DEFAULT_FULL_SCALE
        };
        Decoder {
            full_scale,
            partial: [0; EVENT_BYTES],
            partial_len: 0,
            sent: [0.0; 6],
        }
    }

    /// Decodes `bytes`: an [`Event::Axes`] per motion event that changed an axis, an
    /// [`Event::Button`] per press or release. Other event types (device, configuration and
    /// raw events go only to v1 clients) are skipped, as libspnav does (src/spnav.c lines
    /// 408-410).
    pub fn push(&mut self, mut bytes: &[u8]) -> Vec<Event> {
        let mut out = Vec::new();
        while !bytes.is_empty() {
            let take = (EVENT_BYTES - self.partial_len).min(bytes.len());
            self.partial[self.partial_len..self.partial_len + take].copy_from_slice(&bytes[..take]);
            self.partial_len += take;
            bytes = &bytes[take..];
            if self.partial_len == EVENT_BYTES {
                self.partial_len = 0;
                let words: [i32; 8] = std::array::from_fn(|i| {
                    let b = &self.partial[i * 4..i * 4 + 4];
                    i32::from_ne_bytes([b[0], b[1], b[2], b[3]])
                });
                out.extend(self.event(words));
            }
        }
        out
    }

    /// Why the connection is over, at its end of file.
    pub fn finish(&self) -> String {
        if self.partial_len == 0 {
            "spacenavd closed the connection".to_string()
        } else {
            format!(
                "spacenavd closed the connection inside an event ({} of {EVENT_BYTES} bytes)",
                self.partial_len
            )
        }
    }

    fn event(&mut self, words: [i32; 8]) -> Option<Event> {
        match words[0] {
            UEV_MOTION => {
                let axes: [f64; 6] = std::array::from_fn(|i| {
                    (words[1 + SPNAV_TO_AXES[i]] as f64 / self.full_scale).clamp(-1.0, 1.0)
                });
                if axes == self.sent {
                    return None;
                }
                self.sent = axes;
                Some(Event::Axes(axes))
            }
            UEV_PRESS | UEV_RELEASE => {
                let index = u8::try_from(words[1]).ok()?;
                Some(Event::Button {
                    index,
                    pressed: words[0] == UEV_PRESS,
                })
            }
            _ => None,
        }
    }
}

struct SpacenavStream(Decoder);

impl Stream for SpacenavStream {
    fn bytes(&mut self, bytes: &[u8], _now: Instant, out: &mut Vec<Event>) {
        out.extend(self.0.push(bytes));
    }

    fn end(&mut self) -> String {
        self.0.finish()
    }
}

/// Connects to spacenavd at `socket` and starts reading its events.
pub fn open(socket: &Path, options: &InputOptions) -> Result<Input, InputError> {
    options.check()?;
    let unavailable = |source| InputError::SpacenavUnavailable {
        path: socket.to_path_buf(),
        source,
    };
    let stream = UnixStream::connect(socket).map_err(unavailable)?;
    stream.set_nonblocking(true).map_err(unavailable)?;
    let name = format!("spacenavd ({})", socket.display());
    let decoder = SpacenavStream(Decoder::new(options.spacenav_full_scale));
    reader::spawn(
        name,
        OwnedFd::from(stream),
        Box::new(decoder),
        options.poll_interval,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::io::{Read, Write};
    use std::os::unix::net::UnixListener;
    use std::time::Duration;

    fn bytes(words: [i32; 8]) -> Vec<u8> {
        words.iter().flat_map(|w| w.to_ne_bytes()).collect()
    }

    #[test]
    fn motion_is_normalised_into_the_axes_frame() {
        let mut d = Decoder::new(500.0);
        let motion = bytes([UEV_MOTION, 250, 500, -1000, 50, 100, -150, 16]);
        // spacenavd's y (up) is our z, its z (away) our y; ry and rz swap likewise.
        assert_eq!(
            d.push(&motion),
            vec![Event::Axes([0.5, -1.0, 1.0, 0.1, -0.3, 0.2])]
        );
        assert_eq!(d.push(&motion), vec![], "an unchanged repeat is not sent");
        let mut unknown = bytes([3, 0, 1, 6, 0x256f, 0xc635, 0, 0]);
        unknown.extend(bytes([-7, 1, 2, 3, 4, 5, 6, 7]));
        unknown.extend(bytes([UEV_RELEASE, 300, 0, 0, 0, 0, 0, 0])); // no such button index
        unknown.extend(bytes([UEV_RELEASE, 0, 0, 0, 0, 0, 0, 0]));
        assert_eq!(d.push(&unknown), vec![Event::button(0, false)]);
    }

    #[test]
    fn a_partial_event_at_the_end_is_reported() {
        let mut d = Decoder::new(500.0);
        d.push(&bytes([UEV_MOTION, 1, 2, 3, 4, 5, 6, 7])[..20]);
        assert!(d.finish().contains("20 of 32 bytes"), "{}", d.finish());
    }

    #[test]
    fn talks_to_a_fake_spacenavd_without_writing_to_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("spnav.sock");
        let listener = UnixListener::bind(&path).unwrap();
        let daemon = std::thread::spawn(move || {
            let (mut client, _) = listener.accept().unwrap();
            let mut wire = bytes([UEV_MOTION, 0, 0, 500, 0, 0, 0, 8]);
            wire.extend(bytes([UEV_PRESS, 0, 1, 0, 0, 0, 0, 0]));
            client.write_all(&wire[..40]).unwrap();
            std::thread::sleep(Duration::from_millis(30));
            client.write_all(&wire[40..]).unwrap();
            // A v0 client sends nothing; v1's handshake would show up here.
            client
                .set_read_timeout(Some(Duration::from_millis(200)))
                .unwrap();
            let mut got = [0u8; 4];
            let read = client.read(&mut got);
            assert!(matches!(read, Err(_) | Ok(0)), "the client wrote {read:?}");
        });
        let input = open(&path, &InputOptions::default()).unwrap();
        assert_eq!(input.name(), format!("spacenavd ({})", path.display()));
        let timeout = Duration::from_secs(5);
        assert_eq!(
            input.recv_timeout(timeout).unwrap(),
            Some(Event::Axes([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
        );
        assert_eq!(
            input.recv_timeout(timeout).unwrap(),
            Some(Event::button(0, true))
        );
        daemon.join().unwrap();
        let Some(Event::Lost(why)) = input.recv_timeout(timeout).unwrap() else {
            panic!()
        };
        assert!(
            why.contains("spnav.sock") && why.contains("closed the connection"),
            "{why}"
        );
    }

    #[test]
    fn no_daemon_is_an_error_saying_how_to_start_it() {
        let dir = tempfile::tempdir().unwrap();
        let err = open(&dir.path().join("spnav.sock"), &InputOptions::default()).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("spnav.sock") && text.contains("systemctl start spacenavd"),
            "{text}"
        );
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic_and_split_anywhere(
            data in prop::collection::vec(any::<u8>(), 0..400), cut in 0usize..400,
        ) {
            let whole = Decoder::new(500.0).push(&data);
            let cut = cut.min(data.len());
            let mut d = Decoder::new(500.0);
            let mut pieces = d.push(&data[..cut]);
            pieces.extend(d.push(&data[cut..]));
            prop_assert_eq!(&pieces, &whole);
            for e in &whole {
                if let Event::Axes(a) = e {
                    prop_assert!(a.iter().all(|v| (-1.0..=1.0).contains(v)));
                }
            }
        }
    }
}
