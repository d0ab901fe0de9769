//! `foxglove.FrameTransform` messages of the TCP in the robot's base frame, protobuf-encoded by
//! hand (no allocation at the robot state's rate), so Foxglove's 3D panel shows the tool.

use std::borrow::Cow;

use super::proto::{self, bytes};

/// The parent frame of every transform: the robot's base.
pub const BASE_FRAME: &str = "base";
/// The measured TCP (`RobotState::tcp_pose`).
pub const TCP_FRAME: &str = "tcp";
/// The TCP pose the servo commanded (`RobotState::target_pose`).
pub const TCP_TARGET_FRAME: &str = "tcp_target";

/// The schema record of `foxglove.FrameTransform`: (name, encoding, descriptor bytes).
pub fn schema() -> (String, String, Cow<'static, [u8]>) {
    proto::schema_of::<foxglove::messages::FrameTransform>()
}

/// A UR pose (x, y, z in m, then a rotation vector in rad) as a translation and a unit
/// quaternion (x, y, z, w).
pub fn pose_to_quaternion(pose: &[f64; 6]) -> ([f64; 3], [f64; 4]) {
    let r = [pose[3], pose[4], pose[5]];
    let angle = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    // sin(angle/2)/angle, by its series near 0 so a zero rotation is exact.
    let k = if angle < 1e-6 {
        0.5 - angle * angle / 48.0
    } else {
        (angle / 2.0).sin() / angle
    };
    (
        [pose[0], pose[1], pose[2]],
        [r[0] * k, r[1] * k, r[2] * k, (angle / 2.0).cos()],
    )
}

/// Replaces `out` with the `foxglove.FrameTransform` of `child` in [`BASE_FRAME`] at `pose`.
pub fn encode(out: &mut Vec<u8>, stamp_unix_ns: u64, child: &str, pose: &[f64; 6]) {
    out.clear();
    let (t, q) = pose_to_quaternion(pose);
    proto::timestamp(out, 1, stamp_unix_ns);
    bytes(out, 2, BASE_FRAME.as_bytes());
    bytes(out, 3, child.as_bytes());
    bytes(out, 4, &doubles::<27>(&t));
    bytes(out, 5, &doubles::<36>(&q));
}

/// A message of `double` fields 1, 2, ... holding `values`: `N` = 9 bytes per value.
fn doubles<const N: usize>(values: &[f64]) -> [u8; N] {
    let mut m = [0u8; N];
    for (i, v) in values.iter().enumerate() {
        m[9 * i] = ((i as u8 + 1) << 3) | 1;
        m[9 * i + 1..9 * i + 9].copy_from_slice(&v.to_le_bytes());
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn a_transform_decodes_with_foxgloves_own_type() {
        let pose = [0.4, -0.1, 0.3, 0.0, std::f64::consts::PI, 0.0];
        let mut buf = Vec::new();
        encode(&mut buf, 1_765_000_000_500_000_000, TCP_FRAME, &pose);
        let m = foxglove::messages::FrameTransform::decode(buf.as_slice()).unwrap();
        assert_eq!(
            (m.parent_frame_id.as_str(), m.child_frame_id.as_str()),
            ("base", "tcp")
        );
        let t = m.translation.unwrap();
        assert_eq!((t.x, t.y, t.z), (0.4, -0.1, 0.3));
        let q = m.rotation.unwrap();
        // A half turn about y.
        assert!(
            q.x.abs() < 1e-12
                && (q.y - 1.0).abs() < 1e-12
                && q.z.abs() < 1e-12
                && q.w.abs() < 1e-12,
            "{q:?}"
        );
        assert_eq!(m.timestamp.unwrap().nsec(), 500_000_000);
    }

    #[test]
    fn small_rotations_give_unit_quaternions() {
        for r in [0.0, 1e-9, 1e-3, 1.0, 3.0] {
            let (_, q) = pose_to_quaternion(&[0.0, 0.0, 0.0, r, -r / 2.0, r / 3.0]);
            let n = q.iter().map(|v| v * v).sum::<f64>();
            assert!((n - 1.0).abs() < 1e-12, "{r}: {q:?}");
        }
    }
}
