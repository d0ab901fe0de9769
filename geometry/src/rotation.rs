//! Rotation vectors (axis * angle, rad) and the left Jacobian of SO(3) that maps their rate to an
//! angular velocity: with `q = exp(r) * q_ref`, the base-frame angular velocity is `w = J(r) * dr/dt`.

use glam::{DQuat, DVec3};

/// Below this angle `[rad]` the closed forms lose precision and their Taylor series are used.
const SMALL_ANGLE_RAD: f64 = 1e-6;

/// Rotation vector of `q` on the short way, angle in `[0, pi]`.
pub fn log(q: DQuat) -> DVec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let xyz = DVec3::new(q.x, q.y, q.z);
    let s = xyz.length();
    if s < SMALL_ANGLE_RAD {
        // angle / s -> 2 / w as s -> 0
        return xyz * (2.0 / q.w);
    }
    xyz * (2.0 * s.atan2(q.w) / s)
}

/// Quaternion of the rotation vector `r`.
pub fn exp(r: DVec3) -> DQuat {
    let angle = r.length();
    if angle < SMALL_ANGLE_RAD {
        return DQuat::from_xyzw(0.5 * r.x, 0.5 * r.y, 0.5 * r.z, 1.0).normalize();
    }
    DQuat::from_axis_angle(r / angle, angle)
}

/// `J(r) * v`: angular velocity of the rotation-vector rate `v` at `r`.
pub fn jacobian_mul(r: DVec3, v: DVec3) -> DVec3 {
    let t2 = r.length_squared();
    let t = t2.sqrt();
    let (c1, c2) = if t < SMALL_ANGLE_RAD {
        (0.5, 1.0 / 6.0)
    } else {
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let rv = r.cross(v);
    v + c1 * rv + c2 * r.cross(rv)
}

/// `J(r)^-1 * w`: rotation-vector rate of the angular velocity `w` at `r` (`|r| < pi`).
pub fn jacobian_inv_mul(r: DVec3, w: DVec3) -> DVec3 {
    let t2 = r.length_squared();
    let t = t2.sqrt();
    let c2 = if t < SMALL_ANGLE_RAD {
        1.0 / 12.0
    } else {
        1.0 / t2 - (1.0 + t.cos()) / (2.0 * t * t.sin())
    };
    let rw = r.cross(w);
    w - 0.5 * rw + c2 * r.cross(rw)
}

/// Angular acceleration of a rotation vector moving with rate `v` and second derivative `a` at `r`:
/// `J(r) a + (dJ/dt) v`, the time derivative of `J` taken by a central difference along `v`.
pub fn angular_acceleration(r: DVec3, v: DVec3, a: DVec3) -> DVec3 {
    const H_S: f64 = 1e-4;
    let dj_v = (jacobian_mul(r + v * H_S, v) - jacobian_mul(r - v * H_S, v)) / (2.0 * H_S);
    jacobian_mul(r, a) + dj_v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_inverts_exp_and_takes_the_short_way() {
        for r in [
            DVec3::new(0.3, -0.2, 0.1),
            DVec3::new(1e-9, 0.0, 0.0),
            DVec3::new(0.0, 3.1, 0.0),
        ] {
            assert!((log(exp(r)) - r).length() < 1e-12, "{r}");
            assert!((log(-exp(r)) - r).length() < 1e-12, "double cover {r}");
        }
        let beyond_pi = log(exp(DVec3::new(0.0, 0.0, 3.3)));
        assert!(
            (beyond_pi - DVec3::new(0.0, 0.0, 3.3 - 2.0 * std::f64::consts::PI)).length() < 1e-12
        );
    }

    #[test]
    fn jacobian_matches_the_finite_difference_of_exp() {
        let r = DVec3::new(0.7, -0.4, 0.5);
        let v = DVec3::new(0.2, 0.9, -0.3);
        let h = 1e-6;
        // q(t) = exp(r + v t); w = 2 * (dq/dt) * q^-1 (base frame)
        let dq = (exp(r + v * h) - exp(r - v * h)) * (1.0 / (2.0 * h));
        let w_quat = dq * exp(r).inverse() * 2.0;
        let w = DVec3::new(w_quat.x, w_quat.y, w_quat.z);
        assert!((jacobian_mul(r, v) - w).length() < 1e-7);
        assert!((jacobian_inv_mul(r, jacobian_mul(r, v)) - v).length() < 1e-12);
    }
}
