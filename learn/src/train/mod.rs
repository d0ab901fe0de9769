//! `flowrt train`: the object-flow predictor and the flow-conditioned diffusion policy from demo
//! episodes ([`crate::learn`]), in candle, on the CPU or a GPU (`--device cuda:N` in a build with
//! candle's cuda feature). The checkpoints load in flowrt-predictor and flowrt-policy unchanged.
//!
//! Both trainings are seeded (initialisation, split, batch order, augmentation, diffusion
//! noise): the same data, options and seed give the same weights. Each writes periodic
//! checkpoints next to `--out` and a JSON report (`<out>.report.json`).

pub mod augment;
pub mod cli;
pub mod optim;
pub mod policy;
pub mod predictor;
pub mod progress;
pub mod samples;

use std::path::{Path, PathBuf};

use candle_core::Device;

use crate::DatasetError;
use flowrt_infer::model::ModelError;

/// A training could not run; each says what to change.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Weights(#[from] flowrt_models::weights::WeightsError),
    #[error("{flag} = {value:?}: {reason}")]
    Option {
        flag: &'static str,
        value: String,
        reason: String,
    },
    #[error("{0}")]
    Data(String),
    #[error("{what}: {source}")]
    Candle {
        what: String,
        source: candle_core::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl TrainError {
    /// Wraps a candle error with what was being done.
    pub fn candle(what: impl Into<String>) -> impl FnOnce(candle_core::Error) -> Self {
        let what = what.into();
        move |source| TrainError::Candle { what, source }
    }
}

/// The device `--device` names: "cpu" or "cuda:N".
pub fn device(name: &str) -> Result<Device, TrainError> {
    flowrt_infer::model::open_device(name).map_err(|reason| TrainError::Option {
        flag: "--device",
        value: name.to_owned(),
        reason,
    })
}

/// Creates the folder `out` goes into, before hours are spent on what it will hold.
pub fn prepare_out(out: &Path) -> Result<(), TrainError> {
    match out.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(dir) => std::fs::create_dir_all(dir).map_err(|source| TrainError::Write {
            path: dir.to_owned(),
            source,
        }),
        None => Ok(()),
    }
}

/// `<out without .safetensors><suffix>`, next to `out`.
pub fn sibling(out: &Path, suffix: &str) -> PathBuf {
    let name = out.file_name().map_or_else(String::new, |n| {
        let n = n.to_string_lossy();
        n.strip_suffix(".safetensors").unwrap_or(&n).to_owned()
    });
    out.with_file_name(format!("{name}{suffix}"))
}

/// What every training reports.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Run {
    pub weights: PathBuf,
    pub seed: u64,
    pub steps: usize,
    pub batch: usize,
    pub train_episodes: usize,
    pub train_samples: usize,
    pub seconds: f64,
    pub seconds_per_step: f64,
    /// Mean loss over the first and over the last tenth of the steps.
    pub first_loss: f64,
    pub last_loss: f64,
}

impl Run {
    /// The run that wrote `weights` with these `losses`, one per step, in `seconds`.
    pub fn new(
        weights: &Path,
        (seed, batch): (u64, usize),
        (train_episodes, train_samples): (usize, usize),
        seconds: f64,
        losses: &[f64],
    ) -> Self {
        let tenth = (losses.len() / 10).max(1).min(losses.len());
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        Self {
            weights: weights.to_owned(),
            seed,
            steps: losses.len(),
            batch,
            train_episodes,
            train_samples,
            seconds,
            seconds_per_step: seconds / losses.len().max(1) as f64,
            first_loss: mean(&losses[..tenth]),
            last_loss: mean(&losses[losses.len() - tenth..]),
        }
    }
}

/// Writes `value` as pretty JSON to `path`.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), TrainError> {
    let text = serde_json::to_string_pretty(value).unwrap_or_default();
    std::fs::write(path, text + "\n").map_err(|source| TrainError::Write {
        path: path.to_owned(),
        source,
    })
}
