//! Stand-in for the V4L2 backend in a build without the `v4l2` feature: opening a device is an
//! error that says how to build with it.

use super::error::CameraError;
use super::grab::Grab;

/// No V4L2 device can exist in this build (the type has no values).
pub enum V4l2Camera {}

impl V4l2Camera {
    /// Always fails, naming the camera, the device and the build that supports it.
    pub fn open(camera: &'static str, config: &rt_config::Camera) -> Result<Self, CameraError> {
        Err(CameraError::NoV4l2 {
            camera,
            device: config.device.clone(),
        })
    }

    /// Unreachable: there is no V4l2Camera to call it on.
    pub fn grab(&mut self, _rgb: &mut [u8]) -> Grab {
        match *self {}
    }

    /// Unreachable: there is no V4l2Camera to call it on.
    pub fn reopen(&mut self) -> Result<(), CameraError> {
        match *self {}
    }
}
