//! The commanded velocity's path to what the device asks for, within the servo's velocity,
//! acceleration and jerk limits: a hand that slams the cap to full deflection gets a ramp, not
//! a step, and the chunks built from it never ask the servo for more than it would do anyway.

use glam::DVec3;

use flowrt_runtime::motion::TcpTwist;
use rt_config::{Limits, Servo};

/// One vector quantity (linear or angular) on its way to a target velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis {
    velocity: DVec3,
    acceleration: DVec3,
    limits: Limits,
}

impl Axis {
    fn new(limits: Limits) -> Self {
        Self {
            velocity: DVec3::ZERO,
            acceleration: DVec3::ZERO,
            limits,
        }
    }

    /// Advances `dt_s` toward `target`. The acceleration wanted is the one that closes the gap
    /// within the time the jerk limit needs to bring the acceleration back to zero, so the
    /// velocity arrives without overshoot worth a hand's notice.
    fn step(&mut self, target: DVec3, dt_s: f64) {
        let l = self.limits;
        let target = target.clamp_length_max(l.velocity);
        let gap = target - self.velocity;
        // Braking from acceleration a at jerk j covers a^2 / 2j of velocity: aim for the
        // acceleration whose braking covers the gap.
        let wanted = (2.0 * l.jerk * gap.length()).sqrt().min(l.acceleration);
        let wanted = gap.normalize_or_zero() * wanted;
        let change = (wanted - self.acceleration).clamp_length_max(l.jerk * dt_s);
        self.acceleration = (self.acceleration + change).clamp_length_max(l.acceleration);
        let next = self.velocity + self.acceleration * dt_s;
        // Never step past the target (the last step of a ramp).
        let past = (next - self.velocity).length() >= gap.length();
        if past {
            self.velocity = target;
            self.acceleration = DVec3::ZERO;
        } else {
            self.velocity = next.clamp_length_max(l.velocity);
        }
    }
}

/// The shaped twist, linear and angular.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaping {
    linear: Axis,
    angular: Axis,
}

impl Shaping {
    /// At rest, within `servo`'s translation and rotation limits.
    pub fn new(servo: &Servo) -> Self {
        Self {
            linear: Axis::new(servo.translation()),
            angular: Axis::new(servo.rotation()),
        }
    }

    /// Advances `dt_s` toward `target`; returns the shaped twist.
    pub fn step(&mut self, target: &TcpTwist, dt_s: f64) -> TcpTwist {
        self.linear.step(target.linear_m_s, dt_s);
        self.angular.step(target.angular_rad_s, dt_s);
        self.twist()
    }

    pub fn twist(&self) -> TcpTwist {
        TcpTwist {
            linear_m_s: self.linear.velocity,
            angular_rad_s: self.angular.velocity,
        }
    }

    /// Stops at once (the device is gone: the servo brakes the arm within its limits).
    pub fn halt(&mut self) {
        for a in [&mut self.linear, &mut self.angular] {
            a.velocity = DVec3::ZERO;
            a.acceleration = DVec3::ZERO;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_S: f64 = 0.005;

    fn target(v: DVec3) -> TcpTwist {
        TcpTwist {
            linear_m_s: v,
            angular_rad_s: DVec3::ZERO,
        }
    }

    /// Runs `steps` toward `v`, returning each step's velocity.
    fn run(s: &mut Shaping, v: DVec3, steps: usize) -> Vec<DVec3> {
        (0..steps)
            .map(|_| s.step(&target(v), DT_S).linear_m_s)
            .collect()
    }

    #[test]
    fn a_step_of_the_device_becomes_a_ramp_within_the_servos_limits() {
        let servo = Servo {
            max_lin_acc_m_s2: 1.0,
            max_lin_jerk_m_s3: 20.0,
            ..rt_config::Config::default().servo
        };
        let mut s = Shaping::new(&servo);
        // From rest.
        let v: Vec<DVec3> = std::iter::once(DVec3::ZERO)
            .chain(run(&mut s, DVec3::new(0.1, 0.0, 0.0), 400))
            .collect();
        let mut last_a = 0.0;
        // Up to the step that lands on the target (a ramp's last, shorter step).
        let landing = v.iter().position(|v| v.x == 0.1).unwrap();
        for w in v[..landing].windows(2) {
            let a = (w[1] - w[0]).length() / DT_S;
            assert!(a <= 1.0 + 1e-9, "acceleration {a}");
            assert!((a - last_a).abs() / DT_S <= 20.0 + 1e-6, "jerk");
            last_a = a;
        }
        assert!((v.last().unwrap().x - 0.1).abs() < 1e-9, "{:?}", v.last());
        // It took time: no step.
        assert!(v[1].x < 0.001);
        // And it never overshot.
        assert!(v.iter().all(|v| v.x <= 0.1 + 1e-12));
    }

    #[test]
    fn the_target_is_capped_at_the_servos_velocity_limit() {
        let servo = rt_config::Config::default().servo;
        let mut s = Shaping::new(&servo);
        let v = run(&mut s, DVec3::new(5.0, 0.0, 0.0), 2000);
        assert!((v.last().unwrap().length() - servo.max_lin_vel_m_s).abs() < 1e-9);
    }

    #[test]
    fn letting_go_ramps_down_to_rest() {
        let servo = rt_config::Config::default().servo;
        let mut s = Shaping::new(&servo);
        run(&mut s, DVec3::new(0.0, 0.08, 0.0), 400);
        let v = run(&mut s, DVec3::ZERO, 400);
        assert_eq!(*v.last().unwrap(), DVec3::ZERO);
        assert!(v[0].y > 0.07, "no jump to zero: {:?}", v[0]);
    }
}
