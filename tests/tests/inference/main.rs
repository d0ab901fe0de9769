//! flowrt-predictor and flowrt-policy as real processes on the bus, the inference harness, and
//! the shipped weights.

mod bench;
mod services;
mod shipped_weights;
