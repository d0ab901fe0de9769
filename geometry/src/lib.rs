//! The TCP pose and twist in the robot's base frame, and UR's rotation vectors: the one pose type
//! of flowrt, a leaf that links only glam, so that the real-time runtime and the synthetic world
//! (which links no IPC) share it.
//!
//! ```
//! use flowrt_geometry::TcpPose;
//! let pose = TcpPose::pointing_down([0.1, -0.5, 0.2]);
//! let ur = pose.to_ur();
//! assert!((TcpPose::from_ur(ur).position_m - pose.position_m).length() < 1e-15);
//! ```

mod pose;
pub mod rotation;

pub use pose::{TcpPose, TcpTwist};
