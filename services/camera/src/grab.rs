//! What one grab of a frame source gave: the leaf every backend and the service share.

/// What one grab gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grab {
    /// A frame was written into the destination; `skipped` newer-than-published frames were
    /// passed over to get the newest.
    Frame { capture_ns: u64, skipped: u64 },
    /// The device has no new frame yet.
    Pending,
    /// The device delivered a frame that did not convert (logged; counted as dropped).
    Corrupt,
    /// A recording played to its end; nothing more will come.
    Ended,
}
