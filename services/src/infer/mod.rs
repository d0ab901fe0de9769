//! What flowrt-predictor and flowrt-policy share: loading a model from config, the frames an
//! observation uses, preprocessing, proprioception at a frame's capture time, request coalescing,
//! latency reporting, skip counting, the shutdown signal and the service lifecycle.
//!
//! Both services run one loop on one thread (bus ports are not `Send`): drain the inputs without
//! blocking, run at most one inference, sleep on the trigger topic for a few milliseconds.

pub mod coalesce;
pub mod latency;
pub mod lifecycle;
pub mod model;
pub mod preprocess;
pub mod proprio;
pub mod shutdown;
pub mod skips;
pub mod window;
