//! What flowrt-predictor and flowrt-policy share: loading a model from config, the frames an
//! observation uses, preprocessing, proprioception at a frame's capture time, request coalescing,
//! latency reporting, skip counting and the error that ends a service.
//!
//! Both services run one loop on one thread (bus ports are not `Send`): drain the inputs without
//! blocking, run at most one inference, sleep on the trigger topic for a few milliseconds.

pub mod coalesce;
mod error;
pub mod latency;
pub mod model;
pub mod preprocess;
pub mod proprio;
pub mod skips;
pub mod window;

pub use error::{ServiceError, serve};
