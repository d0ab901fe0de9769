//! Kinematic limits of the TCP, applied per Cartesian axis of translation and per component of the
//! rotation-vector rate, as Ruckig applies them.
//!
//! Because the left Jacobian never lengthens a vector, `|w| <= |dr/dt| <= sqrt(3) * max_angular_velocity_rad_s`;
//! use [`MotionLimits::from_norms`] when a limit must bound the norm.

use super::MotionError;
use super::ruckig6::DOFS;

/// Per-axis limits of the TCP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionLimits {
    /// Translational velocity per axis `[m/s]`.
    pub max_velocity_m_s: f64,
    /// Translational acceleration per axis `[m/s^2]`.
    pub max_acceleration_m_s2: f64,
    /// Translational jerk per axis `[m/s^3]`.
    pub max_jerk_m_s3: f64,
    /// Rotation-vector rate per component `[rad/s]`.
    pub max_angular_velocity_rad_s: f64,
    /// Rotation-vector acceleration per component `[rad/s^2]`.
    pub max_angular_acceleration_rad_s2: f64,
    /// Rotation-vector jerk per component `[rad/s^3]`.
    pub max_angular_jerk_rad_s3: f64,
}

impl MotionLimits {
    /// Per-axis limits whose vector norms stay within the given norms (each divided by `sqrt(3)`).
    pub fn from_norms(norms: MotionLimits) -> Self {
        let k = 1.0 / 3f64.sqrt();
        Self {
            max_velocity_m_s: norms.max_velocity_m_s * k,
            max_acceleration_m_s2: norms.max_acceleration_m_s2 * k,
            max_jerk_m_s3: norms.max_jerk_m_s3 * k,
            max_angular_velocity_rad_s: norms.max_angular_velocity_rad_s * k,
            max_angular_acceleration_rad_s2: norms.max_angular_acceleration_rad_s2 * k,
            max_angular_jerk_rad_s3: norms.max_angular_jerk_rad_s3 * k,
        }
    }

    /// Per-axis limits that keep the norms within `[servo]`'s translational and rotational limits.
    pub fn from_config(servo: &rt_config::Servo) -> Self {
        let (t, r) = (servo.translation(), servo.rotation());
        Self::from_norms(Self {
            max_velocity_m_s: t.velocity,
            max_acceleration_m_s2: t.acceleration,
            max_jerk_m_s3: t.jerk,
            max_angular_velocity_rad_s: r.velocity,
            max_angular_acceleration_rad_s2: r.acceleration,
            max_angular_jerk_rad_s3: r.jerk,
        })
    }

    /// Rejects a limit that is not finite and positive, naming it.
    pub fn validate(&self) -> Result<(), MotionError> {
        for (name, value) in [
            ("max_velocity_m_s", self.max_velocity_m_s),
            ("max_acceleration_m_s2", self.max_acceleration_m_s2),
            ("max_jerk_m_s3", self.max_jerk_m_s3),
            (
                "max_angular_velocity_rad_s",
                self.max_angular_velocity_rad_s,
            ),
            (
                "max_angular_acceleration_rad_s2",
                self.max_angular_acceleration_rad_s2,
            ),
            ("max_angular_jerk_rad_s3", self.max_angular_jerk_rad_s3),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(MotionError::InvalidLimit { name, value });
            }
        }
        Ok(())
    }

    /// Velocity, acceleration and jerk limits of the six Ruckig DoFs `[x, y, z, rx, ry, rz]`.
    pub(crate) fn axes(&self) -> ([f64; DOFS], [f64; DOFS], [f64; DOFS]) {
        let six = |lin: f64, rot: f64| [lin, lin, lin, rot, rot, rot];
        (
            six(self.max_velocity_m_s, self.max_angular_velocity_rad_s),
            six(
                self.max_acceleration_m_s2,
                self.max_angular_acceleration_rad_s2,
            ),
            six(self.max_jerk_m_s3, self.max_angular_jerk_rad_s3),
        )
    }
}
