//! flowrt-servo: the 500 Hz hard-real-time servo that owns the robot link (see `flowrt_servo`).
//! Runs until SIGTERM/SIGINT, then decelerates, stops the robot program, closes the link and
//! exits 0.

use std::process::ExitCode;

use flowrt_runtime::alloc::CountingAllocator;
use flowrt_runtime::lifecycle::{self, Service};

/// Counts heap allocations per thread (a thread-local increment on top of the system allocator),
/// so the summary can say what the servo thread allocated after start-up: zero is the claim.
#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

fn main() -> ExitCode {
    let service = Service::new("flowrt-servo", "servo")
        .about("flowrt's 500 Hz servo: chunks in, RTDE commands out")
        .rt_on_own_thread();
    lifecycle::main(service, flowrt_servo::run)
}
