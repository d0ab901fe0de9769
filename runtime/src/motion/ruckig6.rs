//! Allocation-free 6-DoF Ruckig: a thin bridge over `ruckig::Ruckig<6>` (std::array storage).
//!
//! The `ruckig` crate's own wrapper uses dynamic DoFs and rebuilds vectors on every update; this one
//! copies fixed arrays in place and exposes `minimum_duration`. Units are those of the caller's DoFs:
//! for a position in `u`, velocity is `u/s`, acceleration `u/s^2`, jerk `u/s^3`.

use std::ffi::c_void;
use std::ptr::NonNull;

// Keeps the crate's compiled Ruckig library linked; the bridge calls into it.
use ruckig as _;

use super::MotionError;

/// Degrees of freedom of the bridge.
pub const DOFS: usize = 6;

/// What Ruckig controls towards the target (`ruckig::ControlInterface`).
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlInterface {
    /// Full kinematic state: target position, velocity and acceleration.
    Position = 0,
    /// Target velocity and acceleration only; position and velocity limits are ignored.
    Velocity = 1,
}

/// How the DoFs are synchronised in time (`ruckig::Synchronization`).
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Synchronization {
    /// All DoFs reach the target at the same time.
    Time = 0,
    /// Synchronise only when necessary (non-zero target velocity or acceleration).
    TimeIfNecessary = 1,
    /// Straight line in DoF space when possible, else `Time`.
    Phase = 2,
    /// Every DoF independently.
    None = 3,
}

/// Result of an update (`ruckig::Result`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RuckigResult {
    /// On the way to the target.
    Working,
    /// The target state is reached.
    Finished,
    /// Unclassified error.
    Error,
    /// The input is invalid (non-finite, target outside limits, ...).
    ErrorInvalidInput,
    /// The trajectory duration exceeds numerical limits.
    ErrorTrajectoryDuration,
    /// The trajectory exceeds positional limits.
    ErrorPositionalLimits,
    /// Zero limits conflict with the requested motion.
    ErrorZeroLimits,
    /// Step 1 (extremal time) failed.
    ErrorExecutionTimeCalculation,
    /// Step 2 (synchronisation) failed.
    ErrorSynchronizationCalculation,
}

impl RuckigResult {
    fn from_code(code: i32) -> Self {
        match code {
            0 => Self::Working,
            1 => Self::Finished,
            -100 => Self::ErrorInvalidInput,
            -101 => Self::ErrorTrajectoryDuration,
            -102 => Self::ErrorPositionalLimits,
            -104 => Self::ErrorZeroLimits,
            -110 => Self::ErrorExecutionTimeCalculation,
            -111 => Self::ErrorSynchronizationCalculation,
            _ => Self::Error,
        }
    }

    /// Whether no new state was produced.
    pub fn is_error(self) -> bool {
        !matches!(self, Self::Working | Self::Finished)
    }
}

/// Input of one update, laid out as the C++ bridge reads it.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputParameter {
    /// Current position `[u]`.
    pub current_position: [f64; DOFS],
    /// Current velocity `[u/s]`.
    pub current_velocity: [f64; DOFS],
    /// Current acceleration `[u/s^2]`.
    pub current_acceleration: [f64; DOFS],
    /// Target position `[u]` (ignored by `ControlInterface::Velocity`).
    pub target_position: [f64; DOFS],
    /// Target velocity `[u/s]`.
    pub target_velocity: [f64; DOFS],
    /// Target acceleration `[u/s^2]`.
    pub target_acceleration: [f64; DOFS],
    /// Velocity limit, symmetric `[u/s]`.
    pub max_velocity: [f64; DOFS],
    /// Acceleration limit, symmetric `[u/s^2]`.
    pub max_acceleration: [f64; DOFS],
    /// Jerk limit, symmetric `[u/s^3]`.
    pub max_jerk: [f64; DOFS],
    /// Shortest allowed trajectory duration `[s]`; 0 constrains nothing.
    pub minimum_duration_s: f64,
    /// What is controlled.
    pub control_interface: ControlInterface,
    /// How DoFs are synchronised.
    pub synchronization: Synchronization,
}

impl InputParameter {
    /// At rest at `position` with the given limits, target = current, time synchronisation.
    pub fn at_rest(
        position: [f64; DOFS],
        max_velocity: [f64; DOFS],
        max_acceleration: [f64; DOFS],
        max_jerk: [f64; DOFS],
    ) -> Self {
        Self {
            current_position: position,
            current_velocity: [0.0; DOFS],
            current_acceleration: [0.0; DOFS],
            target_position: position,
            target_velocity: [0.0; DOFS],
            target_acceleration: [0.0; DOFS],
            max_velocity,
            max_acceleration,
            max_jerk,
            minimum_duration_s: 0.0,
            control_interface: ControlInterface::Position,
            synchronization: Synchronization::Time,
        }
    }
}

/// State after one update, written in place by the C++ bridge.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OutputParameter {
    /// Position one cycle later `[u]`.
    pub new_position: [f64; DOFS],
    /// Velocity one cycle later `[u/s]`.
    pub new_velocity: [f64; DOFS],
    /// Acceleration one cycle later `[u/s^2]`.
    pub new_acceleration: [f64; DOFS],
    /// Time on the current trajectory `[s]`.
    pub time_s: f64,
    /// Duration of the current trajectory `[s]`.
    pub duration_s: f64,
    /// Compute time of this update `[us]`.
    pub calculation_duration_us: f64,
    /// Whether this update calculated a new trajectory.
    pub new_calculation: bool,
}

impl OutputParameter {
    /// Makes the new state the current state of `input` (Ruckig's `pass_to_input`).
    pub fn pass_to_input(&self, input: &mut InputParameter) {
        input.current_position = self.new_position;
        input.current_velocity = self.new_velocity;
        input.current_acceleration = self.new_acceleration;
    }
}

unsafe extern "C" {
    fn flowrt_ruckig6_new(delta_time_s: f64) -> *mut c_void;
    fn flowrt_ruckig6_delete(handle: *mut c_void);
    fn flowrt_ruckig6_reset(handle: *mut c_void);
    fn flowrt_ruckig6_update(
        handle: *mut c_void,
        input: *const InputParameter,
        output: *mut OutputParameter,
    ) -> i32;
}

/// A 6-DoF online trajectory generator stepping by a fixed cycle time.
///
/// ```
/// use flowrt_runtime::motion::{InputParameter, OutputParameter, Ruckig, RuckigResult};
/// let mut otg = Ruckig::new(0.002).unwrap();
/// let mut input = InputParameter::at_rest([0.0; 6], [1.0; 6], [10.0; 6], [100.0; 6]);
/// input.target_position = [0.1; 6];
/// let mut output = OutputParameter::default();
/// let mut result = RuckigResult::Working;
/// while result == RuckigResult::Working {
///     result = otg.update(&input, &mut output);
///     output.pass_to_input(&mut input);
/// }
/// assert_eq!(result, RuckigResult::Finished);
/// assert!((input.current_position[0] - 0.1).abs() < 1e-9);
/// ```
pub struct Ruckig {
    handle: NonNull<c_void>,
    delta_time_s: f64,
}

// SAFETY: the C++ object is owned exclusively by this value and has no thread affinity.
unsafe impl Send for Ruckig {}

impl Ruckig {
    /// Allocates the generator (the only allocation) for a cycle of `delta_time_s` seconds.
    pub fn new(delta_time_s: f64) -> Result<Self, MotionError> {
        if !(delta_time_s.is_finite() && delta_time_s > 0.0) {
            return Err(MotionError::InvalidCycle { delta_time_s });
        }
        // SAFETY: plain constructor call; a null return (allocation failure) is handled below.
        let raw = unsafe { flowrt_ruckig6_new(delta_time_s) };
        let handle = NonNull::new(raw).ok_or(MotionError::OutOfMemory)?;
        Ok(Self {
            handle,
            delta_time_s,
        })
    }

    /// Cycle time `[s]`.
    pub fn delta_time_s(&self) -> f64 {
        self.delta_time_s
    }

    /// Steps one cycle towards `input`'s target; recalculates only when `input` changed. Allocates
    /// nothing. On an error `output` is left unchanged.
    pub fn update(&mut self, input: &InputParameter, output: &mut OutputParameter) -> RuckigResult {
        // SAFETY: the handle is live; both structs are #[repr(C)] mirrors of the bridge's structs and
        // the enums are #[repr(i32)] with only valid discriminants.
        let code = unsafe { flowrt_ruckig6_update(self.handle.as_ptr(), input, output) };
        RuckigResult::from_code(code)
    }

    /// Forces a new calculation at the next update.
    pub fn reset(&mut self) {
        // SAFETY: the handle is live.
        unsafe { flowrt_ruckig6_reset(self.handle.as_ptr()) }
    }
}

impl Drop for Ruckig {
    fn drop(&mut self) {
        // SAFETY: the handle came from flowrt_ruckig6_new and is deleted once.
        unsafe { flowrt_ruckig6_delete(self.handle.as_ptr()) }
    }
}
