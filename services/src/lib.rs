//! Library code of flowrt's services, shared by their binaries and the integration tests.

pub mod camera;
pub mod infer;
pub mod policy;
pub mod predictor;
pub mod recorder;
pub mod servo;
pub mod up;
pub mod ursim;
