//! What a demo episode is, as its recording's summary metadata says it.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use flowrt_world::Task;
use rt_config::{ActionFrame, Choice, Rotation};

use super::error::DatasetError;

/// Who moved the objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Embodiment {
    /// The arm, driven by a scripted expert through the real servo: actions and proprioception.
    Robot,
    /// Another manipulator drawn into the world: frames and masks only (trains the predictor).
    Human,
}

impl fmt::Display for Embodiment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Embodiment::Robot => "robot",
            Embodiment::Human => "human",
        })
    }
}

impl FromStr for Embodiment {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "robot" => Ok(Embodiment::Robot),
            "human" => Ok(Embodiment::Human),
            _ => Err(format!("embodiment {s:?}: must be \"robot\" or \"human\"")),
        }
    }
}

/// The paper's instruction for `task`, the text the predictor is conditioned on.
pub fn instruction(task: Task) -> &'static str {
    match task {
        Task::PushLeft => "push the black box to the left red point",
        Task::PushLeftPastObstacle => "push the black box past the red box to the left red point",
        Task::PushRight => "push the black box to the right blue point",
        Task::PushRightPastObstacle => {
            "push the black box past the red box to the right blue point"
        }
        Task::WipePea => "wipe the green pea off the table with the yellow towel",
    }
}

/// Label-image values of the objects `task` moves: their union is the flow's mask.
pub fn task_labels(task: Task) -> &'static [u8] {
    match task {
        Task::WipePea => &[3, 4],
        _ => &[1],
    }
}

// The labels above are ObjectKind::label's values; a change there must show up here.
#[cfg(test)]
#[test]
fn task_labels_are_the_world_labels() {
    use flowrt_world::ObjectKind;
    assert_eq!(task_labels(Task::PushLeft), [ObjectKind::BlackBox.label()]);
    assert_eq!(
        task_labels(Task::WipePea),
        [ObjectKind::Towel.label(), ObjectKind::Pea.label()]
    );
}

/// A demo episode's description, kept in its recording's summary metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMeta {
    /// The recording.
    pub path: PathBuf,
    /// The paper's task number, 1..=5.
    pub task: u32,
    /// `seen` or `unseen`.
    pub scenario: String,
    /// The world's seed (start layout).
    pub seed: u64,
    pub embodiment: Embodiment,
    /// How the objects were moved: `push` for the robot; `carry`, `flick`, ... for a human.
    pub behavior: String,
    pub instruction: String,
    /// Whether the task's success condition held at the end.
    pub success: bool,
    /// The action period the episode was recorded at.
    pub action_dt_ms: f64,
    /// Actions executed per chunk.
    pub h_e: u32,
    /// Which chunks train the policy.
    pub labels: Labels,
    /// The convention the recorded chunks are in (`robot.action_frame`, `robot.rotation` of
    /// the deployment that recorded them).
    pub convention: (ActionFrame, Rotation),
    /// Why the episode ended in a fault (a lost device or link, a protective stop); training
    /// skips it unless asked for.
    pub fault: Option<String>,
}

/// Which action chunks of an episode are its training labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Labels {
    /// The chunks as planned (a scripted expert plans the whole horizon each time).
    Planned,
    /// The actions the servo executed after each observation, strung together up to `h_a`:
    /// a teleoperator decides each action as it comes, so a chunk's tail is a guess and the
    /// actions that followed are what they did.
    Executed,
}

impl Labels {
    fn as_str(self) -> &'static str {
        match self {
            Labels::Planned => "planned",
            Labels::Executed => "executed",
        }
    }
}

impl FromStr for Labels {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "planned" => Ok(Labels::Planned),
            "executed" => Ok(Labels::Executed),
            _ => Err(format!("labels {s:?}: must be \"planned\" or \"executed\"")),
        }
    }
}

/// Keys [`EpisodeMeta`] occupies in the summary.
pub const KEYS: [&str; 9] = [
    "task",
    "scenario",
    "seed",
    "embodiment",
    "behavior",
    "instruction",
    "success",
    "action_dt_ms",
    "h_e",
];

impl EpisodeMeta {
    /// Reads the description of `path` from its summary; an error names the missing or bad key.
    pub fn from_summary(
        path: &Path,
        summary: &BTreeMap<String, String>,
    ) -> Result<Self, DatasetError> {
        let get = |key: &'static str| {
            summary
                .get(key)
                .map(String::as_str)
                .ok_or_else(|| DatasetError::NotADemo {
                    path: path.to_owned(),
                    key,
                })
        };
        fn parse<T: FromStr>(path: &Path, key: &'static str, v: &str) -> Result<T, DatasetError> {
            v.parse().map_err(|_| DatasetError::BadMeta {
                path: path.to_owned(),
                key,
                value: v.to_owned(),
            })
        }
        let success = match get("success")? {
            "true" => true,
            "false" => false,
            v => return Err(parse::<bool>(path, "success", v).unwrap_err()),
        };
        // Keys newer than the first demos, with the values those demos had.
        let optional = |key: &'static str| summary.get(key).map(String::as_str);
        fn choice<C: Choice + PartialEq>(
            path: &Path,
            key: &'static str,
            v: Option<&str>,
            default: C,
        ) -> Result<C, DatasetError> {
            match v {
                None => Ok(default),
                Some(v) => C::CHOICES
                    .iter()
                    .find(|(n, _)| *n == v)
                    .map(|(_, c)| *c)
                    .ok_or_else(|| DatasetError::BadMeta {
                        path: path.to_owned(),
                        key,
                        value: v.to_owned(),
                    }),
            }
        }
        let expert = crate::demos::expert::CONVENTION;
        let convention = (
            choice(path, "action_frame", optional("action_frame"), expert.0)?,
            choice(path, "rotation", optional("rotation"), expert.1)?,
        );
        let labels = match optional("labels") {
            None => Labels::Planned,
            Some(v) => parse(path, "labels", v)?,
        };
        Ok(Self {
            labels,
            convention,
            fault: optional("fault").map(str::to_owned),
            path: path.to_owned(),
            task: parse(path, "task", get("task")?)?,
            scenario: get("scenario")?.to_owned(),
            seed: parse(path, "seed", get("seed")?)?,
            embodiment: parse(path, "embodiment", get("embodiment")?)?,
            behavior: get("behavior")?.to_owned(),
            instruction: get("instruction")?.to_owned(),
            success,
            action_dt_ms: parse(path, "action_dt_ms", get("action_dt_ms")?)?,
            h_e: parse(path, "h_e", get("h_e")?)?,
        })
    }

    /// The summary entries of this description ([`KEYS`]), to merge into a recording's summary.
    pub fn to_summary(&self) -> BTreeMap<String, String> {
        let values = [
            self.task.to_string(),
            self.scenario.clone(),
            self.seed.to_string(),
            self.embodiment.to_string(),
            self.behavior.clone(),
            self.instruction.clone(),
            self.success.to_string(),
            self.action_dt_ms.to_string(),
            self.h_e.to_string(),
        ];
        let mut summary: BTreeMap<String, String> =
            KEYS.iter().map(|k| (*k).to_owned()).zip(values).collect();
        summary.insert("labels".into(), self.labels.as_str().into());
        summary.insert("action_frame".into(), self.convention.0.name().into());
        summary.insert("rotation".into(), self.convention.1.name().into());
        if let Some(fault) = &self.fault {
            summary.insert("fault".into(), fault.clone());
        }
        summary
    }

    /// The task, or an error naming the bad number.
    pub fn world_task(&self) -> Result<Task, DatasetError> {
        Task::try_from(self.task).map_err(|_| DatasetError::BadMeta {
            path: self.path.clone(),
            key: "task",
            value: self.task.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> EpisodeMeta {
        EpisodeMeta {
            path: PathBuf::from("e.mcap"),
            task: 3,
            scenario: "seen".into(),
            seed: 7,
            embodiment: Embodiment::Robot,
            behavior: "push".into(),
            instruction: instruction(Task::PushRight).into(),
            success: true,
            action_dt_ms: 100.0,
            h_e: 4,
            labels: Labels::Executed,
            convention: (ActionFrame::Tool, Rotation::Rotvec),
            fault: Some("input device lost".into()),
        }
    }

    #[test]
    fn a_summary_of_the_first_demos_reads_with_their_conventions() {
        let mut s = meta().to_summary();
        for key in ["labels", "action_frame", "rotation", "fault"] {
            s.remove(key);
        }
        let m = EpisodeMeta::from_summary(Path::new("e.mcap"), &s).unwrap();
        assert_eq!(m.labels, Labels::Planned);
        assert_eq!(m.convention, crate::demos::expert::CONVENTION);
        assert_eq!(m.fault, None);
        s.insert("rotation".into(), "quaternion".into());
        let e = EpisodeMeta::from_summary(Path::new("e.mcap"), &s).unwrap_err();
        assert!(e.to_string().contains("rotation"), "{e}");
    }

    #[test]
    fn the_summary_round_trips() {
        let m = meta();
        let back = EpisodeMeta::from_summary(Path::new("e.mcap"), &m.to_summary()).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn a_missing_or_bad_key_is_named() {
        let mut s = meta().to_summary();
        s.remove("embodiment");
        let e = EpisodeMeta::from_summary(Path::new("x.mcap"), &s).unwrap_err();
        assert!(e.to_string().contains("embodiment"), "{e}");
        let mut s = meta().to_summary();
        s.insert("success".into(), "unknown".into());
        let e = EpisodeMeta::from_summary(Path::new("x.mcap"), &s).unwrap_err();
        assert!(
            e.to_string().contains("success") && e.to_string().contains("unknown"),
            "{e}"
        );
    }
}
