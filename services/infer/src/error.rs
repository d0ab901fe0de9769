//! Why an inference service stopped.

use std::fmt::Display;
use std::process::ExitCode;

use flowrt_runtime::bus::BusError;
use flowrt_runtime::lifecycle::{self, Process, Service};
use rt_config::Config;

use crate::model::ModelError;

/// An inference service could not set its model up, or lost the bus.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The model of `[section]` could not be built (weights, preset, device, instruction).
    #[error("setting up the model of [{section}]")]
    Model {
        /// `predictor` or `policy`.
        section: &'static str,
        /// What failed.
        #[source]
        source: ModelError,
    },
    /// A bus port failed.
    #[error("on the bus")]
    Bus(#[from] BusError),
}

/// An inference service's whole `main`: the lifecycle around building the model of `[section]`
/// from the deployment, then running it on the bus.
pub fn serve<M, S: Display + serde::Serialize>(
    service: Service,
    section: &'static str,
    configure: fn(&Config) -> Result<M, ModelError>,
    run: fn(&mut Process, M) -> Result<S, BusError>,
) -> ExitCode {
    lifecycle::main(service, |process| {
        let model = configure(process.config())
            .map_err(|source| ServiceError::Model { section, source })?;
        Ok::<_, ServiceError>(run(process, model)?)
    })
}
