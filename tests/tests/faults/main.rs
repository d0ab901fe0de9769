//! Fault injection through the real binaries, one harness: camera faults under the real models,
//! bad deployment files and weights, RTDE link faults, a misbehaving policy, killed processes,
//! a killed or full recorder, restarts against what the controller keeps, controller stops and
//! CPU stress. Each test's doc comment names the fault, the expected behaviour and what it
//! measures; deployments run one at a time (`flowrt_tests::fault::one_at_a_time`).

mod camera;
mod configs;
mod link;
mod policy;
mod processes;
mod recorder;
mod restarts;
mod robot_stop;
mod stress;
