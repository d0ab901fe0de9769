//! Which features of a LeRobot dataset are flowrt's views, state and action, and how its
//! actions are expressed: the `--map` file of `flowrt import lerobot`.
//!
//! ```toml
//! agent = "observation.images.front"   # the agent (third-person) view, a video feature
//! hand = "observation.images.wrist"    # the wrist view (optional)
//! mask = "observation.images.mask"     # task-object masks, white on the objects (optional)
//! state = "observation.state"
//! action = "action"
//! task = 1                             # flowrt's task number the episodes are filed under
//! h_e = 4
//!
//! [state_layout]                       # which elements are x, y, z, r1, r2, r3, gripper
//! indices = [0, 1, 2, 3, 4, 5, 6]      # -1: not in the vector (0 is taken)
//! rotation = "rotvec"                  # euler_xyz_intrinsic (flowrt's), euler_xyz, rotvec
//!
//! [action_convention]
//! kind = "delta"                       # or "absolute": a target pose, in the base frame
//! frame = "base"                       # or "tool" (delta only)
//! rotation = "euler_xyz"               # or "rotvec"
//! indices = [0, 1, 2, 3, 4, 5, 6]
//! ```
//!
//! Without a map, an export of flowrt's is read by its `info.json` block; any other dataset is
//! read with flowrt's own keys and conventions (the defaults above), which an error lists
//! against the dataset's features when they do not fit.

use std::path::{Path, PathBuf};

use flowrt_runtime::motion::TcpPose;
use glam::{DQuat, DVec3, EulerRot};
use rt_config::{ActionFrame, Choice, Rotation};
use serde::Deserialize;

use super::LeRobotError;
use super::info::{Features, Info};

/// How a dataset's rotation triple is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateRotation {
    /// glam's `EulerRot::XYZ` (intrinsic), as flowrt's proprioception.
    EulerXyzIntrinsic,
    /// Extrinsic X, Y, Z (R = Rz Ry Rx), as flowrt's `euler_xyz` actions.
    EulerXyz,
    /// A rotation vector (UR's TCP pose).
    Rotvec,
}

impl StateRotation {
    pub const CHOICES: [(&'static str, StateRotation); 3] = [
        ("euler_xyz_intrinsic", StateRotation::EulerXyzIntrinsic),
        ("euler_xyz", StateRotation::EulerXyz),
        ("rotvec", StateRotation::Rotvec),
    ];

    pub fn name(self) -> &'static str {
        Self::CHOICES
            .iter()
            .find(|c| c.1 == self)
            .map_or("?", |c| c.0)
    }

    /// The orientation of triple `r`.
    pub fn quat(self, r: [f64; 3]) -> DQuat {
        match self {
            StateRotation::EulerXyzIntrinsic => DQuat::from_euler(EulerRot::XYZ, r[0], r[1], r[2]),
            StateRotation::EulerXyz => DQuat::from_euler(EulerRot::ZYX, r[2], r[1], r[0]),
            StateRotation::Rotvec => {
                let v = DVec3::from_array(r);
                let angle = v.length();
                if angle < 1e-12 {
                    DQuat::IDENTITY
                } else {
                    DQuat::from_axis_angle(v / angle, angle)
                }
            }
        }
    }
}

/// Whether an action moves the tool from where it is or names where it goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionKind {
    Delta,
    Absolute,
}

/// The map, resolved against a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureMap {
    pub agent: String,
    pub hand: Option<String>,
    pub mask: Option<String>,
    pub state: String,
    /// x, y, z, r1, r2, r3, gripper: an element index each (None: absent, 0).
    pub state_indices: [Option<usize>; 7],
    pub state_rotation: StateRotation,
    pub action: String,
    pub action_indices: [Option<usize>; 7],
    pub kind: ActionKind,
    /// The delta actions' convention (absolute ones are converted to base/euler_xyz deltas).
    pub convention: (ActionFrame, Rotation),
    pub task: Option<u32>,
    pub h_e: Option<u32>,
}

/// The file as written (every key optional).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    agent: Option<String>,
    hand: Option<String>,
    mask: Option<String>,
    state: Option<String>,
    action: Option<String>,
    task: Option<u32>,
    h_e: Option<u32>,
    state_layout: Option<Layout>,
    action_convention: Option<Convention>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Layout {
    indices: Option<Vec<i64>>,
    rotation: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Convention {
    kind: Option<String>,
    frame: Option<String>,
    rotation: Option<String>,
    indices: Option<Vec<i64>>,
}

const IDENTITY: [Option<usize>; 7] = [
    Some(0),
    Some(1),
    Some(2),
    Some(3),
    Some(4),
    Some(5),
    Some(6),
];

fn choice<C: Choice + Copy>(what: &str, v: &str) -> Result<C, String> {
    C::CHOICES
        .iter()
        .find(|(n, _)| *n == v)
        .map(|(_, c)| *c)
        .ok_or_else(|| {
            let names: Vec<&str> = C::CHOICES.iter().map(|(n, _)| *n).collect();
            format!("{what} {v:?}: must be one of {}", names.join(", "))
        })
}

fn indices(what: &str, v: &[i64]) -> Result<[Option<usize>; 7], String> {
    if v.len() != 7 {
        return Err(format!(
            "{what} has {} entries; it needs 7 (x, y, z, r1, r2, r3, gripper; -1 for one the vector lacks)",
            v.len()
        ));
    }
    let mut out = [None; 7];
    for (o, i) in out.iter_mut().zip(v) {
        *o = usize::try_from(*i).ok();
    }
    Ok(out)
}

impl FeatureMap {
    /// flowrt's own keys and conventions.
    pub fn flowrt_default() -> Self {
        Self {
            agent: "observation.images.agent".into(),
            hand: Some("observation.images.hand".into()),
            mask: None,
            state: "observation.state".into(),
            state_indices: IDENTITY,
            state_rotation: StateRotation::EulerXyzIntrinsic,
            action: "action".into(),
            action_indices: IDENTITY,
            kind: ActionKind::Delta,
            convention: (ActionFrame::Base, Rotation::EulerXyz),
            task: None,
            h_e: None,
        }
    }

    /// The map of `info` without a map file: its flowrt block where it has one, else
    /// [`FeatureMap::flowrt_default`].
    pub fn from_info(info: &Info, info_path: &Path) -> Result<Self, LeRobotError> {
        let mut m = Self::flowrt_default();
        let Some(block) = &info.flowrt else {
            return Ok(m);
        };
        let bad = |detail: String| LeRobotError::Json {
            path: info_path.to_owned(),
            detail: format!("flowrt.{detail}"),
        };
        let c = &block.action_convention;
        m.kind = match c.kind.as_str() {
            "delta" => ActionKind::Delta,
            "absolute" => ActionKind::Absolute,
            k => return Err(bad(format!("action_convention.kind {k:?}"))),
        };
        m.convention = (
            choice("action_convention.frame", &c.frame).map_err(bad)?,
            choice("action_convention.rotation", &c.rotation).map_err(bad)?,
        );
        m.state_rotation = StateRotation::CHOICES
            .iter()
            .find(|(n, _)| *n == block.state_rotation)
            .map(|(_, r)| *r)
            .ok_or_else(|| bad(format!("state_rotation {:?}", block.state_rotation)))?;
        m.agent = block.agent.clone();
        m.hand = block.hand.clone();
        m.mask = block.mask.clone();
        m.h_e = Some(block.h_e);
        Ok(m)
    }

    /// Reads a map file: what it names replaces the defaults of `base`.
    pub fn read(path: &Path, base: Self) -> Result<Self, LeRobotError> {
        let text = std::fs::read_to_string(path).map_err(LeRobotError::io(path))?;
        Self::parse(&text, base).map_err(|detail| LeRobotError::Map {
            path: path.to_owned(),
            detail,
        })
    }

    /// [`FeatureMap::read`] of a map's text.
    pub fn parse(text: &str, base: Self) -> Result<Self, String> {
        let f: MapFile = toml::from_str(text).map_err(|e| e.to_string())?;
        let mut m = base;
        if let Some(v) = f.agent {
            m.agent = v;
        }
        // An empty string names no view.
        if let Some(v) = f.hand {
            m.hand = (!v.is_empty()).then_some(v);
        }
        if let Some(v) = f.mask {
            m.mask = (!v.is_empty()).then_some(v);
        }
        if let Some(v) = f.state {
            m.state = v;
        }
        if let Some(v) = f.action {
            m.action = v;
        }
        if let Some(t) = f.task {
            if !(1..=5).contains(&t) {
                return Err(format!("task {t}: flowrt's tasks are 1 to 5"));
            }
            m.task = Some(t);
        }
        m.h_e = f.h_e.or(m.h_e);
        if let Some(l) = f.state_layout {
            if let Some(i) = l.indices {
                m.state_indices = indices("state_layout.indices", &i)?;
            }
            if let Some(r) = l.rotation {
                m.state_rotation = StateRotation::CHOICES
                    .iter()
                    .find(|(n, _)| *n == r)
                    .map(|(_, c)| *c)
                    .ok_or_else(|| {
                        format!(
                            "state_layout.rotation {r:?}: must be one of euler_xyz_intrinsic, euler_xyz, rotvec"
                        )
                    })?;
            }
        }
        if let Some(c) = f.action_convention {
            if let Some(k) = c.kind {
                m.kind = match k.as_str() {
                    "delta" => ActionKind::Delta,
                    "absolute" => ActionKind::Absolute,
                    _ => {
                        return Err(format!(
                            "action_convention.kind {k:?}: must be \"delta\" or \"absolute\""
                        ));
                    }
                };
            }
            if let Some(v) = c.frame {
                m.convention.0 = choice("action_convention.frame", &v)?;
            }
            if let Some(v) = c.rotation {
                m.convention.1 = choice("action_convention.rotation", &v)?;
            }
            if let Some(i) = c.indices {
                m.action_indices = indices("action_convention.indices", &i)?;
            }
        }
        Ok(m)
    }

    /// Checks the map against the dataset's features: every named feature exists with a usable
    /// dtype and shape. A `hand` the default named but the dataset lacks is dropped.
    pub fn check(
        mut self,
        root: &Path,
        features: &Features,
        explicit: bool,
    ) -> Result<Self, LeRobotError> {
        let missing = |role: &'static str, map_key: &'static str, key: &str, dtype: &str| {
            let example = features
                .0
                .iter()
                .find(|(_, f)| {
                    if dtype == "video" {
                        f.dtype == "video" || f.dtype == "image"
                    } else {
                        f.dtype.starts_with("float") && f.shape.len() == 1 && f.shape[0] > 1
                    }
                })
                .map_or_else(|| "KEY".to_owned(), |(k, _)| k.clone());
            LeRobotError::MissingFeature {
                dataset: root.to_owned(),
                role,
                map_key,
                key: key.to_owned(),
                features: features.listing(),
                example,
            }
        };
        let bad = |key: &str, detail: String| LeRobotError::BadFeature {
            dataset: root.to_owned(),
            key: key.to_owned(),
            detail,
        };
        let video = |role, map_key, key: &str| match features.get(key) {
            None => Err(missing(role, map_key, key, "video")),
            Some(f) if f.dtype == "video" => Ok(()),
            Some(f) => Err(bad(
                key,
                format!(
                    "is {}, not a video; only video features are imported (an `image` feature stores PNGs in the parquet, which flowrt does not read)",
                    f.describe()
                ),
            )),
        };
        video("agent view", "agent", &self.agent)?;
        if let Some(hand) = self.hand.clone() {
            if features.get(&hand).is_none() && !explicit {
                self.hand = None;
            } else {
                video("hand view", "hand", &hand)?;
            }
        }
        if let Some(mask) = self.mask.clone() {
            video("task-object mask", "mask", &mask)?;
        }
        for (role, map_key, key, idx) in [
            ("state", "state", self.state.clone(), self.state_indices),
            ("action", "action", self.action.clone(), self.action_indices),
        ] {
            let Some(f) = features.get(&key) else {
                return Err(missing(role, map_key, &key, "float"));
            };
            if !f.dtype.starts_with("float") || f.shape.len() != 1 {
                return Err(bad(
                    &key,
                    format!("is {}; the {role} must be a float vector", f.describe()),
                ));
            }
            let n = f.shape[0];
            if let Some(i) = idx.iter().flatten().find(|i| **i >= n) {
                return Err(bad(
                    &key,
                    format!(
                        "has {n} elements; the map's index {i} is past them (set [state_layout] / [action_convention] indices)"
                    ),
                ));
            }
        }
        Ok(self)
    }

    /// The pose and gripper a state vector holds.
    pub fn state_pose(&self, v: &[f64]) -> (TcpPose, f64) {
        pose_of(v, &self.state_indices, self.state_rotation)
    }

    /// An absolute action's target pose and gripper.
    pub fn action_pose(&self, v: &[f64]) -> (TcpPose, f64) {
        let rotation = match self.convention.1 {
            Rotation::EulerXyz => StateRotation::EulerXyz,
            Rotation::Rotvec => StateRotation::Rotvec,
        };
        pose_of(v, &self.action_indices, rotation)
    }

    /// A delta action's seven values, in the map's convention.
    pub fn action_values(&self, v: &[f64]) -> [f64; 7] {
        self.action_indices
            .map(|i| i.and_then(|i| v.get(i).copied()).unwrap_or(0.0))
    }
}

fn pose_of(v: &[f64], idx: &[Option<usize>; 7], rotation: StateRotation) -> (TcpPose, f64) {
    let e = idx.map(|i| i.and_then(|i| v.get(i).copied()).unwrap_or(0.0));
    let pose = TcpPose {
        position_m: DVec3::new(e[0], e[1], e[2]),
        orientation: rotation.quat([e[3], e[4], e[5]]).normalize(),
    };
    (pose, e[6])
}

/// The map file's path, for messages (`--map` or none).
pub fn describe(path: Option<&PathBuf>) -> String {
    path.map_or_else(|| "the default map".to_owned(), |p| p.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lerobot::info::{Feature, VideoStream};

    fn features() -> Features {
        let mut f = Features::default();
        let s = VideoStream {
            height: 2,
            width: 2,
            codec: "h264".into(),
            pix_fmt: "yuv420p".into(),
            fps: 10,
        };
        f.insert("observation.images.front", Feature::video(2, 2, &s));
        f.insert("observation.state", Feature::vector(&["a"; 14]));
        f.insert("action", Feature::vector(&["a"; 7]));
        f.with_defaults()
    }

    #[test]
    fn a_dataset_without_the_agent_view_gets_its_features_listed_and_the_fix() {
        let e = FeatureMap::flowrt_default()
            .check(Path::new("/data/ur"), &features(), false)
            .unwrap_err()
            .to_string();
        for part in [
            "observation.images.agent",
            "observation.images.front: video [2, 2, 3]",
            "observation.state: float32 [14]",
            "--map",
            "agent = \"observation.images.front\"",
        ] {
            assert!(e.contains(part), "{part:?} not in {e}");
        }
    }

    #[test]
    fn a_map_names_the_keys_and_bad_values_are_refused_with_the_choices() {
        let text = r#"
agent = "observation.images.front"
[state_layout]
indices = [7, 8, 9, 10, 11, 12, -1]
rotation = "rotvec"
[action_convention]
kind = "absolute"
rotation = "rotvec"
"#;
        let m = FeatureMap::parse(text, FeatureMap::flowrt_default()).unwrap();
        let m = m.check(Path::new("d"), &features(), false).unwrap();
        assert_eq!(
            m.hand, None,
            "the default hand the dataset lacks is dropped"
        );
        assert_eq!(m.kind, ActionKind::Absolute);
        let mut v = vec![0.0; 14];
        v[7] = 0.5;
        v[12] = std::f64::consts::FRAC_PI_2;
        let (pose, g) = m.state_pose(&v);
        assert_eq!((pose.position_m.x, g), (0.5, 0.0));
        let (_, _, z) = pose.orientation.to_euler(EulerRot::XYZ);
        assert!((z - std::f64::consts::FRAC_PI_2).abs() < 1e-9);

        let e = FeatureMap::parse(
            "[action_convention]\nframe = \"world\"",
            FeatureMap::flowrt_default(),
        )
        .unwrap_err();
        assert!(e.contains("base, tool"), "{e}");
        let e = FeatureMap::parse("stat = \"x\"", FeatureMap::flowrt_default()).unwrap_err();
        assert!(e.contains("stat"), "{e}");
        let big = "[state_layout]\nindices = [0, 1, 2, 3, 4, 5, 20]";
        let m = FeatureMap::parse(big, FeatureMap::flowrt_default()).unwrap();
        let m = FeatureMap {
            agent: "observation.images.front".into(),
            ..m
        };
        let e = m
            .check(Path::new("d"), &features(), false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("index 20"), "{e}");
    }

    #[test]
    fn rotation_forms_agree_on_one_orientation() {
        let q = DQuat::from_euler(EulerRot::XYZ, 0.3, -0.2, 1.1);
        let (x, y, z) = q.to_euler(EulerRot::XYZ);
        let (ez, ey, ex) = q.to_euler(EulerRot::ZYX);
        let (axis, angle) = q.to_axis_angle();
        let rv = (axis * angle).to_array();
        for (form, r) in [
            (StateRotation::EulerXyzIntrinsic, [x, y, z]),
            (StateRotation::EulerXyz, [ex, ey, ez]),
            (StateRotation::Rotvec, rv),
        ] {
            assert!(form.quat(r).angle_between(q) < 1e-9, "{form:?}");
        }
    }
}
