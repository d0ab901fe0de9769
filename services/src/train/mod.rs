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

use crate::infer::model::ModelError;
use crate::learn::DatasetError;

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
    let err = |reason: String| TrainError::Option {
        flag: "--device",
        value: name.to_owned(),
        reason,
    };
    match name.strip_prefix("cuda:") {
        None if name == "cpu" => Ok(Device::Cpu),
        None => Err(err("must be \"cpu\" or \"cuda:N\"".into())),
        Some(n) => {
            let ordinal = n
                .parse::<usize>()
                .map_err(|e| err(format!("not a GPU number: {e}")))?;
            Device::new_cuda(ordinal).map_err(|e| {
                err(format!(
                    "{e}; build with `--features candle-core/cuda` on a machine with CUDA, or use \"cpu\""
                ))
            })
        }
    }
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

/// Writes `value` as pretty JSON to `path`.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), TrainError> {
    let text = serde_json::to_string_pretty(value).unwrap_or_default();
    std::fs::write(path, text + "\n").map_err(|source| TrainError::Write {
        path: path.to_owned(),
        source,
    })
}
