//! The errors a caller of the world can cause, each naming the value and the fix.

use crate::ObjectKind;

/// Why a world could not be built, stepped or rendered.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WorldError {
    #[error(
        "world.task = {task} is not a task of the paper: use 1..=5 (1 push left, 2 push left past the red box, 3 push right, 4 push right past the red box, 5 wipe the pea off)"
    )]
    UnknownTask { task: u32 },
    #[error(
        "world.scenario = {value:?} is unknown: use \"seen\" (start on a marker) or \"unseen\" (start elsewhere)"
    )]
    UnknownScenario { value: String },
    #[error(
        "{view} view size {width_px}x{height_px} is unusable: both sides must be in 16..=4096 pixels"
    )]
    ImageSize {
        view: &'static str,
        width_px: u32,
        height_px: u32,
    },
    #[error(
        "{what} buffer holds {got} bytes but a {width_px}x{height_px} image needs {expected}: loan a slice of that length"
    )]
    BufferSize {
        what: &'static str,
        expected: usize,
        got: usize,
        width_px: u32,
        height_px: u32,
    },
    #[error(
        "TCP pose {pose:?} has a non-finite component: pass the robot's actual TCP pose (metres, rotation vector in radians)"
    )]
    NonFiniteTcp { pose: [f64; 6] },
    #[error("step dt = {dt_s} s is not usable: pass a finite period in (0, 1] seconds")]
    StepPeriod { dt_s: f64 },
    #[error(
        "gripper width {width_m} m is outside 0..={max_m} m: pass the gripper's opening in metres"
    )]
    GripperWidth { width_m: f64, max_m: f64 },
    #[error(
        "object {index} is not on the table (objects on it: {on_table:?}): pass the index of an object in World::objects that has not fallen"
    )]
    NoSuchObject { index: usize, on_table: Vec<usize> },
    #[error(
        "cannot grasp object {index} ({kind:?} at {object_xy_m:?} m): the fingertips at {tip_m:?} m must be over it and at most 1 cm above its top at z = {top_m} m"
    )]
    OutOfReach {
        index: usize,
        kind: ObjectKind,
        tip_m: [f32; 3],
        object_xy_m: [f32; 2],
        top_m: f32,
    },
    #[error(
        "flick of {dv_m_s:?} m/s is not usable: pass a finite velocity change of at most {max_m_s} m/s"
    )]
    Flick { dv_m_s: [f32; 2], max_m_s: f32 },
    #[error(
        "behavior {value:?} is unknown: use \"grasp-carry\", \"flick\", \"slide\" or \"fast-push\""
    )]
    UnknownBehavior { value: String },
    #[error(
        "human demonstrations of task {task} are not scripted: they cover the pushing tasks 1..=4; record task 5 with the robot"
    )]
    HumanTask { task: u8 },
}
