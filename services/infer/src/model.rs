//! Models from the deployment config: the device, weights from a safetensors file or a seeded
//! random initialisation, and the instruction embedding, computed once.

use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use flowrt_models::instruction::{InstructionEncoder, InstructionError};
use flowrt_models::weights::{self, Checkpoint, WeightsError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rt_config::{ModelCommon, Preset};

/// A model could not be set up; each names the config key to fix.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{key} = {value:?}: {reason}")]
    Device {
        key: String,
        value: String,
        reason: String,
    },
    #[error("{key}: {source}")]
    Weights {
        key: String,
        source: Box<WeightsError>,
    },
    #[error("predictor.text_encoder = {value:?}: {source}")]
    Instruction {
        value: String,
        source: Box<InstructionError>,
    },
    #[error(
        "{key} = {configured} but the {preset} preset is built for {model}: set {key} = {model} or use weights of another size"
    )]
    Horizon {
        key: &'static str,
        configured: u32,
        preset: &'static str,
        model: usize,
    },
    #[error(
        "predictor.text_encoder = {encoder:?} gives embeddings {found} wide, the {preset} predictor expects {expected}: use a text encoder of that width or another preset"
    )]
    InstructionWidth {
        encoder: String,
        preset: &'static str,
        found: usize,
        expected: usize,
    },
    #[error("the warm-up inference of the {service} failed: {source}")]
    WarmUp {
        service: &'static str,
        source: InferError,
    },
    #[error("{what}: {source}")]
    Candle {
        what: String,
        source: candle_core::Error,
    },
}

impl ModelError {
    /// Wraps a candle error with what was being done.
    pub fn candle(what: impl Into<String>) -> impl FnOnce(candle_core::Error) -> Self {
        let what = what.into();
        move |source| ModelError::Candle { what, source }
    }
}

/// Fails unless the config's horizon `key` (e.g. `cadence.h_o`) equals the model's.
pub fn check_horizon(
    key: &'static str,
    configured: u32,
    preset: Preset,
    model: usize,
) -> Result<(), ModelError> {
    if configured as usize == model {
        return Ok(());
    }
    Err(ModelError::Horizon {
        key,
        configured,
        preset: rt_config::Choice::name(preset),
        model,
    })
}

/// One inference failed; the service counts it and goes on.
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    #[error(transparent)]
    Frame(#[from] crate::preprocess::FrameError),
    #[error("inference failed: {0}")]
    Model(#[from] candle_core::Error),
}

/// The device `section.device` names ("cpu" or "cuda:N").
pub fn device(section: &str, common: &ModelCommon) -> Result<Device, ModelError> {
    open_device(&common.device).map_err(|reason| ModelError::Device {
        key: format!("{section}.device"),
        value: common.device.clone(),
        reason,
    })
}

/// "cpu" or "cuda:N" as a device, or why not.
pub fn open_device(name: &str) -> Result<Device, String> {
    match name.strip_prefix("cuda:") {
        None if name == "cpu" => Ok(Device::Cpu),
        None => Err("must be \"cpu\" or \"cuda:N\"".into()),
        Some(n) => {
            let ordinal = n
                .parse::<usize>()
                .map_err(|e| format!("not a GPU number: {e}"))?;
            Device::new_cuda(ordinal).map_err(|e| {
                format!(
                    "{e}; this build has no CUDA (build with `--features candle-core/cuda`) or that GPU is missing: use \"cpu\""
                )
            })
        }
    }
}

/// Builds a model from `section.weights`: a safetensors file, or "random" (seeded by
/// `section.seed`). Tensors of the file that the model did not ask for are logged: a sign of a
/// checkpoint saved from another model.
pub fn build<M>(
    section: &str,
    common: &ModelCommon,
    device: &Device,
    f: impl FnOnce(VarBuilder) -> candle_core::Result<M>,
) -> Result<M, ModelError> {
    let key = format!("{section}.weights");
    if common.random_weights() {
        return f(weights::seeded(common.seed, DType::F32, device))
            .map_err(ModelError::candle(format!("{key} = \"random\"")));
    }
    let wrap = |source| ModelError::Weights {
        key: key.clone(),
        source: Box::new(source),
    };
    let ckpt = Checkpoint::load(&common.weights, device).map_err(wrap)?;
    let model = ckpt.build(DType::F32, f).map_err(wrap)?;
    let unused = ckpt.unused();
    if !unused.is_empty() {
        tracing::warn!(file = %common.weights, ?unused, "{key}: tensors the model does not use");
    }
    Ok(model)
}

/// The instruction's embedding (1, dim), once: `encoder` is "seeded" (a standard-normal vector
/// drawn from the text and `seed`, standing in for BERT), a BERT directory, or an embedding table.
pub fn embed_instruction(
    encoder: &str,
    text: &str,
    seed: u64,
    dim: usize,
    device: &Device,
) -> Result<Tensor, ModelError> {
    if encoder == "seeded" {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ fnv1a(text.as_bytes()));
        return flowrt_models::rng::randn(&mut rng, (1, dim), device).map_err(ModelError::candle(
            "drawing the seeded instruction embedding",
        ));
    }
    let wrap = |source| ModelError::Instruction {
        value: encoder.to_owned(),
        source: Box::new(source),
    };
    let path = Path::new(encoder);
    let enc = if path.is_dir() {
        InstructionEncoder::from_bert_dir(path, device)
    } else {
        InstructionEncoder::from_table(path, device)
    }
    .map_err(wrap)?;
    enc.embed(text).map_err(wrap)
}

/// FNV-1a: a stable hash of the instruction text (std's hasher may change between releases).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_seeded_embedding_depends_on_text_and_seed_only() {
        let dev = Device::Cpu;
        let e = |text, seed| {
            embed_instruction("seeded", text, seed, 8, &dev)
                .unwrap()
                .to_vec2::<f32>()
                .unwrap()
        };
        assert_eq!(e("push left", 0), e("push left", 0));
        assert_ne!(e("push left", 0), e("push right", 0));
        assert_ne!(e("push left", 0), e("push left", 1));
        assert_eq!(e("push left", 0)[0].len(), 8);
    }

    #[test]
    fn a_missing_weights_file_names_the_key_and_the_path() {
        let common = ModelCommon {
            weights: "/nonexistent/pi_f.safetensors".into(),
            ..rt_config::Config::default().predictor.model
        };
        let err = build("predictor", &common, &Device::Cpu, |vb| vb.get(4, "w"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("predictor.weights") && err.contains("/nonexistent/pi_f.safetensors"),
            "{err}"
        );
    }
}
