//! Why an input device could not be opened or read, each message naming the device and the fix.

use std::io;
use std::path::PathBuf;

/// The udev rule that gives the `input` group access to 3Dconnexion devices (docs/teleop.md).
pub const UDEV_RULE: &str =
    r#"SUBSYSTEM=="input", ATTRS{idVendor}=="256f", MODE="0660", GROUP="input""#;

/// What went wrong opening or reading an input device.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// Discovery found no SpaceMouse among the event devices.
    #[error(
        "no SpaceMouse found among the input devices in {sysfs}: {found}; plug it in, pass \
         --device /dev/input/eventN (or --device spacenav, --device keyboard), or, if it is \
         plugged in but not listed, install the udev rule in docs/teleop.md ({UDEV_RULE})",
        sysfs = sysfs.display()
    )]
    NotFound { sysfs: PathBuf, found: String },
    /// The node exists but this user may not read it.
    #[error(
        "permission denied opening {path}: install the udev rule in docs/teleop.md ({UDEV_RULE}), \
         add yourself to the `input` group, log in again and re-plug the device",
        path = path.display()
    )]
    PermissionDenied { path: PathBuf },
    /// Another process holds an exclusive grab (EVIOCGRAB) of the device.
    #[error(
        "{path} is grabbed by another process (spacenavd?): stop it, or use --device spacenav \
         to read through spacenavd",
        path = path.display()
    )]
    Busy { path: PathBuf },
    /// Any other failure to open or set up a device path.
    #[error("cannot open input device {path}: {source}", path = path.display())]
    Open { path: PathBuf, source: io::Error },
    /// spacenavd's socket does not answer.
    #[error(
        "spacenavd is not listening on {path}: {source}; start it (`systemctl start spacenavd`) \
         or read the device directly with --device /dev/input/eventN",
        path = path.display()
    )]
    SpacenavUnavailable { path: PathBuf, source: io::Error },
    /// The terminal could not be put into (or inspected for) raw mode.
    #[error("keyboard on {device}: {what} failed: {source}")]
    Terminal {
        device: String,
        what: &'static str,
        source: io::Error,
    },
    /// An [`super::InputOptions`] value is out of range.
    #[error("invalid input option {name} = {value}: {why}")]
    Option {
        name: &'static str,
        value: String,
        why: &'static str,
    },
    /// The reader thread could not be started.
    #[error("cannot start the reader thread of {device}: {source}")]
    Thread { device: String, source: io::Error },
    /// The device's reader has stopped (after sending [`super::Event::Lost`]); nothing more comes.
    #[error("{device} has stopped: its reader ended after reporting the device lost")]
    Ended { device: String },
}

impl InputError {
    /// Classifies a failed `open(2)` of `path`: permission and "busy" errors get their own fix.
    pub(crate) fn from_open(path: PathBuf, source: io::Error) -> Self {
        match source.raw_os_error() {
            Some(libc::EACCES) | Some(libc::EPERM) => InputError::PermissionDenied { path },
            Some(libc::EBUSY) => InputError::Busy { path },
            _ => InputError::Open { path, source },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_errors_name_the_path_and_the_fix() {
        let path = PathBuf::from("/dev/input/event7");
        let denied =
            InputError::from_open(path.clone(), io::Error::from_raw_os_error(libc::EACCES));
        assert!(matches!(denied, InputError::PermissionDenied { .. }));
        let text = denied.to_string();
        assert!(
            text.contains("/dev/input/event7") && text.contains("docs/teleop.md"),
            "{text}"
        );
        assert!(text.contains(r#"ATTRS{idVendor}=="256f""#), "{text}");

        let busy = InputError::from_open(path.clone(), io::Error::from_raw_os_error(libc::EBUSY));
        assert!(busy.to_string().contains("spacenavd"), "{busy}");
        let other = InputError::from_open(path, io::Error::from_raw_os_error(libc::ENOENT));
        assert!(matches!(other, InputError::Open { .. }), "{other}");
    }
}
