//! `[ursim]`: what only flowrt-ursim, the controller simulator, needs: the controller it plays and
//! the state it starts in.

use serde::Serialize;

use crate::reader::{Reader, Section};

/// `[ursim]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ursim {
    /// Controller software version reported over RTDE, `[major, minor, bugfix, build]`; unset: 5.11.0.0
    /// for a UR5e, 3.15.0.0 for a UR5. Major >= 5 (e-Series) streams at 500 Hz, CB3 at 125 Hz.
    pub controller_version: Option<[u32; 4]>,
    /// Joint angles at start, rad (the default holds the TCP over the table in front of the base).
    pub start_q_rad: [f64; 6],
    /// The box the TCP must stay in (the controller's safety planes); leaving it is a protective stop.
    pub workspace_min_m: [f64; 3],
    /// Upper corner of that box.
    pub workspace_max_m: [f64; 3],
    /// How long after a protective stop the dashboard may unlock it (5 s on a real arm).
    pub unlock_delay_s: f64,
    /// Start powered off, as a controller boots; otherwise powered with the brakes released.
    pub powered_off: bool,
    /// How fast the simulated gripper opens and closes, m/s.
    pub gripper_speed_m_s: f64,
    /// Primary interface port (30001; 0 picks a free one, so several simulators share a host).
    pub primary_port: u16,
    /// Real-time interface port (30003; 0 picks a free one).
    pub realtime_port: u16,
    /// Port of the fault-injection control channel (0: off, the default).
    pub control_port: u16,
    /// The pendant's speed slider at start, 0..=1 (1: full speed).
    pub speed_slider: f64,
    /// The speed scaling Reduced mode applies on top of the slider. A real controller slows a
    /// motion only as far as its Reduced limits require; the simulator applies this fraction.
    pub reduced_speed_fraction: f64,
}

impl Ursim {
    /// The version to report for `model` (the configured one, or the model's default).
    pub fn controller_version_for(&self, model: crate::Model) -> [u32; 4] {
        self.controller_version.unwrap_or(match model {
            crate::Model::Ur5e => [5, 11, 0, 0],
            crate::Model::Ur5 => [3, 15, 0, 0],
        })
    }
}

impl Section for Ursim {
    fn read(r: &mut Reader<'_>) -> Self {
        use std::f64::consts::FRAC_PI_2;
        let version = r.uints("controller_version", 0..=u64::from(u32::MAX));
        let controller_version = match version.as_slice() {
            [] => None,
            &[a, b, c, d] => Some([a, b, c, d].map(|x| x as u32)),
            _ => {
                r.problem(
                    "controller_version",
                    None,
                    format!(
                        "expected four numbers [major, minor, bugfix, build], e.g. [5, 11, 0, 0]; found {}",
                        version.len()
                    ),
                );
                None
            }
        };
        let tau = std::f64::consts::TAU;
        Self {
            controller_version,
            start_q_rad: r.floats(
                "start_q_rad",
                [
                    FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0,
                ],
                -tau..=tau,
            ),
            workspace_min_m: r.floats("workspace_min_m", [-1.0, -1.0, -0.05], -3.0..=3.0),
            workspace_max_m: r.floats("workspace_max_m", [1.0, 1.0, 1.2], -3.0..=3.0),
            unlock_delay_s: r.float("unlock_delay_s", 5.0, 0.0..=60.0),
            powered_off: r.boolean("powered_off", false),
            gripper_speed_m_s: r.float("gripper_speed_m_s", 0.1, 1e-3..=1.0),
            primary_port: r.uint("primary_port", 30001, 0..=65535) as u16,
            realtime_port: r.uint("realtime_port", 30003, 0..=65535) as u16,
            control_port: r.uint("control_port", 0, 0..=65535) as u16,
            speed_slider: r.float("speed_slider", 1.0, 0.0..=1.0),
            reduced_speed_fraction: r.float("reduced_speed_fraction", 0.5, 0.01..=1.0),
        }
    }
}
