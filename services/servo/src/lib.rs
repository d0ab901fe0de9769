//! flowrt-servo: the 500 Hz hard-real-time servo that owns the robot link.
//!
//! Three threads. The servo thread ([`servo_loop`]) applies `[rt.servo]` (mlockall, SCHED_FIFO,
//! affinity), connects, starts the servo program, holds the measured pose, then runs one
//! [`ServoTick`] per period: wait for the absolute deadline (or the robot's next package) -> read
//! the newest RTDE state -> scheduler, Ruckig, safety -> send the command, queue `robot/state`,
//! `servo/events`, `infer/request` for the bus. Publishing and (on a new publisher) receiving
//! allocate in iceoryx2 0.10, so a normal thread ([`bus_thread`]) publishes what the servo thread
//! queues in an `rtrb` ring and receives the chunks into another. The
//! servo thread also hands [`Record`]s to the calling thread through another ring; that thread
//! logs, keeps the [`Stats`] histograms, reports health (ready, status, watchdog) and restarts
//! the servo program after a cleared protective stop.
//!
//! The tick itself is a function over plain values, so it runs without sockets:
//!
//! ```
//! use flowrt_runtime::motion::TcpPose;
//! use flowrt_runtime::rtde::RobotSample;
//! use flowrt_servo::{ServoTick, TickInput};
//!
//! let cfg = rt_config::Config::embedded();
//! let pose = [0.1, -0.5, 0.3, 0.0, 3.1, 0.0];
//! let mut tick = ServoTick::new(&cfg, TcpPose::from_ur(pose), 0.0).unwrap();
//! let sample = RobotSample {
//!     actual_tcp_pose: pose, robot_mode: 7, safety_mode: 1, runtime_state: 2, speed_scaling: 1.0,
//!     ..RobotSample::default()
//! };
//! let input = TickInput { now_ns: 1_000_000_000, sample: &sample, sample_host_ns: 999_000_000,
//!                         link_up: true, chunk: None };
//! let out = tick.update(&input);
//! // No chunk yet: hold the pose (servoL to where the arm is) and ask for one.
//! assert_eq!(out.command.target, pose);
//! assert!(out.infer_request.is_some());
//! ```

mod bus_thread;
mod error;
mod monitor;
mod record;
mod safety;
mod servo_loop;
mod startup;
mod stats;
mod tick;

pub use bus_thread::DRAIN_EVERY as BUS_DRAIN_PERIOD;
pub use error::ServoError;
pub use monitor::run;
pub use record::{RING_CAPACITY, Record, TickTiming};
pub use safety::{Envelope, at_rest, controller_fault, program_missing};
pub use startup::{Endpoints, READY_TIMEOUT, runs_servo_program};
pub use stats::{Percentiles, Stats, Summary};
pub use tick::{MAX_TICK_EVENTS, ServoTick, TickInput, TickOutput, read_state};
