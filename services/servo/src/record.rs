//! What the servo thread hands to the logging thread through the `rtrb` ring: plain `Copy`
//! values, so a push never allocates or blocks.

use flowrt_runtime::msg::ServoEvent;

/// Records per ring: 8 s of ticks at 500 Hz before the servo thread drops records.
pub const RING_CAPACITY: usize = 4096;

/// One record of the servo thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Record {
    /// Start-up is done: the arm holds `pose` and chunks are taken.
    Ready {
        /// The held TCP pose (UR pose vector, m and rad).
        pose: [f64; 6],
        /// The SCHED_FIFO priority of the servo thread (0: the normal scheduler).
        fifo_priority: u32,
        /// Heap allocations the servo thread made during start-up (non-zero: proof the count
        /// runs; see [`TickTiming::allocations`]).
        allocations: u64,
    },
    /// Timing of one tick.
    Tick(TickTiming),
    /// An event, as published on `servo/events`.
    Event(ServoEvent),
    /// The arm runs but the servo program does not: upload it again.
    ProgramNeeded,
    /// The RTDE link came back after `attempts` attempts.
    Reconnected {
        /// Connection attempts it took.
        attempts: u32,
    },
}

/// The timing `[ns, CLOCK_MONOTONIC]` and the allocations of one tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TickTiming {
    /// The deadline the thread slept until.
    pub deadline_ns: u64,
    /// When it ran again.
    pub woke_ns: u64,
    /// When the tick's work (read, update, write) was done.
    pub done_ns: u64,
    /// Whole periods skipped since the previous tick.
    pub missed: u64,
    /// Heap allocations the servo thread made in this tick (0 is the claim; counted where the
    /// binary installs `flowrt_runtime::alloc::CountingAllocator`, as flowrt-servo does).
    pub allocations: u64,
}
