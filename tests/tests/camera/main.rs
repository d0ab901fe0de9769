//! flowrt-camera as a real process: determinism of the synthetic world, refused devices,
//! publishing at its rate, record and replay.

mod determinism;
mod errors;
mod publish;
mod record_replay;
mod replay;
