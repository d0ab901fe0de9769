//! Library code of flowrt's services, shared by their binaries and the integration tests.

pub mod camera;
pub mod recorder;
pub mod ursim;
pub mod up;
