//! flowrt-policy: the flow-conditioned diffusion policy π_g on the bus. On an `infer/request` (or
//! back to back, by `policy.trigger`) it encodes both camera views and the proprioception at the
//! frames' capture times while the predictor still runs, waits up to `policy.flow_deadline_ms` for
//! the flow of the same observation, denoises an action chunk with DDIM and publishes it on
//! `actions`, anchored at the observation's capture time.

pub mod flow;
pub mod model;
pub mod random_init;
pub mod service;
pub mod workspace;
