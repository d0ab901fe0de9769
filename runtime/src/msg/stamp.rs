//! The user header of every fixed-size message: who sent it when, and in what order.

use iceoryx2::prelude::ZeroCopySend;

/// Publisher sequence number and publish time, set by the bus on every fixed-size sample.
///
/// A subscriber that sees a gap in `seq` from one publisher lost the samples in between (a slow
/// subscriber's oldest samples are overwritten, never the publisher blocked); the bus counts them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("flowrt::Stamp")]
#[repr(C)]
pub struct Stamp {
    /// +1 per sample of this publisher, from 1.
    pub seq: u64,
    /// When the sample was sent, CLOCK_MONOTONIC ns.
    pub publish_ns: u64,
}
const _: () = assert!(size_of::<Stamp>() == 16 && align_of::<Stamp>() == 8);
