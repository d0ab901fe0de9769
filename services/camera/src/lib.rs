//! flowrt-camera: the agent and hand views at a fixed rate, published zero-copy on
//! `frames/agent` and `frames/hand` (and, for the synthetic world, its ground-truth labels on
//! `world/masks`).
//!
//! One process serves both cameras so that both views are paced by one absolute timer and
//! stamped on one clock (`CLOCK_MONOTONIC`). Each camera has its own backend from
//! `[cameras.<name>] backend`:
//!
//! - `synthetic`: the tabletop of `[world]` (flowrt-world), driven by the newest `robot/state`
//!   and rendered straight into the loaned sample ([`synthetic`]);
//! - `v4l2`: a UVC device, YUYV or MJPEG converted to RGB8 on the way from the driver's mmap
//!   buffer into the loan ([`v4l2`], [`convert`]);
//! - `replay`: a recorded episode at its original timing ([`replay`] documents the format).
//!
//! A wake-up later than a period still serves the deadlines it missed (up to
//! three, oldest first, each frame stamped with its own deadline), so a rendered or replayed
//! stream keeps its rate through scheduling hiccups; later ones are dropped and counted. A device
//! that delivers nothing for `stall_ms` is reported (log and health status) and reopened.
//! Counters of frames, empty ticks, dropped frames, stalls, late and dropped ticks are in the
//! health status line and in the summary the binary prints when stopped ([`stats`]).

pub mod convert;
pub mod drive;
pub mod error;
pub mod grab;
pub mod replay;
pub mod service;
pub mod source;
pub mod stall;
pub mod stats;
pub mod synthetic;
// V4L2 needs libclang at build time (bindgen in the v4l crate), so it is a feature: the default
// build needs nothing but the Rust toolchain, and a camera PC builds with `--features
// flowrt-camera/v4l2`.
#[cfg(feature = "v4l2")]
pub mod v4l2;
#[cfg(not(feature = "v4l2"))]
#[path = "v4l2_absent.rs"]
pub mod v4l2;

pub use error::CameraError;
