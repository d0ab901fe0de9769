//! flowrt-policy: the flow-conditioned diffusion policy π_g as a service (see `flowrt_policy`).
//!
//! `flowrt-policy [--config flowrt.toml]`: prints `flowrt-policy ready` once warmed up, and
//! `flowrt-policy summary ...` (counts and latency percentiles) when SIGTERM or SIGINT stops it.

use std::process::ExitCode;

use flowrt_infer::ServiceError;
use flowrt_policy::model::PolicyModel;
use flowrt_policy::service;
use flowrt_runtime::lifecycle::{self, Service};

fn main() -> ExitCode {
    let service = Service::new("flowrt-policy", "policy").about(
        "flowrt's diffusion policy π_g: views, proprioception and flow in, action chunks out",
    );
    lifecycle::main(service, |process| {
        let model =
            PolicyModel::configure(process.config()).map_err(|source| ServiceError::Model {
                section: "policy",
                source,
            })?;
        Ok::<_, ServiceError>(service::run(process, model)?)
    })
}
