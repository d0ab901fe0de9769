//! flowrt-predictor: the object-flow predictor π_f as a service (see `flowrt_predictor`).
//!
//! `flowrt-predictor [--config flowrt.toml]`: prints `flowrt-predictor ready` once warmed up, and
//! `flowrt-predictor summary ...` (counts and latency percentiles) when SIGTERM or SIGINT stops it.

use std::process::ExitCode;

use flowrt_predictor::model::FlowModel;
use flowrt_predictor::service;
use flowrt_runtime::lifecycle::Service;

fn main() -> ExitCode {
    let service = Service::new("flowrt-predictor", "predictor").about(
        "flowrt's object-flow predictor π_f: frames and instruction in, predicted masks out",
    );
    flowrt_infer::serve(service, "predictor", FlowModel::configure, service::run)
}
