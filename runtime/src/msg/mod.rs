//! The message contract between flowrt's processes.
//!
//! Every type here crosses process boundaries through iceoryx2 shared memory, so each one is
//! `#[repr(C)]`, holds no pointers, derives [`ZeroCopySend`] with an explicit `#[type_name]` (the
//! default would embed this crate's path and break the moment a module moves), and carries the
//! [`CONTRACT_VERSION`] it was written with. Layouts are pinned by compile-time assertions below
//! each type, so a change that would silently break another process (or the Python twin) fails the
//! build instead. Padding is spelled out as `_pad` fields: the layout is then the same in every
//! language that reads it.
//!
//! Times are `CLOCK_MONOTONIC` nanoseconds ([`crate::time::now_ns`]), one clock for every process
//! on the host.
//!
//! ```
//! use flowrt_runtime::msg::{ActionChunk, CONTRACT_VERSION};
//! let mut chunk = ActionChunk::default();
//! chunk.push([0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04]).unwrap();
//! assert_eq!(chunk.len(), 1);
//! assert_eq!(chunk.contract, CONTRACT_VERSION);
//! ```

mod action;
mod event;
mod frame;
pub mod layout;
mod recorder;
mod robot;
mod stamp;
pub mod topic;
mod world;

pub use action::{ACTION_DIM, ActionChunk, ChunkFull, InferRequest, MAX_ACTIONS, ProducerTiming};
pub use event::{EventKind, Reason, ServoEvent};
pub use frame::{CameraId, FlowEncoding, FlowHeader, FrameHeader, PixelFormat};
pub use recorder::{RecorderAction, RecorderCommand};
pub use robot::RobotState;
pub use stamp::Stamp;
pub use topic::Topic;
pub use world::{MAX_WORLD_OBJECTS, WorldObject, WorldState};

/// Version of this contract; bump it on any change of a type's fields or meaning.
///
/// Every message carries it, and readers reject messages of another version instead of
/// misreading their bytes.
pub const CONTRACT_VERSION: u32 = 2;

/// A message field held a value outside its enumeration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "{field} = {value} is not a known value (contract version {CONTRACT_VERSION}); is the sender built from the same flowrt version?"
)]
pub struct UnknownCode {
    /// The field, e.g. `FrameHeader.format`.
    pub field: &'static str,
    /// The raw value found.
    pub value: u32,
}

/// Implements `TryFrom<u32>` and `code()` for a fieldless `#[repr(u32)]` enum carried as a raw
/// `u32` in a message (enums themselves never cross the process boundary: an unknown value from a
/// newer peer must be an error, not undefined behaviour).
macro_rules! wire_enum {
    ($ty:ident, $field:literal, [$($variant:ident),+ $(,)?]) => {
        impl $ty {
            /// The value carried on the wire.
            pub const fn code(self) -> u32 {
                self as u32
            }
            /// Every variant, in code order.
            pub const ALL: &'static [$ty] = &[$($ty::$variant),+];
        }
        impl TryFrom<u32> for $ty {
            type Error = $crate::msg::UnknownCode;
            fn try_from(value: u32) -> Result<Self, Self::Error> {
                $(if value == $ty::$variant as u32 { return Ok($ty::$variant); })+
                Err($crate::msg::UnknownCode { field: $field, value })
            }
        }
    };
}
pub(crate) use wire_enum;

#[cfg(test)]
mod tests;
