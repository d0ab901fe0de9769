//! Library code of flowrt's services, shared by their binaries and the integration tests.

pub mod camera;
pub mod demos;
pub mod eval;
pub mod infer;
pub mod learn;
pub mod policy;
pub mod predictor;
pub mod recorder;
pub mod servo;
pub mod train;
pub mod up;
pub mod ursim;
