//! flowrt-predictor: the object-flow predictor π_f on the bus. It keeps the last agent-view
//! frames borrowed from shared memory, and on an `infer/request` (or back to back, by
//! `predictor.trigger`) predicts the next h_f object masks from h_o of them and publishes them on
//! `flow` with the observation's seq and capture time.

pub mod masks;
pub mod model;
pub mod service;
