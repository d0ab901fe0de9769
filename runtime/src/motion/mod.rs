//! Jerk-limited motion of the TCP: an allocation-free 6-DoF Ruckig bridge and, on top, Cartesian
//! interpolation towards timed waypoints with rotation vectors that never wrap.
//!
//! ```
//! use flowrt_runtime::motion::{CartesianInterpolator, CartesianTarget, MotionLimits, TcpPose, TcpTwist};
//! let limits = MotionLimits {
//!     max_velocity_m_s: 0.25, max_acceleration_m_s2: 2.5, max_jerk_m_s3: 50.0,
//!     max_angular_velocity_rad_s: 1.0, max_angular_acceleration_rad_s2: 10.0, max_angular_jerk_rad_s3: 200.0,
//! };
//! let start = TcpPose::from_ur([0.4, 0.0, 0.3, 0.0, 3.14, 0.0]);
//! let mut interp = CartesianInterpolator::new(&limits, 2_000_000, start).unwrap();
//! let mut goal = start;
//! goal.position_m.x += 0.01;
//! interp.track(&CartesianTarget { pose: goal, twist: TcpTwist::default(), due_ns: 200_000_000 }, 0);
//! let mut step = interp.update();
//! for _ in 1..100 { step = interp.update(); }
//! assert!((step.pose.position_m - goal.position_m).length() < 1e-9);
//! assert_eq!(step.lag_ns, 0);
//! ```

mod cartesian;
mod limits;
mod ruckig6;

pub use cartesian::{CartesianInterpolator, CartesianStep, CartesianTarget, REANCHOR_RAD};
pub use flowrt_geometry::{TcpPose, TcpTwist, rotation};
pub use limits::MotionLimits;
pub use ruckig6::{
    ControlInterface, DOFS, InputParameter, OutputParameter, Ruckig, RuckigResult, Synchronization,
};

/// Why a motion generator could not be built.
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq)]
pub enum MotionError {
    /// The cycle time is not finite and positive.
    #[error("motion cycle time {delta_time_s} s must be finite and positive (check servo.period)")]
    InvalidCycle {
        /// The rejected cycle time `[s]`.
        delta_time_s: f64,
    },
    /// A limit is not finite and positive.
    #[error("motion limit {name} = {value} must be finite and positive (check [servo] limits)")]
    InvalidLimit {
        /// Which limit.
        name: &'static str,
        /// Its rejected value.
        value: f64,
    },
    /// Ruckig's state could not be allocated.
    #[error("out of memory while creating the Ruckig trajectory generator")]
    OutOfMemory,
}

#[cfg(test)]
mod tests;
