//! The Python package against the Rust contract and as a policy node on the bus.

mod contract;
mod node;
