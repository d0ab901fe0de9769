//! The chunk cadence of the servo as plain functions over plain values: validate a chunk, compose
//! its deltas into timed waypoints anchored at the pose the arm had at `t_obs`, run exactly h_e of
//! them per chunk (pipelined or sync), and say when to ask for the next one. No sockets, no IPC;
//! nothing allocates after construction.
//!
//! Each servo tick, after reading the newest robot state: [`Scheduler::tick`] (it records the
//! state, takes a chunk if one arrived); publish its `infer_request` and `events()`; then hand its
//! [`Command`] to [`crate::motion::CartesianInterpolator`] (`Track` -> `track`, `Hold`/`Stop` ->
//! `stop`) and step that with `update`.
//!
//! ```
//! use flowrt_runtime::msg::{ActionChunk, EventKind, RobotState};
//! use flowrt_runtime::schedule::{Command, ScheduleConfig, Scheduler};
//!
//! let cfg = ScheduleConfig::from_config(&rt_config::Config::embedded());
//! let mut sched = Scheduler::new(cfg);
//! let mut state = RobotState { tcp_pose: [0.0, -0.5, 0.3, 0.0, 3.14, 0.0], ..Default::default() };
//! state.host_ns = 1_000_000_000;
//! // Before the first chunk: hold, and ask for one.
//! let out = sched.tick(state.host_ns, &state, None);
//! assert_eq!(out.command, Command::Hold);
//! assert!(out.infer_request.is_some());
//!
//! let mut chunk = ActionChunk { chunk_id: 1, t_obs_ns: state.host_ns, dt_ns: cfg.action_dt_ns, ..Default::default() };
//! for _ in 0..16 {
//!     chunk.push([0.005, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04]).unwrap();
//! }
//! state.host_ns += 2_000_000;
//! let out = sched.tick(state.host_ns, &state, Some(&chunk));
//! assert_eq!(out.events()[0].kind, EventKind::Accepted.code());
//! let Command::Track(w) = out.command else { panic!("not tracking") };
//! assert!((w.pose.position_m.x - 0.005).abs() < 1e-12);
//! ```

pub mod action;
mod compose;
mod config;
mod history;
mod latency;
mod order;
mod plan;
mod scheduler;
mod timeline;

pub use compose::{compose, delta_rotation};
pub use config::ScheduleConfig;
pub use history::{History, Interpolate, StateHistory};
pub use latency::LatencyEstimate;
pub use order::ChunkOrder;
pub use plan::{Plan, Rejection, Waypoint, plan_chunk};
pub use scheduler::{Command, MAX_EVENTS_PER_TICK, Scheduler, TickOutput};
pub use timeline::{Anchor, MIN_SCALING, Now, ScaledClock};

#[cfg(test)]
mod tests;
