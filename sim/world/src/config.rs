//! What a world is built from: the paper's task, the start scenario, the seed and the image size.

use std::str::FromStr;

use crate::WorldError;

/// One of the paper's five tasks (REFERENCE.md), numbered as there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Task {
    /// 1: push the black box to the left red point.
    PushLeft,
    /// 2: push the black box past the red box to the left red point.
    PushLeftPastObstacle,
    /// 3: push the black box to the right blue point.
    PushRight,
    /// 4: push the black box past the red box to the right blue point.
    PushRightPastObstacle,
    /// 5: wipe the green pea off the table with the yellow towel.
    WipePea,
}

impl Task {
    /// The paper's number of this task.
    pub fn number(self) -> u8 {
        match self {
            Task::PushLeft => 1,
            Task::PushLeftPastObstacle => 2,
            Task::PushRight => 3,
            Task::PushRightPastObstacle => 4,
            Task::WipePea => 5,
        }
    }

    /// Whether the red box stands between the start and the goal.
    pub fn has_obstacle(self) -> bool {
        matches!(
            self,
            Task::PushLeftPastObstacle | Task::PushRightPastObstacle
        )
    }

    /// Whether the goal is the left (red) point; `None` for the wiping task.
    pub fn goal_is_left(self) -> Option<bool> {
        match self {
            Task::PushLeft | Task::PushLeftPastObstacle => Some(true),
            Task::PushRight | Task::PushRightPastObstacle => Some(false),
            Task::WipePea => None,
        }
    }
}

impl TryFrom<u32> for Task {
    type Error = WorldError;

    fn try_from(task: u32) -> Result<Self, WorldError> {
        match task {
            1 => Ok(Task::PushLeft),
            2 => Ok(Task::PushLeftPastObstacle),
            3 => Ok(Task::PushRight),
            4 => Ok(Task::PushRightPastObstacle),
            5 => Ok(Task::WipePea),
            _ => Err(WorldError::UnknownTask { task }),
        }
    }
}

/// Where the manipulated object starts: the paper's "seen" and "unseen" layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Scenario {
    /// On one of the eight start markers.
    #[default]
    Seen,
    /// Elsewhere on the start area, clear of every marker.
    Unseen,
}

impl FromStr for Scenario {
    type Err = WorldError;

    fn from_str(value: &str) -> Result<Self, WorldError> {
        match value {
            "seen" => Ok(Scenario::Seen),
            "unseen" => Ok(Scenario::Unseen),
            _ => Err(WorldError::UnknownScenario {
                value: value.to_owned(),
            }),
        }
    }
}

/// The size of one rendered view, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViewSize {
    pub width_px: u32,
    pub height_px: u32,
}

impl Default for ViewSize {
    fn default() -> Self {
        ViewSize {
            width_px: 640,
            height_px: 480,
        }
    }
}

impl ViewSize {
    /// Pixels in one image of this size.
    pub fn pixels(&self) -> usize {
        self.width_px as usize * self.height_px as usize
    }
}

/// Everything a world is built from; the same config and the same robot motion give the same frames.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// The paper's task number, 1..=5, as `[world] task` holds it (validated by [`WorldConfig::task`]).
    pub task: u32,
    pub scenario: Scenario,
    /// Picks the start marker (seen) or start position (unseen) and small pose jitter.
    pub seed: u64,
    /// Size of the agent view and of its label image.
    pub agent: ViewSize,
    /// Size of the hand view.
    pub hand: ViewSize,
}

impl Default for WorldConfig {
    /// Task 1, seen, seed 0, both views 640x480: the embedded deployment's defaults.
    fn default() -> Self {
        WorldConfig {
            task: 1,
            scenario: Scenario::Seen,
            seed: 0,
            agent: ViewSize::default(),
            hand: ViewSize::default(),
        }
    }
}

impl WorldConfig {
    /// The task, or an error naming the bad number.
    pub fn task(&self) -> Result<Task, WorldError> {
        Task::try_from(self.task)
    }

    /// Checks every field; `World::new` calls it.
    pub fn validate(&self) -> Result<Task, WorldError> {
        let side_ok = |px: u32| (16..=4096).contains(&px);
        for (view, size) in [("agent", self.agent), ("hand", self.hand)] {
            if !side_ok(size.width_px) || !side_ok(size.height_px) {
                return Err(WorldError::ImageSize {
                    view,
                    width_px: size.width_px,
                    height_px: size.height_px,
                });
            }
        }
        self.task()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tasks_outside_one_to_five_are_named_in_the_error() {
        for task in [0u32, 6, 255, u32::MAX] {
            let err = WorldConfig {
                task,
                ..WorldConfig::default()
            }
            .validate()
            .unwrap_err();
            assert_eq!(err, WorldError::UnknownTask { task });
            assert!(err.to_string().contains("1..=5"));
        }
        for task in 1..=5u32 {
            let cfg = WorldConfig {
                task,
                ..WorldConfig::default()
            };
            assert_eq!(u32::from(cfg.validate().unwrap().number()), task);
        }
    }

    #[test]
    fn scenario_parses_the_two_names_only() {
        assert_eq!("seen".parse::<Scenario>().unwrap(), Scenario::Seen);
        assert_eq!("unseen".parse::<Scenario>().unwrap(), Scenario::Unseen);
        let err = "Seen".parse::<Scenario>().unwrap_err();
        assert!(err.to_string().contains("\"Seen\""));
    }

    #[test]
    fn tiny_images_are_rejected_naming_the_view() {
        let cfg = WorldConfig {
            task: 1,
            hand: ViewSize {
                width_px: 8,
                height_px: 480,
            },
            ..WorldConfig::default()
        };
        let err = cfg.validate().unwrap_err();
        assert!(matches!(
            err,
            WorldError::ImageSize {
                view: "hand",
                width_px: 8,
                ..
            }
        ));
        assert!(err.to_string().contains("hand"));
    }
}
