//! Teleoperation input devices: a 3Dconnexion SpaceMouse through the Linux input subsystem
//! (`/dev/input/event*`) or spacenavd's socket, and the terminal's keyboard.
//!
//! Every device runs a reader thread that sends [`Event`]s down one channel; losing the device
//! is an event too ([`Event::Lost`]), after which nothing more comes.
//!
//! ```no_run
//! use std::time::Duration;
//! use flowrt_learn::teleop::input::{self, DeviceSpec, Event, InputOptions};
//!
//! let spec: DeviceSpec = "auto".parse()?; // or "/dev/input/event5", "spacenav", "keyboard"
//! let device = input::open(&spec, &InputOptions::default())?;
//! println!("{} — {:.0} events/s", device.name(), device.rate_hz());
//! while let Some(event) = device.recv_timeout(Duration::from_millis(8))? {
//!     match event {
//!         Event::Axes(twist) => println!("{twist:?}"),
//!         Event::Lost(why) => eprintln!("{why}"),
//!         other => println!("{other:?}"),
//!     }
//! }
//! # Ok::<(), input::InputError>(())
//! ```

use std::path::PathBuf;
use std::time::Duration;

pub mod discover;
mod error;
pub mod evdev;
pub mod keyboard;
mod reader;
pub mod spacenav;

pub use error::{InputError, UDEV_RULE};
pub use reader::Input;

/// What an input device reports.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// All six axes, each in [-1, 1]: translation x, y, z then rotation about x, y, z, in the
    /// device frame documented on [`AXES`]. The latest values hold until the next `Axes`.
    Axes([f64; 6]),
    /// Button `index` (0: button 1, which toggles the gripper; 1: button 2, which starts and
    /// stops an episode) went down or up. The keyboard sends a press and its release at once.
    Button { index: u8, pressed: bool },
    /// A command only the keyboard has.
    Command(Command),
    /// The device is gone (unplugged, its stream ended or broke); nothing follows. The reason
    /// starts with the device's [`Input::name`].
    Lost(String),
}

impl Event {
    /// Button `index` going down (`pressed`) or up.
    pub const fn button(index: u8, pressed: bool) -> Self {
        Event::Button { index, pressed }
    }
}

/// Keyboard commands beyond what a SpaceMouse's two buttons do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Discard the last recorded episode.
    Discard,
    /// End the session.
    Quit,
}

/// The device frame of [`Event::Axes`]: right-handed, seen from the operator's seat facing the
/// device (x right, y forward, z up), component by component. Every device is turned into it
/// (evdev: [`evdev::EVDEV_TO_AXES`]; spacenavd: [`spacenav::SPNAV_TO_AXES`]; the keyboard's
/// keys: [`keyboard::KEYS`]), so mapping to the robot's frame is one rotation for all.
pub const AXES: [&str; 6] = [
    "tx: +1 pushes the cap right",
    "ty: +1 pushes the cap forward, away from the operator",
    "tz: +1 lifts the cap up",
    "rx: +1 tilts the cap back (front edge up), right-handed about +x",
    "ry: +1 rolls the cap right (right edge down), right-handed about +y",
    "rz: +1 twists the cap counter-clockwise seen from above, right-handed about +z",
];

/// Which device to read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceSpec {
    /// spacenavd if its socket answers (it grabs the device, so evdev would read nothing),
    /// else the SpaceMouse that [`discover::find_spacemouse`] finds.
    Auto,
    /// An evdev node, or a file or FIFO of `struct input_event` records.
    Evdev(PathBuf),
    /// spacenavd's socket.
    Spacenav(PathBuf),
    /// The terminal on standard input.
    Keyboard,
}

impl std::str::FromStr for DeviceSpec {
    type Err = InputError;

    /// `auto`, `keyboard`, `spacenav` (its default socket), `spacenav:PATH`, or a path to an
    /// evdev node or input_event stream.
    fn from_str(s: &str) -> Result<Self, InputError> {
        Ok(match s {
            "" => {
                return Err(InputError::Option {
                    name: "device",
                    value: String::new(),
                    why: "expected auto, keyboard, spacenav[:SOCKET] or a path",
                });
            }
            "auto" => DeviceSpec::Auto,
            "keyboard" => DeviceSpec::Keyboard,
            "spacenav" => DeviceSpec::Spacenav(PathBuf::from(spacenav::DEFAULT_SOCKET)),
            s => match s.strip_prefix("spacenav:") {
                Some(socket) => DeviceSpec::Spacenav(PathBuf::from(socket)),
                None => DeviceSpec::Evdev(PathBuf::from(s)),
            },
        })
    }
}

impl std::fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DeviceSpec::Auto => write!(f, "auto"),
            DeviceSpec::Evdev(p) => write!(f, "{}", p.display()),
            DeviceSpec::Spacenav(p) => write!(f, "spacenav:{}", p.display()),
            DeviceSpec::Keyboard => write!(f, "keyboard"),
        }
    }
}

/// Settings of the input devices; `Default` suits a SpaceMouse on a desktop.
#[derive(Debug, Clone, PartialEq)]
pub struct InputOptions {
    /// evdev counts that make ±1. None: the device's own range (EVIOCGABS) where it reports
    /// one, else [`evdev::DEFAULT_FULL_SCALE`] (350).
    pub full_scale_counts: Option<f64>,
    /// spacenavd's motion value that makes ±1 ([`spacenav::DEFAULT_FULL_SCALE`], 500).
    pub spacenav_full_scale: f64,
    /// Grab an evdev device (EVIOCGRAB) so the desktop does not also act on it.
    pub grab: bool,
    /// An EV_REL axis returns to 0 after this long without data (the kernel never reports a
    /// relative 0); evdev only.
    pub rel_release: Duration,
    /// How long a key press drives its axis: longer than the terminal's auto-repeat delay.
    pub key_hold: Duration,
    /// How long an auto-repeat of the same key renews it: longer than the repeat interval.
    pub key_repeat_hold: Duration,
    /// The reader thread wakes at least this often: dropping an [`Input`] takes at most this.
    pub poll_interval: Duration,
    /// Where [`DeviceSpec::Auto`] looks for event devices, and where their nodes are.
    pub sysfs_input: PathBuf,
    pub dev_input: PathBuf,
    /// Where [`DeviceSpec::Auto`] looks for spacenavd.
    pub spacenav_socket: PathBuf,
}

impl Default for InputOptions {
    fn default() -> Self {
        InputOptions {
            full_scale_counts: None,
            spacenav_full_scale: spacenav::DEFAULT_FULL_SCALE,
            grab: true,
            rel_release: Duration::from_millis(150),
            key_hold: Duration::from_millis(700),
            key_repeat_hold: Duration::from_millis(150),
            poll_interval: Duration::from_millis(50),
            sysfs_input: PathBuf::from("/sys/class/input"),
            dev_input: PathBuf::from("/dev/input"),
            spacenav_socket: PathBuf::from(spacenav::DEFAULT_SOCKET),
        }
    }
}

impl InputOptions {
    /// Rejects values no device can work with.
    pub fn check(&self) -> Result<(), InputError> {
        let positive = |name, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(InputError::Option {
                    name,
                    value: v.to_string(),
                    why: "must be positive and finite",
                })
            }
        };
        if let Some(s) = self.full_scale_counts {
            positive("full_scale_counts", s)?;
        }
        positive("spacenav_full_scale", self.spacenav_full_scale)?;
        let nonzero = |name, d: Duration| {
            if d.is_zero() {
                Err(InputError::Option {
                    name,
                    value: "0 s".to_string(),
                    why: "must be above zero",
                })
            } else {
                Ok(())
            }
        };
        nonzero("rel_release", self.rel_release)?;
        nonzero("key_hold", self.key_hold)?;
        nonzero("key_repeat_hold", self.key_repeat_hold)?;
        nonzero("poll_interval", self.poll_interval)?;
        Ok(())
    }
}

/// Opens the device `spec` names and starts its reader thread.
pub fn open(spec: &DeviceSpec, options: &InputOptions) -> Result<Input, InputError> {
    options.check()?;
    match spec {
        DeviceSpec::Evdev(path) => evdev::open(path, options),
        DeviceSpec::Spacenav(socket) => spacenav::open(socket, options),
        DeviceSpec::Keyboard => keyboard::open_stdin(options),
        DeviceSpec::Auto => {
            if options.spacenav_socket.exists()
                && let Ok(input) = spacenav::open(&options.spacenav_socket, options)
            {
                return Ok(input);
            }
            let device = discover::find_spacemouse(&options.sysfs_input, &options.dev_input)?;
            evdev::open(&device.node, options)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_print_back() {
        for (text, spec) in [
            ("auto", DeviceSpec::Auto),
            ("keyboard", DeviceSpec::Keyboard),
            (
                "spacenav",
                DeviceSpec::Spacenav(PathBuf::from("/var/run/spnav.sock")),
            ),
            (
                "spacenav:/tmp/s.sock",
                DeviceSpec::Spacenav(PathBuf::from("/tmp/s.sock")),
            ),
            (
                "/dev/input/event5",
                DeviceSpec::Evdev(PathBuf::from("/dev/input/event5")),
            ),
        ] {
            let parsed: DeviceSpec = text.parse().unwrap();
            assert_eq!(parsed, spec);
            assert_eq!(parsed.to_string().parse::<DeviceSpec>().unwrap(), spec);
        }
        assert!("".parse::<DeviceSpec>().is_err());
    }

    #[test]
    fn bad_options_are_refused_by_name() {
        let bad = InputOptions {
            spacenav_full_scale: 0.0,
            ..Default::default()
        };
        let err = open(&DeviceSpec::Keyboard, &bad).unwrap_err();
        assert!(err.to_string().contains("spacenav_full_scale"), "{err}");
        let bad = InputOptions {
            full_scale_counts: Some(f64::NAN),
            ..Default::default()
        };
        assert!(bad.check().is_err());
        let bad = InputOptions {
            poll_interval: Duration::ZERO,
            ..Default::default()
        };
        assert!(
            bad.check()
                .unwrap_err()
                .to_string()
                .contains("poll_interval")
        );
        assert!(InputOptions::default().check().is_ok());
    }

    #[test]
    fn auto_prefers_spacenavd_then_discovers_an_evdev_node() {
        use std::os::unix::net::UnixListener;
        let dir = tempfile::tempdir().unwrap();
        let sysfs = dir.path().join("sys");
        let dev = dir.path().join("dev");
        std::fs::create_dir_all(&dev).unwrap();
        discover::tests::fake(
            &sysfs,
            4,
            "3Dconnexion SpaceMouse Compact",
            0x256f,
            0xc635,
            "3f",
        );
        // The "node" is a regular file of records here: the reader takes any path.
        let mut records = evdev::RawEvent::new(evdev::EV_ABS, 0, 350)
            .to_bytes()
            .to_vec();
        records.extend(evdev::RawEvent::new(evdev::EV_SYN, 0, 0).to_bytes());
        std::fs::write(dev.join("event4"), records).unwrap();
        let socket = dir.path().join("spnav.sock");
        let options = InputOptions {
            sysfs_input: sysfs,
            dev_input: dev.clone(),
            spacenav_socket: socket.clone(),
            ..Default::default()
        };

        let input = open(&DeviceSpec::Auto, &options).unwrap();
        assert_eq!(
            input.name(),
            format!("input_event stream ({})", dev.join("event4").display())
        );
        let timeout = Duration::from_secs(5);
        assert_eq!(
            input.recv_timeout(timeout).unwrap(),
            Some(Event::Axes([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        );
        assert!(matches!(
            input.recv_timeout(timeout).unwrap(),
            Some(Event::Lost(_))
        ));

        let _daemon = UnixListener::bind(&socket).unwrap();
        let input = open(&DeviceSpec::Auto, &options).unwrap();
        assert!(input.name().starts_with("spacenavd ("), "{}", input.name());
    }

    #[test]
    fn auto_without_a_device_says_what_to_do() {
        let dir = tempfile::tempdir().unwrap();
        let options = InputOptions {
            sysfs_input: dir.path().to_path_buf(),
            spacenav_socket: dir.path().join("none.sock"),
            ..Default::default()
        };
        let text = open(&DeviceSpec::Auto, &options).unwrap_err().to_string();
        assert!(
            text.contains("no SpaceMouse found") && text.contains("--device"),
            "{text}"
        );
    }
}
