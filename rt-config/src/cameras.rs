//! `[cameras.agent]`, `[cameras.hand]` and the synthetic `[world]` they may render.

use serde::Serialize;

use crate::reader::{Choice, Reader, Section};

/// Where a camera's frames come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The synthetic tabletop world of `[world]`.
    Synthetic,
    /// A UVC device at `device`.
    V4l2,
    /// A recorded episode at `device`, played at its original timing.
    Replay,
}
impl Choice for Backend {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("synthetic", Backend::Synthetic),
        ("v4l2", Backend::V4l2),
        ("replay", Backend::Replay),
    ];
}

/// One camera.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Camera {
    /// Frame source.
    pub backend: Backend,
    /// Device path (v4l2) or recording path (replay); unused by synthetic.
    pub device: String,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Frame rate, Hz.
    pub fps: u32,
    /// A device that delivers no frame for this long is reported stalled and reopened, ms.
    pub stall_ms: f64,
}

impl Section for Camera {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            backend: r.choice("backend", Backend::Synthetic),
            device: r.string("device", "", false),
            width: r.uint("width", 640, 16..=4096) as u32,
            height: r.uint("height", 480, 16..=4096) as u32,
            fps: r.uint("fps", 30, 1..=240) as u32,
            stall_ms: r.float("stall_ms", 500.0, 10.0..=60_000.0),
        }
    }
}

/// `[cameras]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cameras {
    /// The fixed view over the table.
    pub agent: Camera,
    /// The view from the tool.
    pub hand: Camera,
}

impl Section for Cameras {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            agent: r.section("agent"),
            hand: r.section("hand"),
        }
    }
}

/// Where the box starts: on one of the eight markers, or elsewhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scenario {
    /// On a start marker (as in the demonstrations).
    Seen,
    /// Off the markers.
    Unseen,
}
impl Choice for Scenario {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("seen", Scenario::Seen), ("unseen", Scenario::Unseen)];
}

/// `[world]`: the synthetic tabletop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct World {
    /// The paper's task, 1..=5.
    pub task: u32,
    /// Initial layout.
    pub scenario: Scenario,
    /// Seed of the layout; the same seed gives the same frames byte for byte.
    pub seed: u64,
    /// Where the tool is drawn until the first `robot/state` arrives, m (base frame).
    pub home_tcp_m: [f64; 3],
    /// The tool's orientation until then: a rotation vector, rad (default: pointing down).
    pub home_rotation_vector_rad: [f64; 3],
}

impl Section for World {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            task: r.uint("task", 1, 1..=5) as u32,
            scenario: r.choice("scenario", Scenario::Seen),
            seed: r.uint("seed", 0, 0..=u64::from(u32::MAX)),
            home_tcp_m: r.floats("home_tcp_m", [0.0, -0.35, 0.30], -2.0..=2.0),
            home_rotation_vector_rad: r.floats(
                "home_rotation_vector_rad",
                [std::f64::consts::PI, 0.0, 0.0],
                -7.0..=7.0,
            ),
        }
    }
}
