//! Proves that the scheduler tick and the motion update allocate nothing, on the Rust side and
//! inside Ruckig's C++.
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
use flowrt_runtime::msg::{ActionChunk, EventKind, RobotState};
use flowrt_runtime::schedule::{Command, ScheduleConfig, Scheduler};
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
///
/// # Safety
/// As for libc's `realloc`: `ptr` is null or came from this allocator family and is not yet freed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn realloc(ptr: *mut c_void, size: usize) -> *mut c_void {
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

/// The pure part of a servo tick: scheduler, then the interpolator, the arm following exactly;
/// chunks answer each request 150 ms later, one in five is rejected (NaN).
#[test]
fn scheduler_and_interpolator_ticks_allocate_nothing() {
    let config = rt_config::Config::embedded();
    let cfg = ScheduleConfig::from_config(&config);
    let period_ns = config.servo.period_ns();
    let limits = MotionLimits::from_config(&config.servo);
    let home = [0.1, -0.5, 0.3, 0.0, 3.1, 0.0];
    let mut sched = Scheduler::new(cfg);
    let mut interp =
        CartesianInterpolator::new(&limits, period_ns, TcpPose::from_ur(home)).unwrap();
    let mut state = RobotState {
        tcp_pose: home,
        ..Default::default()
    };
    let mut in_flight: Option<(u64, ActionChunk)> = None;
    let mut next_id = 1u64;
    let (mut accepted, mut rejected, mut tracked) = (0, 0, 0);
    // Built before counting: a chunk is a plain value the bus hands over.
    let mut chunk = ActionChunk {
        dt_ns: cfg.action_dt_ns,
        ..Default::default()
    };
    for _ in 0..16 {
        chunk
            .push([0.001, 0.0005, 0.0, 0.0, 0.0, 0.02, 0.04])
            .unwrap();
    }
    let (rust, c, ()) = count_all(|| {
        for tick in 0..10_000u64 {
            let now_ns = 1_000_000_000 + tick * period_ns;
            state.host_ns = now_ns;
            let delivery = match in_flight {
                Some((at, c)) if at <= now_ns => {
                    in_flight = None;
                    Some(c)
                }
                _ => None,
            };
            let out = sched.tick(now_ns, &state, delivery.as_ref());
            for e in out.events() {
                accepted += usize::from(e.kind == EventKind::Accepted.code());
                rejected += usize::from(e.kind == EventKind::Rejected.code());
            }
            if let Some(req) = out.infer_request {
                chunk.chunk_id = next_id;
                chunk.t_obs_ns = req.request_ns;
                chunk.timing.request_seq = req.seq;
                chunk.actions[2][0] = if next_id.is_multiple_of(5) {
                    f64::NAN
                } else {
                    0.001
                };
                in_flight = Some((now_ns + 150_000_000, chunk));
                next_id += 1;
            }
            match out.command {
                Command::Track(w) => {
                    tracked += 1;
                    let target = CartesianTarget {
                        pose: w.pose,
                        twist: w.twist,
                        due_ns: w.due_ns,
                    };
                    interp.track(&target, now_ns);
                }
                Command::Hold | Command::Stop => interp.stop(),
            }
            state.tcp_pose = interp.update().pose.to_ur();
        }
    });
    assert!(
        accepted >= 30 && rejected >= 5 && tracked > 5_000,
        "{accepted} {rejected} {tracked}"
    );
    assert_eq!((rust, c), (0, 0), "a tick allocated (rust, malloc)");
}
