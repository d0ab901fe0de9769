//! Forward and analytic inverse kinematics of the UR5 and UR5e, shared by the servo and flowrt-ursim.
//!
//! Standard DH parameters from UR's published tables (REFERENCE.md): alpha = [pi/2, 0, 0, pi/2,
//! -pi/2, 0], theta offsets 0. Poses are the TCP in the base frame; a TCP offset (flange -> TCP)
//! is applied on both sides so the servo and the simulator agree on what "the pose" means.
//! The inverse has the classic eight branches (shoulder x wrist x elbow).
//!
//! ```
//! use flowrt_runtime::{kinematics::{Kinematics, UrModel}, motion::TcpPose};
//! let kin = Kinematics::new(UrModel::Ur5e, TcpPose::IDENTITY);
//! let q = [0.1, -1.2, 1.4, -1.6, -1.5, 0.3];
//! let pose = kin.forward(&q);
//! let back = kin.inverse_nearest(&pose, &q).expect("reachable");
//! assert!(back.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-9));
//! ```

use glam::{DMat4, DVec3, DVec4};

use crate::motion::TcpPose;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Which arm: selects the DH table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UrModel {
    /// e-Series UR5e.
    Ur5e,
    /// CB3 UR5.
    Ur5,
}

impl UrModel {
    /// The model's standard DH lengths.
    pub const fn dh(self) -> DhParams {
        match self {
            UrModel::Ur5e => DhParams {
                d1_m: 0.1625,
                a2_m: -0.425,
                a3_m: -0.3922,
                d4_m: 0.1333,
                d5_m: 0.0997,
                d6_m: 0.0996,
            },
            UrModel::Ur5 => DhParams {
                d1_m: 0.089159,
                a2_m: -0.425,
                a3_m: -0.39225,
                d4_m: 0.10915,
                d5_m: 0.09465,
                d6_m: 0.0823,
            },
        }
    }

    /// Parses the config spelling (`ur5e`, `ur5`).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "ur5e" => Some(UrModel::Ur5e),
            "ur5" => Some(UrModel::Ur5),
            _ => None,
        }
    }
}

/// The non-zero lengths of a UR standard DH table (all other a and d are zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DhParams {
    pub d1_m: f64,
    pub a2_m: f64,
    pub a3_m: f64,
    pub d4_m: f64,
    pub d5_m: f64,
    pub d6_m: f64,
}

const ALPHA_RAD: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];

impl DhParams {
    fn a_m(&self) -> [f64; 6] {
        [0.0, self.a2_m, self.a3_m, 0.0, 0.0, 0.0]
    }

    fn d_m(&self) -> [f64; 6] {
        [self.d1_m, 0.0, 0.0, self.d4_m, self.d5_m, self.d6_m]
    }

    /// A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha).
    fn link(&self, i: usize, theta_rad: f64) -> DMat4 {
        let (st, ct) = theta_rad.sin_cos();
        let (sa, ca) = ALPHA_RAD[i].sin_cos();
        let (a, d) = (self.a_m()[i], self.d_m()[i]);
        DMat4::from_cols(
            DVec4::new(ct, st, 0.0, 0.0),
            DVec4::new(-st * ca, ct * ca, sa, 0.0),
            DVec4::new(st * sa, -ct * sa, ca, 0.0),
            DVec4::new(a * ct, a * st, d, 1.0),
        )
    }
}

/// The eight inverse-kinematics branches; `None` where the branch has no solution.
pub type IkSolutions = [Option<[f64; 6]>; 8];

/// FK/IK of one arm with one TCP offset.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics {
    dh: DhParams,
    tcp: DMat4,
    tcp_inv: DMat4,
}

impl Kinematics {
    /// `tcp_offset` is the TCP in the flange frame (UR's "TCP" setting).
    pub fn new(model: UrModel, tcp_offset: TcpPose) -> Self {
        Self::from_dh(model.dh(), tcp_offset)
    }

    pub fn from_dh(dh: DhParams, tcp_offset: TcpPose) -> Self {
        let tcp = tcp_offset.to_mat4();
        Kinematics {
            dh,
            tcp,
            tcp_inv: tcp.inverse(),
        }
    }

    /// The flange in the base frame.
    pub fn forward_flange(&self, q_rad: &[f64; 6]) -> DMat4 {
        (0..6).fold(DMat4::IDENTITY, |t, i| t * self.dh.link(i, q_rad[i]))
    }

    /// The TCP in the base frame.
    pub fn forward(&self, q_rad: &[f64; 6]) -> TcpPose {
        TcpPose::from_mat4(&(self.forward_flange(q_rad) * self.tcp))
    }

    /// All eight branches for a TCP pose, each joint in (-pi, pi]. Branch index bits:
    /// 0 elbow, 1 wrist, 2 shoulder.
    pub fn inverse(&self, tcp: &TcpPose) -> IkSolutions {
        let t = tcp.to_mat4() * self.tcp_inv;
        let dh = &self.dh;
        let (x6, y6, z6, p6) = (
            t.x_axis.truncate(),
            t.y_axis.truncate(),
            t.z_axis.truncate(),
            t.w_axis.truncate(),
        );
        let p5 = p6 - dh.d6_m * z6;
        let mut out: IkSolutions = [None; 8];
        let r5 = p5.x.hypot(p5.y);
        if r5 < dh.d4_m.abs() {
            return out;
        }
        let phi = p5.y.atan2(p5.x);
        let psi = (dh.d4_m / r5).clamp(-1.0, 1.0).acos();
        for (si, shoulder) in [1.0, -1.0].into_iter().enumerate() {
            let q1 = phi + shoulder * psi + FRAC_PI_2;
            let (s1, c1) = q1.sin_cos();
            let z1 = DVec3::new(s1, -c1, 0.0);
            let c5 = (p6.dot(z1) - dh.d4_m) / dh.d6_m;
            if c5.abs() > 1.0 + 1e-9 {
                continue;
            }
            let q5_abs = c5.clamp(-1.0, 1.0).acos();
            for (wi, wrist) in [1.0, -1.0].into_iter().enumerate() {
                let q5 = wrist * q5_abs;
                let s5 = q5.sin();
                // At the wrist singularity (s5 = 0) joint 6 is free; 0 is as good as any.
                let q6 = if s5.abs() < 1e-12 {
                    0.0
                } else {
                    (-y6.dot(z1) / s5).atan2(x6.dot(z1) / s5)
                };
                let t14 = dh.link(0, q1).inverse()
                    * t
                    * dh.link(5, q6).inverse()
                    * dh.link(4, q5).inverse();
                let p14 = t14.w_axis;
                let (a2, a3) = (dh.a2_m, dh.a3_m);
                let c3 = (p14.x * p14.x + p14.y * p14.y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
                if c3.abs() > 1.0 + 1e-9 {
                    continue;
                }
                let q3_abs = c3.clamp(-1.0, 1.0).acos();
                for (ei, elbow) in [1.0, -1.0].into_iter().enumerate() {
                    let q3 = elbow * q3_abs;
                    let q2 = p14.y.atan2(p14.x) - (a3 * q3.sin()).atan2(a2 + a3 * q3.cos());
                    let q234 = t14.x_axis.y.atan2(t14.x_axis.x);
                    let q4 = q234 - q2 - q3;
                    out[si * 4 + wi * 2 + ei] = Some([q1, q2, q3, q4, q5, q6].map(wrap_pi));
                }
            }
        }
        out
    }

    /// The branch closest to `q_ref_rad`, each joint moved by whole turns to lie nearest its
    /// reference (UR joints turn +-2 pi, so the nearest equivalent is what the arm would do).
    pub fn inverse_nearest(&self, tcp: &TcpPose, q_ref_rad: &[f64; 6]) -> Option<[f64; 6]> {
        self.inverse(tcp)
            .into_iter()
            .flatten()
            .map(|q| {
                let mut q_near = q;
                for (j, r) in q_near.iter_mut().zip(q_ref_rad) {
                    *j = r + wrap_pi(*j - r);
                }
                q_near
            })
            .min_by(|a, b| joint_distance(a, q_ref_rad).total_cmp(&joint_distance(b, q_ref_rad)))
    }
}

/// Largest absolute joint difference (rad).
pub fn joint_distance(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// An angle mapped into (-pi, pi].
pub fn wrap_pi(angle_rad: f64) -> f64 {
    let a = (angle_rad + PI).rem_euclid(TAU) - PI;
    if a <= -PI { a + TAU } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const MODELS: [UrModel; 2] = [UrModel::Ur5e, UrModel::Ur5];

    #[test]
    fn zero_pose_matches_published_geometry() {
        for model in MODELS {
            let dh = model.dh();
            let flange = Kinematics::new(model, TcpPose::IDENTITY).forward(&[0.0; 6]);
            let expected = DVec3::new(dh.a2_m + dh.a3_m, -(dh.d4_m + dh.d6_m), dh.d1_m - dh.d5_m);
            assert!(
                flange.position_m.distance(expected) < 1e-12,
                "{model:?}: {flange:?}"
            );
        }
        let ur5e = Kinematics::new(UrModel::Ur5e, TcpPose::IDENTITY).forward(&[0.0; 6]);
        assert!(
            ur5e.position_m
                .distance(DVec3::new(-0.8172, -0.2329, 0.0628))
                < 1e-12
        );
        // At q = 0 the flange faces -y: its z axis points along base -y.
        let z = ur5e.orientation * DVec3::Z;
        assert!(z.distance(DVec3::NEG_Y) < 1e-12, "{z}");
    }

    #[test]
    fn known_pose_upright() {
        // q = [0, -pi/2, 0, -pi/2, 0, 0]: the arm points straight up, the wrist bent forward.
        let dh = UrModel::Ur5e.dh();
        let q = [0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0, 0.0];
        let p = Kinematics::new(UrModel::Ur5e, TcpPose::IDENTITY)
            .forward(&q)
            .position_m;
        let expected = DVec3::new(
            0.0,
            -(dh.d4_m + dh.d6_m),
            dh.d1_m - dh.a2_m - dh.a3_m + dh.d5_m,
        );
        assert!(p.distance(expected) < 1e-12, "{p}");
    }

    #[test]
    fn tcp_offset_is_applied_in_the_flange_frame() {
        let tcp = TcpPose {
            position_m: DVec3::new(0.0, 0.0, 0.15),
            orientation: DQuat::IDENTITY,
        };
        let q = [0.0; 6];
        let flange = Kinematics::new(UrModel::Ur5e, TcpPose::IDENTITY).forward(&q);
        let tool = Kinematics::new(UrModel::Ur5e, tcp).forward(&q);
        // The flange's z axis is base -y at q = 0, so the TCP sits 0.15 m further along -y.
        assert!(
            tool.position_m
                .distance(flange.position_m + DVec3::new(0.0, -0.15, 0.0))
                < 1e-12
        );
    }

    fn random_q(rng: &mut ChaCha8Rng) -> [f64; 6] {
        std::array::from_fn(|_| rng.random_range(-PI..PI))
    }

    #[test]
    fn every_branch_round_trips_for_both_models() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let tcp = TcpPose::from_ur([0.01, -0.02, 0.12, 0.1, 0.2, -0.3]);
        for model in MODELS {
            let kin = Kinematics::new(model, tcp);
            let mut branch_hits = [0usize; 8];
            let mut poses = 0;
            while poses < 2000 {
                let q = random_q(&mut rng);
                // Skip near-singular configurations, where branches merge and joints blur.
                if q[4].sin().abs() < 1e-2 || q[2].sin().abs() < 1e-2 {
                    continue;
                }
                poses += 1;
                let pose = kin.forward(&q);
                let solutions = kin.inverse(&pose);
                let mut found_original = false;
                for (b, sol) in solutions.iter().enumerate() {
                    let Some(s) = sol else { continue };
                    branch_hits[b] += 1;
                    let (dp, dr) = kin.forward(s).distance(&pose);
                    assert!(
                        dp < 1e-9 && dr < 1e-7,
                        "{model:?} branch {b}: {dp} m {dr} rad"
                    );
                    let diff = s
                        .iter()
                        .zip(q)
                        .map(|(a, b)| wrap_pi(a - b).abs())
                        .fold(0.0, f64::max);
                    found_original |= diff < 1e-7;
                }
                assert!(found_original, "{model:?}: no branch gives back {q:?}");
                let near = kin.inverse_nearest(&pose, &q).expect("reachable");
                assert!(joint_distance(&near, &q) < 1e-7);
            }
            assert!(
                branch_hits.iter().all(|&n| n > 1000),
                "{model:?} {branch_hits:?}"
            );
        }
    }

    #[test]
    fn unreachable_pose_has_no_solution() {
        let kin = Kinematics::new(UrModel::Ur5e, TcpPose::IDENTITY);
        let far = TcpPose {
            position_m: DVec3::new(2.0, 0.0, 0.5),
            orientation: DQuat::IDENTITY,
        };
        assert!(kin.inverse(&far).iter().all(Option::is_none));
        assert!(kin.inverse_nearest(&far, &[0.0; 6]).is_none());
    }

    #[test]
    fn ur_pose_round_trips() {
        let p = [0.3, -0.2, 0.4, 2.9, -0.7, 0.4];
        let back = TcpPose::from_ur(p).to_ur();
        assert!(
            p.iter().zip(back).all(|(a, b)| (a - b).abs() < 1e-12),
            "{back:?}"
        );
    }

    #[test]
    fn wrap_pi_stays_in_range() {
        for a in [-10.0, -PI, -3.0, 0.0, 3.0, PI, 7.0, 1e6] {
            let w = wrap_pi(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-9);
        }
    }
}
