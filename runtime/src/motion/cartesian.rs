//! Jerk-limited Cartesian interpolation of the TCP towards timed waypoints.
//!
//! Ruckig runs on `[x, y, z, rx, ry, rz]`: the position and the rotation vector `r` of
//! `q = exp(r) * q_ref`. The reference `q_ref` is re-anchored at the current orientation whenever
//! `|r|` grows past a threshold (or a target lies far from it), carrying velocity and acceleration
//! over through the left Jacobian, so the orientation never meets a wrap-around at `|r| = pi`.

use glam::{DQuat, DVec3};

use super::ruckig6::{
    ControlInterface, InputParameter, OutputParameter, Ruckig, RuckigResult, Synchronization,
};
use super::{MotionError, MotionLimits, TcpPose, TcpTwist, rotation};

/// `|r|` past which the reference is re-anchored `[rad]`.
pub const REANCHOR_RAD: f64 = 1.0;
/// A target farther than this from the reference re-anchors it first `[rad]`.
const TARGET_REANCHOR_RAD: f64 = std::f64::consts::FRAC_PI_2;
/// Share of the velocity limit a waypoint's pass-through velocity is clamped to.
const TARGET_VELOCITY_SHARE: f64 = 0.95;
/// Relative step inside the acceleration limits for a second plan after a numerical failure.
const LIMIT_NUDGE: f64 = 1e-6;

/// A waypoint to pass at a given time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CartesianTarget {
    /// Pose to reach.
    pub pose: TcpPose,
    /// Velocity to pass it with (clamped into the limits).
    pub twist: TcpTwist,
    /// When it is due `[ns, CLOCK_MONOTONIC]`.
    pub due_ns: u64,
}

/// The commanded state after one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CartesianStep {
    /// Commanded pose.
    pub pose: TcpPose,
    /// Commanded velocity.
    pub twist: TcpTwist,
    /// Ruckig's result; an error means the interpolator fell back to a controlled stop.
    pub result: RuckigResult,
    /// How late the current target will be reached, as last planned `[ns]`; 0 while stopping.
    pub lag_ns: u64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Goal {
    Stop,
    Target(CartesianTarget),
}

/// Jerk-limited TCP interpolator; allocates only in [`CartesianInterpolator::new`].
pub struct CartesianInterpolator {
    otg: Ruckig,
    input: InputParameter,
    output: OutputParameter,
    limits: MotionLimits,
    reference: DQuat,
    goal: Goal,
    /// Time from the current state until the target is due `[s]` (negative when overdue).
    due_in_s: f64,
    lag_ns: u64,
}

impl CartesianInterpolator {
    /// At rest at `pose`, stepping every `period_ns`.
    pub fn new(limits: &MotionLimits, period_ns: u64, pose: TcpPose) -> Result<Self, MotionError> {
        limits.validate()?;
        let (v, a, j) = limits.axes();
        let mut interp = Self {
            otg: Ruckig::new(period_ns as f64 * 1e-9)?,
            input: InputParameter::at_rest([0.0; 6], v, a, j),
            output: OutputParameter::default(),
            limits: *limits,
            reference: pose.orientation,
            goal: Goal::Stop,
            due_in_s: 0.0,
            lag_ns: 0,
        };
        interp.reset(pose);
        Ok(interp)
    }

    /// Forgets all motion: at rest at `pose` (e.g. the measured pose after a fault), stopped.
    pub fn reset(&mut self, pose: TcpPose) {
        self.reference = pose.orientation.normalize();
        let p = pose.position_m;
        let (v, a, j) = self.limits.axes();
        self.input = InputParameter::at_rest([p.x, p.y, p.z, 0.0, 0.0, 0.0], v, a, j);
        self.apply_stop();
        self.otg.reset();
    }

    /// Heads for `target`, planned from `now_ns` (the time of the current state). Calling it again
    /// with the same target changes nothing, so it can be called every cycle.
    pub fn track(&mut self, target: &CartesianTarget, now_ns: u64) {
        if self.goal == Goal::Target(*target) {
            return;
        }
        self.goal = Goal::Target(*target);
        self.due_in_s = (target.due_ns as i128 - now_ns as i128) as f64 * 1e-9;
        self.lag_ns = 0;
        self.input.control_interface = ControlInterface::Position;
        self.input.synchronization = Synchronization::Phase;
        if rotation::log(target.pose.orientation * self.reference.inverse()).length()
            > TARGET_REANCHOR_RAD
        {
            self.reanchor();
        } else {
            self.aim_at_target();
        }
    }

    /// Decelerates to zero velocity within the acceleration and jerk limits, then holds.
    pub fn stop(&mut self) {
        if self.goal != Goal::Stop {
            self.apply_stop();
        }
    }

    fn apply_stop(&mut self) {
        self.goal = Goal::Stop;
        self.lag_ns = 0;
        self.input.control_interface = ControlInterface::Velocity;
        self.input.synchronization = Synchronization::Phase;
        self.input.target_velocity = [0.0; 6];
        self.input.target_acceleration = [0.0; 6];
        self.input.max_acceleration = self.limits.axes().1;
        self.input.minimum_duration_s = 0.0;
    }

    /// Steps one cycle. Allocates nothing.
    pub fn update(&mut self) -> CartesianStep {
        if self.rotation_vector().length() > REANCHOR_RAD {
            self.reanchor();
        }
        let mut result = self.otg.update(&self.input, &mut self.output);
        if result.is_error() && self.input.control_interface == ControlInterface::Position {
            // Ruckig 0.19.4 fails step 1 on profiles that exactly touch the acceleration limit
            // (e.g. rest to rest over 2 a^3 / j^2 plus rounding): plan again just inside it.
            for a in &mut self.input.max_acceleration {
                *a *= 1.0 - LIMIT_NUDGE;
            }
            result = self.otg.update(&self.input, &mut self.output);
        }
        if result.is_error() {
            // A plan that cannot be met: stop within limits and report why.
            self.stop();
            if !self.otg.update(&self.input, &mut self.output).is_error() {
                self.output.pass_to_input(&mut self.input);
            }
        } else {
            if self.output.new_calculation && matches!(self.goal, Goal::Target(_)) {
                let late_s = self.output.duration_s - self.due_in_s.max(0.0);
                self.lag_ns = (late_s.max(0.0) * 1e9) as u64;
            }
            self.output.pass_to_input(&mut self.input);
        }
        self.due_in_s -= self.otg.delta_time_s();
        CartesianStep {
            pose: self.pose(),
            twist: self.twist(),
            result,
            lag_ns: self.lag_ns,
        }
    }

    /// The current commanded pose.
    pub fn pose(&self) -> TcpPose {
        let p = &self.input.current_position;
        TcpPose {
            position_m: DVec3::new(p[0], p[1], p[2]),
            orientation: (rotation::exp(self.rotation_vector()) * self.reference).normalize(),
        }
    }

    /// The current commanded velocity.
    pub fn twist(&self) -> TcpTwist {
        let v = &self.input.current_velocity;
        TcpTwist {
            linear_m_s: DVec3::new(v[0], v[1], v[2]),
            angular_rad_s: rotation::jacobian_mul(self.rotation_vector(), self.rotation_rate()),
        }
    }

    fn rotation_vector(&self) -> DVec3 {
        DVec3::from_slice(&self.input.current_position[3..6])
    }

    fn rotation_rate(&self) -> DVec3 {
        DVec3::from_slice(&self.input.current_velocity[3..6])
    }

    /// Moves the reference to the current orientation: `r = 0`, `dr/dt = w`, `d2r/dt2 = dw/dt`.
    fn reanchor(&mut self) {
        let r = self.rotation_vector();
        let v = self.rotation_rate();
        let a = DVec3::from_slice(&self.input.current_acceleration[3..6]);
        let w = rotation::jacobian_mul(r, v);
        let dw = rotation::angular_acceleration(r, v, a);
        self.reference = (rotation::exp(r) * self.reference).normalize();
        self.input.current_position[3..6].copy_from_slice(&[0.0; 3]);
        self.input.current_velocity[3..6].copy_from_slice(&w.to_array());
        self.input.current_acceleration[3..6].copy_from_slice(&dw.to_array());
        if matches!(self.goal, Goal::Target(_)) {
            self.aim_at_target();
        }
    }

    /// Writes the target (in the current reference) and the remaining time into Ruckig's input.
    fn aim_at_target(&mut self) {
        let Goal::Target(target) = self.goal else {
            return;
        };
        let p = target.pose.position_m;
        let r = rotation::log(target.pose.orientation * self.reference.inverse());
        let dr = rotation::jacobian_inv_mul(r, target.twist.angular_rad_s);
        let lin = target.twist.linear_m_s;
        let v_max = self.input.max_velocity;
        let velocity = [lin.x, lin.y, lin.z, dr.x, dr.y, dr.z];
        self.input.target_position = [p.x, p.y, p.z, r.x, r.y, r.z];
        for (i, (&v, &max)) in velocity.iter().zip(v_max.iter()).enumerate() {
            let max = max * TARGET_VELOCITY_SHARE;
            self.input.target_velocity[i] = if v.is_finite() {
                v.clamp(-max, max)
            } else {
                0.0
            };
        }
        self.input.target_acceleration = [0.0; 6];
        self.input.max_acceleration = self.limits.axes().1;
        self.input.minimum_duration_s = self.due_in_s.max(0.0);
    }
}
