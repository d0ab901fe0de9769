//! The instruction encoder, run once at start-up: a BERT-family model (candle-transformers' bert
//! and a `tokenizers` tokenizer) with mean pooling over the tokens, loaded from a local directory,
//! or a table of precomputed embeddings.
//!
//! ```
//! use candle_core::{Device, Tensor};
//! use flowrt_models::instruction::InstructionEncoder;
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("instructions.safetensors");
//! let row = Tensor::new(&[0.5f32, -1.0, 2.0], &Device::Cpu).unwrap();
//! let rows = [("push the black jello box to the left red point".to_string(), row)].into();
//! flowrt_models::weights::save(&rows, &path).unwrap();
//! let enc = InstructionEncoder::from_table(&path, &Device::Cpu).unwrap();
//! let e = enc.embed("push the black jello box to the left red point").unwrap();
//! assert_eq!(e.dims(), &[1, 3]);
//! assert!(enc.embed("wipe the table").is_err());
//! ```

use crate::weights::{Checkpoint, WeightsError};
use candle_core::{DType, Device, Tensor};
use candle_transformers::models::bert::{BertModel, Config as BertConfig};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use tokenizers::Tokenizer;

#[derive(Debug, thiserror::Error)]
pub enum InstructionError {
    #[error(
        "cannot read {path}: {source}; a BERT directory needs config.json, tokenizer.json and model.safetensors"
    )]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a BERT config: {source}")]
    Config {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("cannot load the tokenizer {path}: {message}")]
    Tokenizer { path: PathBuf, message: String },
    #[error("cannot tokenize instruction {text:?}: {message}")]
    Tokenize { text: String, message: String },
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error("embedding table {path}: {message}")]
    Table { path: PathBuf, message: String },
    #[error("instruction {text:?} is not in the embedding table; it has: {known:?}")]
    Unknown { text: String, known: Vec<String> },
    #[error("encoding the instruction failed: {0}")]
    Model(#[from] candle_core::Error),
}

pub struct InstructionEncoder {
    kind: Kind,
}

enum Kind {
    Bert {
        model: Box<BertModel>,
        tokenizer: Box<Tokenizer>,
        device: Device,
        dim: usize,
    },
    Table {
        rows: HashMap<String, Tensor>,
        dim: usize,
    },
}

impl InstructionEncoder {
    /// A BERT directory as Hugging Face saves one: `config.json`, `tokenizer.json`,
    /// `model.safetensors` (names with or without the `bert.` prefix).
    pub fn from_bert_dir(dir: impl AsRef<Path>, device: &Device) -> Result<Self, InstructionError> {
        let dir = dir.as_ref();
        let config_path = dir.join("config.json");
        let text =
            std::fs::read_to_string(&config_path).map_err(|source| InstructionError::Read {
                path: config_path.clone(),
                source,
            })?;
        let config: BertConfig =
            serde_json::from_str(&text).map_err(|source| InstructionError::Config {
                path: config_path,
                source,
            })?;
        let tok_path = dir.join("tokenizer.json");
        let tokenizer =
            Tokenizer::from_file(&tok_path).map_err(|e| InstructionError::Tokenizer {
                path: tok_path,
                message: e.to_string(),
            })?;
        let ckpt = Checkpoint::load(dir.join("model.safetensors"), device)?;
        let model = ckpt.build(DType::F32, |vb| BertModel::load(vb, &config))?;
        Ok(Self {
            kind: Kind::Bert {
                model: Box::new(model),
                tokenizer: Box::new(tokenizer),
                device: device.clone(),
                dim: config.hidden_size,
            },
        })
    }

    /// A safetensors file whose tensors are named by the instruction text, each of shape (dim,).
    pub fn from_table(path: impl AsRef<Path>, device: &Device) -> Result<Self, InstructionError> {
        let path = path.as_ref().to_path_buf();
        let rows =
            candle_core::safetensors::load(&path, device).map_err(|source| WeightsError::Read {
                path: path.clone(),
                source,
            })?;
        let table_err = |message: String| InstructionError::Table {
            path: path.clone(),
            message,
        };
        let mut dim = None;
        let mut converted = HashMap::with_capacity(rows.len());
        for (text, row) in rows {
            let d = match row.dims() {
                [d] => *d,
                other => {
                    return Err(table_err(format!(
                        "`{text}` has shape {other:?}, expected (dim,)"
                    )));
                }
            };
            if *dim.get_or_insert(d) != d {
                return Err(table_err(format!(
                    "`{text}` has width {d}, others {}",
                    dim.unwrap_or(d)
                )));
            }
            converted.insert(text, row.to_dtype(DType::F32)?.unsqueeze(0)?);
        }
        let dim = dim.ok_or_else(|| table_err("the table is empty".to_string()))?;
        Ok(Self {
            kind: Kind::Table {
                rows: converted,
                dim,
            },
        })
    }

    /// Width of the embedding.
    pub fn dim(&self) -> usize {
        match &self.kind {
            Kind::Bert { dim, .. } | Kind::Table { dim, .. } => *dim,
        }
    }

    /// The embedding of one instruction, (1, dim).
    pub fn embed(&self, text: &str) -> Result<Tensor, InstructionError> {
        match &self.kind {
            Kind::Table { rows, .. } => rows.get(text).cloned().ok_or_else(|| {
                let mut known: Vec<String> = rows.keys().cloned().collect();
                known.sort();
                InstructionError::Unknown {
                    text: text.to_string(),
                    known,
                }
            }),
            Kind::Bert {
                model,
                tokenizer,
                device,
                ..
            } => {
                let enc = tokenizer
                    .encode(text, true)
                    .map_err(|e| InstructionError::Tokenize {
                        text: text.to_string(),
                        message: e.to_string(),
                    })?;
                let ids = Tensor::new(enc.get_ids(), device)?.unsqueeze(0)?;
                let types = Tensor::new(enc.get_type_ids(), device)?.unsqueeze(0)?;
                let mask = Tensor::new(enc.get_attention_mask(), device)?.unsqueeze(0)?;
                let hidden = model.forward(&ids, &types, Some(&mask))?;
                Ok(mean_pool(&hidden, &mask)?)
            }
        }
    }
}

/// Mean of the token states where the attention mask is 1: (1, N, D), (1, N) -> (1, D).
fn mean_pool(hidden: &Tensor, mask: &Tensor) -> candle_core::Result<Tensor> {
    let mask = mask.to_dtype(hidden.dtype())?.unsqueeze(2)?;
    let sum = hidden.broadcast_mul(&mask)?.sum(1)?;
    sum.broadcast_div(&mask.sum(1)?.clamp(1e-9, f64::MAX)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_pooling_ignores_padding() {
        let dev = Device::Cpu;
        let hidden = Tensor::new(&[[[1f32, 2.0], [3.0, 4.0], [100.0, 100.0]]], &dev).unwrap();
        let mask = Tensor::new(&[[1u32, 1, 0]], &dev).unwrap();
        assert_eq!(
            mean_pool(&hidden, &mask).unwrap().to_vec2::<f32>().unwrap(),
            vec![vec![2.0, 3.0]]
        );
    }
}
