//! What `flowrt up` checks before it starts any service, so a deployment that cannot run fails
//! whole, with the service's own error, instead of half-starting and tearing down again.

use rt_config::{Config, PolicyBackend};

use flowrt_policy::model::PolicyModel;
use flowrt_predictor::model::FlowModel;

/// Builds the models the deployment's services would build (weights file, preset against
/// `[cadence]`, device, instruction encoder) and drops them again; an unreadable or mismatched
/// weights file is reported here, naming the file and the tensor, before any child exists.
pub fn check_models(cfg: &Config) -> anyhow::Result<()> {
    FlowModel::configure(cfg).map_err(|e| anyhow::anyhow!("flowrt-predictor cannot start: {e}"))?;
    if cfg.policy.backend == PolicyBackend::Rust {
        PolicyModel::configure(cfg)
            .map_err(|e| anyhow::anyhow!("flowrt-policy cannot start: {e}"))?;
    }
    Ok(())
}
