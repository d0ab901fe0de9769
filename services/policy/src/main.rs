//! flowrt-policy: the flow-conditioned diffusion policy π_g as a service (see `flowrt_policy`).
//!
//! `flowrt-policy [--config flowrt.toml]`: prints `flowrt-policy ready` once warmed up, and
//! `flowrt-policy summary ...` (counts and latency percentiles) when SIGTERM or SIGINT stops it.

use std::process::ExitCode;

use flowrt_policy::model::PolicyModel;
use flowrt_policy::service;
use flowrt_runtime::lifecycle::Service;

fn main() -> ExitCode {
    let service = Service::new("flowrt-policy", "policy").about(
        "flowrt's diffusion policy π_g: views, proprioception and flow in, action chunks out",
    );
    flowrt_infer::serve(service, "policy", PolicyModel::configure, service::run)
}
