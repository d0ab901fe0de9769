//! The errors a caller of the world can cause, each naming the value and the fix.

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
}
