//! The simulated arm: joint state, UR's joint limits, servo tracking with lookahead and gain, and
//! the checks that raise a protective stop.

use flowrt_runtime::{
    kinematics::{Kinematics, UrModel},
    motion::TcpPose,
};
use std::f64::consts::{PI, TAU};

/// Joint limits of UR5 / UR5e: +-360 deg on every joint, 180 deg/s (REFERENCE.md).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    pub q_min_rad: [f64; 6],
    pub q_max_rad: [f64; 6],
    pub qd_max_rad_s: f64,
    pub qdd_max_rad_s2: f64,
}

impl Default for JointLimits {
    fn default() -> Self {
        JointLimits {
            q_min_rad: [-TAU; 6],
            q_max_rad: [TAU; 6],
            qd_max_rad_s: PI,
            qdd_max_rad_s2: 15.0,
        }
    }
}

/// An axis-aligned box the TCP must stay in (the controller's safety planes, simplified).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Workspace {
    pub min_m: [f64; 3],
    pub max_m: [f64; 3],
}

impl Workspace {
    pub fn contains(&self, p: &[f64; 3]) -> bool {
        (0..3).all(|i| p[i] >= self.min_m[i] && p[i] <= self.max_m[i])
    }
}

/// Why a commanded motion raised a protective stop.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Violation {
    #[error("joint {joint} target {target_rad:.3} rad is beyond its limit")]
    JointLimit { joint: usize, target_rad: f64 },
    #[error("TCP target {position_m:?} m is outside the workspace")]
    Workspace { position_m: [f64; 3] },
    #[error("TCP target {pose:?} is out of reach (no inverse kinematics solution)")]
    Unreachable { pose: [f64; 6] },
    #[error("joint target is not a finite number")]
    NotFinite,
}

pub struct Arm {
    kin: Kinematics,
    limits: JointLimits,
    workspace: Workspace,
    q_rad: [f64; 6],
    qd_rad_s: [f64; 6],
    /// The servo target after lookahead smoothing.
    target_q_rad: [f64; 6],
    tcp: [f64; 6],
    tcp_speed: [f64; 6],
    /// The controller's speed scaling (slider and Reduced mode): servo motion runs on a clock
    /// this much slower.
    speed_scaling: f64,
}

impl Arm {
    pub fn new(
        model: UrModel,
        tcp_offset: TcpPose,
        limits: JointLimits,
        workspace: Workspace,
        q_rad: [f64; 6],
    ) -> Arm {
        let kin = Kinematics::new(model, tcp_offset);
        let tcp = kin.forward(&q_rad).to_ur();
        Arm {
            kin,
            limits,
            workspace,
            q_rad,
            qd_rad_s: [0.0; 6],
            target_q_rad: q_rad,
            tcp,
            tcp_speed: [0.0; 6],
            speed_scaling: 1.0,
        }
    }

    /// Servo motion from now on runs at `scaling` (0..=1) of real time.
    pub fn set_speed_scaling(&mut self, scaling: f64) {
        self.speed_scaling = scaling.clamp(0.0, 1.0);
    }

    pub fn q_rad(&self) -> [f64; 6] {
        self.q_rad
    }

    pub fn qd_rad_s(&self) -> [f64; 6] {
        self.qd_rad_s
    }

    pub fn target_q_rad(&self) -> [f64; 6] {
        self.target_q_rad
    }

    pub fn tcp_pose(&self) -> [f64; 6] {
        self.tcp
    }

    pub fn tcp_speed(&self) -> [f64; 6] {
        self.tcp_speed
    }

    pub fn target_tcp_pose(&self) -> [f64; 6] {
        self.kin.forward(&self.target_q_rad).to_ur()
    }

    /// The joints for a TCP pose target, nearest the current joints (the controller's
    /// `get_inverse_kin(pose, qnear = actual)`), after the workspace check.
    pub fn joints_for(&self, pose: &[f64; 6]) -> Result<[f64; 6], Violation> {
        let position_m = [pose[0], pose[1], pose[2]];
        if !pose.iter().all(|v| v.is_finite()) {
            return Err(Violation::NotFinite);
        }
        if !self.workspace.contains(&position_m) {
            return Err(Violation::Workspace { position_m });
        }
        self.kin
            .inverse_nearest(&TcpPose::from_ur(*pose), &self.q_rad)
            .ok_or(Violation::Unreachable { pose: *pose })
    }

    /// One period of `servoj(q, t = dt, lookahead_time, gain)`. The target is low-passed with the
    /// lookahead time; the joints follow it with a time constant that shrinks as the gain grows
    /// (lookahead 0.1 s, gain 300: 0.1 s), within the speed and acceleration limits. A target beyond
    /// the joint limits or outside the workspace is refused. Below full speed scaling all of it
    /// runs on the controller's slowed clock, as servoj does under the speed slider: the arm
    /// follows a target that moves at full speed with a lag that grows as the scaling falls.
    pub fn servo_step(
        &mut self,
        q_cmd_rad: &[f64; 6],
        lookahead_time_s: f64,
        gain: f64,
        dt_s: f64,
    ) -> Result<(), Violation> {
        for (joint, &q) in q_cmd_rad.iter().enumerate() {
            if !q.is_finite() {
                return Err(Violation::NotFinite);
            }
            if q < self.limits.q_min_rad[joint] || q > self.limits.q_max_rad[joint] {
                return Err(Violation::JointLimit {
                    joint,
                    target_rad: q,
                });
            }
        }
        let tcp = self.kin.forward(q_cmd_rad).position_m;
        let position_m = [tcp.x, tcp.y, tcp.z];
        if !self.workspace.contains(&position_m) {
            return Err(Violation::Workspace { position_m });
        }
        let lookahead_s = lookahead_time_s.clamp(0.03, 0.2);
        let gain = gain.clamp(100.0, 2000.0);
        let scaled_dt_s = dt_s * self.speed_scaling;
        let smoothing = (scaled_dt_s / lookahead_s).min(1.0);
        let tau_s = (lookahead_s * 300.0 / gain).max(dt_s);
        let mut qd = [0.0; 6];
        for j in 0..6 {
            self.target_q_rad[j] += (q_cmd_rad[j] - self.target_q_rad[j]) * smoothing;
            qd[j] = (self.target_q_rad[j] - self.q_rad[j]) / tau_s * self.speed_scaling;
        }
        self.move_with(qd, dt_s);
        Ok(())
    }

    /// Moves the joints by `dq_rad` at once, as a pendant jog or freedrive leaves them (the
    /// motion itself is not simulated: nothing streams while a person moves the arm).
    pub fn jog(&mut self, dq_rad: &[f64; 6]) {
        for (q, d) in self.q_rad.iter_mut().zip(dq_rad) {
            *q += d;
        }
        self.target_q_rad = self.q_rad;
        self.qd_rad_s = [0.0; 6];
        self.tcp = self.kin.forward(&self.q_rad).to_ur();
        self.tcp_speed = [0.0; 6];
    }

    /// One period of `stopj(decel)`: every joint slows at `decel_rad_s2` until it stands.
    pub fn stop_step(&mut self, decel_rad_s2: f64, dt_s: f64) {
        let dv = decel_rad_s2.abs().max(1e-3) * dt_s;
        let mut qd = self.qd_rad_s;
        for v in &mut qd {
            *v = if v.abs() <= dv {
                0.0
            } else {
                *v - dv * v.signum()
            };
        }
        self.target_q_rad = self.q_rad;
        self.integrate(qd, dt_s);
    }

    /// Heads for `qd_want` within the acceleration limit and the speed limit at the speed
    /// scaling (slowing down is never scaled: a paused arm still stops).
    fn move_with(&mut self, qd_want: [f64; 6], dt_s: f64) {
        let dv = self.limits.qdd_max_rad_s2 * dt_s;
        let qd_max = self.limits.qd_max_rad_s * self.speed_scaling;
        let mut qd = [0.0; 6];
        for j in 0..6 {
            let v = qd_want[j].clamp(self.qd_rad_s[j] - dv, self.qd_rad_s[j] + dv);
            qd[j] = v.clamp(-qd_max, qd_max);
        }
        self.integrate(qd, dt_s);
    }

    fn integrate(&mut self, qd: [f64; 6], dt_s: f64) {
        for (q, v) in self.q_rad.iter_mut().zip(qd) {
            *q += v * dt_s;
        }
        self.qd_rad_s = qd;
        let tcp = self.kin.forward(&self.q_rad).to_ur();
        let before = TcpPose::from_ur(self.tcp);
        let after = TcpPose::from_ur(tcp);
        let v = (after.position_m - before.position_m) / dt_s;
        let w = (after.orientation * before.orientation.inverse()).to_scaled_axis() / dt_s;
        self.tcp_speed = [v.x, v.y, v.z, w.x, w.y, w.z];
        self.tcp = tcp;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const START: [f64; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
    const BIG: Workspace = Workspace {
        min_m: [-2.0; 3],
        max_m: [2.0; 3],
    };

    fn arm() -> Arm {
        Arm::new(
            UrModel::Ur5e,
            TcpPose::IDENTITY,
            JointLimits::default(),
            BIG,
            START,
        )
    }

    #[test]
    fn servo_converges_on_a_joint_target_within_speed_limits() {
        let mut a = arm();
        let mut target = START;
        target[0] += 0.3;
        for _ in 0..1000 {
            a.servo_step(&target, 0.1, 300.0, 0.002).unwrap();
            assert!(a.qd_rad_s().iter().all(|v| v.abs() <= PI + 1e-12));
        }
        assert!((a.q_rad()[0] - target[0]).abs() < 1e-6, "{:?}", a.q_rad());
    }

    #[test]
    fn at_half_speed_scaling_the_arm_takes_twice_as_long_to_its_target() {
        // A step small enough that no speed or acceleration limit bounds the response.
        let mut target = START;
        target[0] += 0.01;
        let steps_to_halfway = |scaling: f64| {
            let mut a = arm();
            a.set_speed_scaling(scaling);
            (1..=10_000)
                .find(|_| {
                    a.servo_step(&target, 0.1, 300.0, 0.002).unwrap();
                    a.q_rad()[0] - START[0] >= 0.005
                })
                .unwrap_or(usize::MAX)
        };
        let (full, half) = (steps_to_halfway(1.0), steps_to_halfway(0.5));
        assert!(full > 10 && full < 1_000, "{full}");
        let ratio = half as f64 / full as f64;
        assert!(
            (ratio - 2.0).abs() < 0.05,
            "{half} / {full} steps = {ratio}"
        );
        assert_eq!(steps_to_halfway(0.0), usize::MAX, "paused");
    }

    #[test]
    fn targets_beyond_limits_or_workspace_are_violations() {
        let mut a = arm();
        let mut target = START;
        target[1] = 7.0;
        assert_eq!(
            a.servo_step(&target, 0.1, 300.0, 0.002),
            Err(Violation::JointLimit {
                joint: 1,
                target_rad: 7.0
            })
        );
        let small = Workspace {
            min_m: [-0.1; 3],
            max_m: [0.1; 3],
        };
        let mut b = Arm::new(
            UrModel::Ur5e,
            TcpPose::IDENTITY,
            JointLimits::default(),
            small,
            START,
        );
        assert!(matches!(
            b.servo_step(&START, 0.1, 300.0, 0.002),
            Err(Violation::Workspace { .. })
        ));
        assert!(matches!(
            a.joints_for(&[3.0, 0.0, 0.5, 0.0, 0.0, 0.0]),
            Err(Violation::Workspace { .. })
        ));
        assert!(matches!(
            a.joints_for(&[1.2, 1.2, 1.2, 0.0, 0.0, 0.0]),
            Err(Violation::Unreachable { .. })
        ));
    }

    #[test]
    fn stop_decelerates_to_standstill() {
        let mut a = arm();
        let mut target = START;
        target[0] += 1.0;
        for _ in 0..100 {
            a.servo_step(&target, 0.1, 300.0, 0.002).unwrap();
        }
        assert!(a.qd_rad_s()[0] > 0.1);
        for _ in 0..2000 {
            a.stop_step(4.0, 0.002);
        }
        assert_eq!(a.qd_rad_s(), [0.0; 6]);
    }
}
