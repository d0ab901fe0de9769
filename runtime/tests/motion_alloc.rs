//! Proves that a motion update allocates nothing, on the Rust side and inside Ruckig's C++.
//!
//! Rust allocations are counted by the shared [`CountingAllocator`]; C++ `operator new` does not go
//! through it, so this binary also interposes glibc's `malloc`/`calloc`/`realloc` (an executable's
//! definition wins over libc's for libstdc++ too) and counts calls per thread.

use std::cell::Cell;
use std::ffi::c_void;

use flowrt_runtime::alloc::{CountingAllocator, count_allocations};
use flowrt_runtime::motion::{
    CartesianInterpolator, CartesianTarget, InputParameter, MotionLimits, OutputParameter, Ruckig,
    TcpPose, TcpTwist, rotation,
};
use glam::DVec3;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

thread_local! {
    static MALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe extern "C" {
    fn __libc_malloc(size: usize) -> *mut c_void;
    fn __libc_calloc(n: usize, size: usize) -> *mut c_void;
    fn __libc_realloc(ptr: *mut c_void, size: usize) -> *mut c_void;
}

fn bump() {
    let _ = MALLOCS.try_with(|c| c.set(c.get() + 1));
}

/// Counts, then forwards to glibc.
#[unsafe(no_mangle)]
pub extern "C" fn malloc(size: usize) -> *mut c_void {
    bump();
    // SAFETY: forwards the caller's request unchanged.
    unsafe { __libc_malloc(size) }
}

/// Counts, then forwards to glibc.
#[unsafe(no_mangle)]
pub extern "C" fn calloc(n: usize, size: usize) -> *mut c_void {
    bump();
    // SAFETY: forwards the caller's request unchanged.
    unsafe { __libc_calloc(n, size) }
}

/// Counts, then forwards to glibc.
#[unsafe(no_mangle)]
pub extern "C" fn realloc(ptr: *mut c_void, size: usize) -> *mut c_void {
    bump();
    // SAFETY: forwards the caller's request unchanged.
    unsafe { __libc_realloc(ptr, size) }
}

/// (Rust allocations, malloc-family calls) made by this thread while `f` runs.
fn count_all<R>(f: impl FnOnce() -> R) -> (u64, u64, R) {
    let before = MALLOCS.with(Cell::get);
    let (rust, out) = count_allocations(f);
    (rust, MALLOCS.with(Cell::get) - before, out)
}

const PERIOD_NS: u64 = 2_000_000;

#[test]
fn motion_updates_allocate_nothing() {
    // The C++ constructor allocates: the malloc hook sees C++ allocations.
    let (_, mallocs, otg) = count_all(|| Ruckig::new(0.002).unwrap());
    assert!(mallocs >= 1, "the malloc hook saw no C++ allocation");

    let mut otg = otg;
    let mut input = InputParameter::at_rest([0.0; 6], [1.0; 6], [10.0; 6], [100.0; 6]);
    let mut output = OutputParameter::default();
    let (rust, c, ()) = count_all(|| {
        for k in 0..2_000 {
            if k % 100 == 0 {
                input.target_position = [(k as f64 * 0.37).sin() * 0.3; 6];
                input.minimum_duration_s = 0.05;
            }
            otg.update(&input, &mut output);
            output.pass_to_input(&mut input);
        }
    });
    assert_eq!((rust, c), (0, 0), "Ruckig::update allocated (rust, malloc)");

    let limits = MotionLimits {
        max_velocity_m_s: 0.25,
        max_acceleration_m_s2: 2.0,
        max_jerk_m_s3: 40.0,
        max_angular_velocity_rad_s: 1.0,
        max_angular_acceleration_rad_s2: 8.0,
        max_angular_jerk_rad_s3: 160.0,
    };
    let start = TcpPose::from_ur([0.4, 0.0, 0.3, 0.0, 3.1, 0.0]);
    let mut interp = CartesianInterpolator::new(&limits, PERIOD_NS, start).unwrap();
    let (rust, c, ()) = count_all(|| {
        let mut goal = start;
        for tick in 0..10_000u64 {
            let now_ns = tick * PERIOD_NS;
            match tick % 500 {
                // Rotating 0.2 rad per target re-anchors the reference every few targets.
                0..=399 if tick % 40 == 0 => {
                    goal.position_m += DVec3::new(0.004, -0.002, 0.001);
                    goal.orientation = rotation::exp(DVec3::new(0.0, 0.0, 0.2)) * goal.orientation;
                    let twist = TcpTwist {
                        linear_m_s: DVec3::new(0.05, -0.025, 0.0125),
                        angular_rad_s: DVec3::Z,
                    };
                    interp.track(
                        &CartesianTarget {
                            pose: goal,
                            twist,
                            due_ns: now_ns + 80_000_000,
                        },
                        now_ns,
                    );
                }
                400 => interp.stop(),
                _ => {}
            }
            interp.update();
        }
    });
    assert_eq!(
        (rust, c),
        (0, 0),
        "CartesianInterpolator allocated (rust, malloc)"
    );
}
