//! One camera's frame source, whatever its backend, behind one call: grab into the loan.

use std::cell::RefCell;
use std::rc::Rc;

use flowrt_runtime::msg::CameraId;

use super::error::CameraError;
use super::grab::Grab;
use super::replay::Replay;
use super::synthetic::SyntheticWorld;
use super::v4l2::V4l2Camera;

/// A camera's backend.
pub enum Source {
    /// One view of the shared synthetic world (the service steps it once per tick).
    Synthetic(Rc<RefCell<SyntheticWorld>>),
    V4l2(V4l2Camera),
    Replay(Replay),
}

impl Source {
    /// Writes `camera`'s newest frame into `rgb` (its width x height x 3 bytes); `deadline_ns` is
    /// this tick's, the capture time of a rendered or replayed frame.
    pub fn grab(
        &mut self,
        camera: CameraId,
        deadline_ns: u64,
        rgb: &mut [u8],
    ) -> Result<Grab, CameraError> {
        match self {
            Source::Synthetic(world) => {
                world.borrow_mut().render(camera, rgb)?;
                Ok(Grab::Frame {
                    capture_ns: deadline_ns,
                    skipped: 0,
                })
            }
            Source::V4l2(device) => Ok(device.grab(rgb)),
            Source::Replay(replay) => replay.grab(deadline_ns, rgb),
        }
    }

    /// Reopens a stalled device (only a V4L2 device can stall).
    pub fn reopen(&mut self) -> Result<(), CameraError> {
        match self {
            Source::V4l2(device) => device.reopen(),
            Source::Synthetic(_) | Source::Replay(_) => Ok(()),
        }
    }

    /// Whether the source is a device: it paces itself (keeping its own queue of frames) and can
    /// stall.
    pub fn is_device(&self) -> bool {
        matches!(self, Source::V4l2(_))
    }
}
