//! TCP pose and twist in the robot's base frame.

use glam::{DMat3, DMat4, DQuat, DVec3};

use crate::rotation;

/// Pose of the TCP in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TcpPose {
    /// Position `[m]`.
    pub position_m: DVec3,
    /// Orientation (unit quaternion).
    pub orientation: DQuat,
}

impl TcpPose {
    pub const IDENTITY: TcpPose = TcpPose {
        position_m: DVec3::ZERO,
        orientation: DQuat::IDENTITY,
    };

    /// The tool pointing straight down at `position_m` (its z axis along -base z), its x axis
    /// along base x: half a turn about base x.
    pub const fn pointing_down(position_m: [f64; 3]) -> Self {
        Self {
            position_m: DVec3::from_array(position_m),
            orientation: DQuat::from_xyzw(1.0, 0.0, 0.0, 0.0),
        }
    }

    /// Pointing down at `position_m`, the tool's x axis turned `yaw_rad` from base x about base z.
    pub fn pointing_down_yawed(position_m: [f64; 3], yaw_rad: f64) -> Self {
        Self {
            position_m: DVec3::from_array(position_m),
            orientation: DQuat::from_rotation_z(yaw_rad) * DQuat::from_xyzw(1.0, 0.0, 0.0, 0.0),
        }
    }

    /// From UR's pose vector `[x, y, z, rx, ry, rz]` (m, rotation vector in rad).
    pub fn from_ur(pose: [f64; 6]) -> Self {
        Self {
            position_m: DVec3::new(pose[0], pose[1], pose[2]),
            orientation: rotation::exp(DVec3::new(pose[3], pose[4], pose[5])),
        }
    }

    /// UR's pose vector `[x, y, z, rx, ry, rz]` (m, rotation vector in rad, angle in `[0, pi]`).
    pub fn to_ur(&self) -> [f64; 6] {
        let p = self.position_m;
        let r = rotation::log(self.orientation);
        [p.x, p.y, p.z, r.x, r.y, r.z]
    }

    /// The homogeneous transform base <- TCP.
    pub fn to_mat4(&self) -> DMat4 {
        DMat4::from_rotation_translation(self.orientation, self.position_m)
    }

    /// From a homogeneous transform (its rotation part re-normalised).
    pub fn from_mat4(m: &DMat4) -> Self {
        Self {
            position_m: m.w_axis.truncate(),
            orientation: DQuat::from_mat3(&DMat3::from_mat4(*m)).normalize(),
        }
    }

    /// Distance between positions (m) and angle between orientations (rad).
    pub fn distance(&self, other: &Self) -> (f64, f64) {
        (
            self.position_m.distance(other.position_m),
            self.orientation.angle_between(other.orientation),
        )
    }
}

/// Velocity of the TCP in the base frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TcpTwist {
    /// Linear velocity `[m/s]`.
    pub linear_m_s: DVec3,
    /// Angular velocity `[rad/s]`.
    pub angular_rad_s: DVec3,
}
