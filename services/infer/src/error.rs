//! Why an inference service stopped.

use flowrt_runtime::bus::BusError;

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
