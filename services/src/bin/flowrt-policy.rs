//! flowrt-policy: the flow-conditioned diffusion policy π_g as a service (see
//! `flowrt_services::policy`).
//!
//! `flowrt-policy [--config flowrt.toml]`: prints `flowrt-policy ready` once warmed up, and
//! `flowrt-policy summary ...` (counts and latency percentiles) when SIGTERM or SIGINT stops it.

use anyhow::{Context, Result};
use flowrt_services::infer::lifecycle;
use flowrt_services::policy::model::PolicyModel;
use flowrt_services::policy::service;

fn main() -> Result<()> {
    let cfg = lifecycle::configure("policy", |rt| &rt.policy)?;
    let model = PolicyModel::configure(&cfg).context("setting up the policy ([policy])")?;
    let summary = service::run(&cfg, model).context("flowrt-policy on the bus")?;
    tracing::info!(%summary, "stopped");
    println!("flowrt-policy summary {summary}");
    Ok(())
}
