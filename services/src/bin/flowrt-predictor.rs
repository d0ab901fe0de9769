//! flowrt-predictor: the object-flow predictor π_f as a service (see `flowrt_services::predictor`).
//!
//! `flowrt-predictor [--config flowrt.toml]`: prints `flowrt-predictor ready` once warmed up, and
//! `flowrt-predictor summary ...` (counts and latency percentiles) when SIGTERM or SIGINT stops it.

use anyhow::{Context, Result};
use flowrt_services::infer::lifecycle;
use flowrt_services::predictor::model::FlowModel;
use flowrt_services::predictor::service;

fn main() -> Result<()> {
    let cfg = lifecycle::configure("predictor", |rt| &rt.predictor)?;
    let model =
        FlowModel::configure(&cfg).context("setting up the flow predictor ([predictor])")?;
    let summary = service::run(&cfg, model).context("flowrt-predictor on the bus")?;
    tracing::info!(%summary, "stopped");
    println!("flowrt-predictor summary {summary}");
    Ok(())
}
