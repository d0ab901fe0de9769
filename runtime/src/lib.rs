//! Shared, model-free code of flowrt: the message contract, the bus, clocks, real-time primitives,
//! the robot link and the motion pipeline. Nothing here links candle: the servo depends on this
//! crate alone.

pub mod alloc;
pub mod bus;
pub mod health;
pub mod kinematics;
pub mod lifecycle;
pub mod motion;
pub mod msg;
pub mod robot_program;
pub mod rt;
pub mod rtde;
pub mod schedule;
pub mod time;
