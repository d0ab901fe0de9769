//! Teleoperation: driving the arm from a SpaceMouse or the keyboard through the servo's own
//! path to record robot demonstrations (`flowrt teleop`), and the episode bookkeeping that
//! `flowrt record` shares.

mod chunk;
pub mod episodes;
pub mod front;
pub mod input;
mod mapping;
mod session;
mod shaping;
pub mod trim;

pub(crate) use session::print_written;
pub use session::{TeleopArgs, TeleopReport, run};

/// Opens the device `device` names (`--device` or `[teleop] device`), with spacenavd's socket
/// from `[teleop] spacenav_socket`.
pub fn open_device(device: &str, cfg: &rt_config::Teleop) -> anyhow::Result<input::Input> {
    let device = match device {
        "spacenav" => format!("spacenav:{}", cfg.spacenav_socket),
        d => d.to_owned(),
    };
    let options = input::InputOptions {
        spacenav_socket: cfg.spacenav_socket.clone().into(),
        ..Default::default()
    };
    Ok(input::open(&device.parse()?, &options)?)
}

/// `YYYYMMDD-HHMMSS` of now, UTC: names a session's files.
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    flowrt_up::utc_stamp(secs)
}
