//! How a human demonstrator moves the task's object: behaviours other than the robot's pushing.

use std::fmt;
use std::str::FromStr;

use crate::WorldError;
use crate::tool::ToolKind;

/// One of the human behaviours of the demonstrations (the paper's "cross-behaviour" data).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Behavior {
    /// Pick the object up, carry it through the air and set it down at the goal.
    GraspCarry,
    /// Strike it from behind: it slides free until friction stops it; correct with more flicks.
    Flick,
    /// Press a finger on top and slide it in short strokes, lifting off and pausing between them.
    Slide,
    /// Push it with the fingertips like the robot, but several times faster.
    FastPush,
}

impl Behavior {
    /// Every behaviour, in the order `mixed` cycles through them.
    pub const ALL: [Behavior; 4] = [
        Behavior::GraspCarry,
        Behavior::Flick,
        Behavior::Slide,
        Behavior::FastPush,
    ];

    /// Its name on the command line and in recordings.
    pub fn name(self) -> &'static str {
        match self {
            Behavior::GraspCarry => "grasp-carry",
            Behavior::Flick => "flick",
            Behavior::Slide => "slide",
            Behavior::FastPush => "fast-push",
        }
    }

    /// The manipulators that perform it: a picker can grasp and push, but not flick or slide.
    pub fn tools(self) -> &'static [ToolKind] {
        match self {
            Behavior::GraspCarry | Behavior::FastPush => &[ToolKind::Hand, ToolKind::Picker],
            Behavior::Flick | Behavior::Slide => &[ToolKind::Hand],
        }
    }
}

impl fmt::Display for Behavior {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Behavior {
    type Err = WorldError;

    fn from_str(value: &str) -> Result<Self, WorldError> {
        Behavior::ALL
            .into_iter()
            .find(|b| b.name() == value)
            .ok_or_else(|| WorldError::UnknownBehavior {
                value: value.to_owned(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_others_are_named_in_the_error() {
        for b in Behavior::ALL {
            assert_eq!(b.name().parse::<Behavior>().unwrap(), b);
        }
        let err = "push".parse::<Behavior>().unwrap_err();
        assert!(err.to_string().contains("\"push\"") && err.to_string().contains("flick"));
    }
}
