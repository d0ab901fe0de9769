//! The one TOML schema of a flowrt deployment: load, defaults, validate, explain errors.
//!
//! One file describes a whole deployment (the robot, the cameras, both models, the control
//! cadence and every service's real-time settings), as copper-rs keeps its whole task graph in one
//! file. Every key has a default (the paper's values), so a file holds only what differs. Loading
//! reports *every* problem at once, each naming the file, the key path, the value and the rule.
//!
//! ```
//! let cfg = rt_config::Config::from_toml_str("[cadence]\nh_e = 8\n", "example.toml").unwrap();
//! assert_eq!((cfg.cadence.h_a, cfg.cadence.h_e), (16, 8));
//!
//! let err = rt_config::Config::from_toml_str("[cadence]\nh_e = 20\n", "bad.toml").unwrap_err();
//! assert!(err.to_string().contains("cadence.h_e"));
//! assert!(err.to_string().contains("cadence.h_a"));
//! ```

mod cadence;
mod cameras;
mod error;
mod live;
mod models;
mod reader;
mod robot;
mod rt;
mod servo;
mod teleop;
mod ursim;
mod validate;

use std::path::{Path, PathBuf};

use serde::Serialize;

pub use cadence::{Cadence, Mode};
pub use cameras::{Backend, Camera, Cameras, Scenario, World};
pub use error::{ConfigErrors, Problem};
pub use live::Live;
pub use models::{
    FlowOutput, FlowTimeout, ModelCommon, Policy, PolicyBackend, Predictor, Preset, Trigger,
};
pub use reader::{Choice, Reader, Section};
pub use robot::{ActionFrame, Gripper, Model, Robot, RobotKind, Rotation};
pub use rt::{Bus, CameraEncoding, Compression, Episodes, Recorder, Rt, RtService};
pub use servo::{Clock, Limits, Servo};
pub use teleop::Teleop;
pub use ursim::Ursim;
pub use validate::MAX_ACTIONS;

/// The embedded default deployment: a simulated UR5e, synthetic cameras, tiny models.
pub const EMBEDDED_DEFAULT: &str = include_str!("../../config/flowrt.toml");

/// A whole deployment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Config {
    /// Control timeline.
    pub cadence: Cadence,
    /// The servo loop.
    pub servo: Servo,
    /// The arm.
    pub robot: Robot,
    /// Both cameras.
    pub cameras: Cameras,
    /// The synthetic world.
    pub world: World,
    /// The object-flow predictor.
    pub predictor: Predictor,
    /// The diffusion policy.
    pub policy: Policy,
    /// Real-time settings per service.
    pub rt: Rt,
    /// Episode recording.
    pub recorder: Recorder,
    /// The shared-memory bus.
    pub bus: Bus,
    /// The controller simulator (flowrt-ursim) only.
    pub ursim: Ursim,
    /// Teleoperation (`flowrt teleop`) and the trimming of recorded demos.
    pub teleop: Teleop,
    /// The live view (flowrt-live).
    pub live: Live,
}

impl Section for Config {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            cadence: r.section("cadence"),
            servo: r.section("servo"),
            robot: r.section("robot"),
            cameras: r.section("cameras"),
            world: r.section("world"),
            predictor: r.section("predictor"),
            policy: r.section("policy"),
            rt: r.section("rt"),
            recorder: r.section("recorder"),
            bus: r.section("bus"),
            ursim: r.section("ursim"),
            teleop: r.section("teleop"),
            live: r.section("live"),
        }
    }
}

impl Default for Config {
    /// Every key at its default (which is not the embedded default file: see [`EMBEDDED_DEFAULT`]).
    fn default() -> Self {
        let mut problems = Vec::new();
        Config::read(&mut Reader::new(None, String::new(), &mut problems))
    }
}

impl Config {
    /// Parses and validates `text`; `origin` names it in errors (a path).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigErrors> {
        let fail = |problems| ConfigErrors {
            origin: origin.to_owned(),
            problems,
        };
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            fail(vec![Problem {
                key: String::new(),
                value: None,
                message: format!("not valid TOML: {}", e.to_string().trim_end()),
            }])
        })?;
        let mut problems = Vec::new();
        let mut reader = Reader::new(Some(&table), String::new(), &mut problems);
        let cfg = Config::read(&mut reader);
        reader.finish();
        // Contradictions are only meaningful between values that parsed.
        if problems.is_empty() {
            validate::check(&cfg, &mut problems);
        }
        if problems.is_empty() {
            Ok(cfg)
        } else {
            Err(fail(problems))
        }
    }

    /// What is valid but risky here (see `validate::warnings`): printed by `flowrt config
    /// check`, logged by the servo at start.
    pub fn warnings(&self) -> Vec<String> {
        validate::warnings(self)
    }

    /// Reads, parses and validates the file at `path`.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ConfigErrors> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigErrors {
            origin: origin.clone(),
            problems: vec![Problem {
                key: String::new(),
                value: None,
                message: format!("cannot read the configuration file: {e}"),
            }],
        })?;
        Self::from_toml_str(&text, &origin)
            .map(|cfg| cfg.with_weights_relative_to(&absolute_dir_of(path)))
    }

    /// Relative weights paths taken relative to `dir` (see [`ModelCommon::weights`]).
    fn with_weights_relative_to(mut self, dir: &Path) -> Self {
        self.predictor.model.resolve_weights(dir);
        self.policy.model.resolve_weights(dir);
        self
    }

    /// The embedded default deployment ([`EMBEDDED_DEFAULT`]).
    pub fn embedded() -> Self {
        // The file is part of this crate and a unit test checks it; a failure is a build defect.
        Self::from_toml_str(EMBEDDED_DEFAULT, "<embedded default>")
            .unwrap_or_else(|e| panic!("the embedded default configuration is invalid: {e}"))
            .with_weights_relative_to(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../config")))
    }

    /// The file at `path`, or the embedded default when `path` is None.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigErrors> {
        match path {
            Some(p) => Self::from_file(p),
            None => Ok(Self::embedded()),
        }
    }

    /// The effective configuration as TOML (every key, defaults included).
    pub fn to_toml(&self) -> String {
        toml::to_string(self)
            .unwrap_or_else(|e| format!("# cannot render the configuration: {e}\n"))
    }
}

/// The absolute directory of the file at `path`, so weights paths resolved against it stay right
/// in a copy of the effective configuration written elsewhere (`flowrt up` hands its services
/// one in a temporary directory). Taken of the file, not of its parent: a bare file name's
/// parent is the empty path, which `std::path::absolute` refuses.
fn absolute_dir_of(path: &Path) -> PathBuf {
    let file = std::path::absolute(path).unwrap_or_else(|_| path.to_owned());
    file.parent().map_or_else(PathBuf::new, Path::to_owned)
}

#[cfg(test)]
mod tests;
