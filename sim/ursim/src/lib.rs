//! flowrt-ursim's library: a UR5/UR5e controller simulator on loopback that speaks RTDE, the
//! dashboard and URScript closely enough that what works against it works against the arm.
//!
//! One clock thread advances the [`controller::Controller`] on absolute deadlines and streams
//! output packages; each connection has its own threads. Faults are injected through
//! [`control`] or the command line.

pub mod arm;
pub mod control;
pub mod controller;
pub mod dashboard_server;
pub mod faults;
pub mod line_server;
pub mod outputs;
pub mod program;
pub mod registers;
pub mod rtde_server;
pub mod script_server;
pub mod secondary;
pub mod session;
pub mod sim;
pub mod state;
