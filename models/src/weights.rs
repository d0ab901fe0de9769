//! Weights: safetensors checkpoints loaded by name with errors that name the tensor and both
//! shapes, saving, and a seeded random initialisation (per tensor name, so it does not depend on
//! the order a model asks for its tensors) for tests, the default demo and training.
//!
//! ```
//! use candle_core::{DType, Device};
//! use flowrt_models::unet1d::{Config, ConditionalUnet1D};
//! use flowrt_models::weights::{Checkpoint, TrainableVars};
//! let cfg = Config::tiny(7, 32);
//! let vars = TrainableVars::new(3);
//! ConditionalUnet1D::new(&cfg, vars.var_builder(DType::F32, &Device::Cpu)).unwrap();
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("unet.safetensors");
//! vars.save(&path).unwrap();
//! let ckpt = Checkpoint::load(&path, &Device::Cpu).unwrap();
//! ckpt.build(DType::F32, |vb| ConditionalUnet1D::new(&cfg, vb)).unwrap();
//! assert!(ckpt.unused().is_empty());
//! ```

use crate::rng::standard_normal;
use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::VarBuilder;
use candle_nn::init::{Init, NormalOrUniform};
use candle_nn::var_builder::SimpleBackend;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error(
        "cannot read weights file {path}: {source}; check the path and that it is a safetensors file"
    )]
    Read {
        path: PathBuf,
        source: candle_core::Error,
    },
    #[error(
        "weights file {path} has no tensor `{name}` (the model expects shape {expected:?}); check that the file was saved from this model and preset"
    )]
    Missing {
        path: PathBuf,
        name: String,
        expected: Vec<usize>,
    },
    #[error(
        "tensor `{name}` in {path} has shape {found:?} but the model expects {expected:?}; the checkpoint and the model config (preset) disagree"
    )]
    Shape {
        path: PathBuf,
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("building the model from {path} failed: {source}")]
    Build {
        path: PathBuf,
        source: candle_core::Error,
    },
    #[error(
        "cannot write weights file {path}: {source}; check that its folder exists and is writable"
    )]
    Write {
        path: PathBuf,
        source: candle_core::Error,
    },
}

/// A loaded safetensors file that models are built from by name.
pub struct Checkpoint {
    path: PathBuf,
    tensors: HashMap<String, Tensor>,
    used: Mutex<HashSet<String>>,
    first_error: Mutex<Option<WeightsError>>,
}

impl Checkpoint {
    pub fn load(path: impl AsRef<Path>, device: &Device) -> Result<Self, WeightsError> {
        let path = path.as_ref().to_path_buf();
        let tensors =
            candle_core::safetensors::load(&path, device).map_err(|source| WeightsError::Read {
                path: path.clone(),
                source,
            })?;
        Ok(Self::from_tensors(path, tensors))
    }

    /// Wraps tensors already in memory; `label` names them in errors.
    pub fn from_tensors(label: impl Into<PathBuf>, tensors: HashMap<String, Tensor>) -> Self {
        Self {
            path: label.into(),
            tensors,
            used: Mutex::default(),
            first_error: Mutex::default(),
        }
    }

    /// Builds a model whose tensors all come from this file, converted to `dtype`.
    pub fn build<M>(
        &self,
        dtype: DType,
        f: impl FnOnce(VarBuilder) -> candle_core::Result<M>,
    ) -> Result<M, WeightsError> {
        let device = self
            .tensors
            .values()
            .next()
            .map_or(Device::Cpu, |t| t.device().clone());
        let vb = VarBuilder::from_backend(Box::new(CheckedBackend(self)), dtype, device);
        let built = f(vb);
        let recorded = self
            .first_error
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        // A model may probe names and fall back (BERT's optional `bert.` prefix): a miss only
        // matters when the build fails.
        match (built, recorded) {
            (Ok(m), _) => Ok(m),
            (Err(_), Some(e)) => Err(e),
            (Err(source), None) => Err(WeightsError::Build {
                path: self.path.clone(),
                source,
            }),
        }
    }

    /// Names in the file that no model built from it asked for, sorted.
    pub fn unused(&self) -> Vec<String> {
        let used = self.used.lock().unwrap_or_else(PoisonError::into_inner);
        let mut names: Vec<String> = self
            .tensors
            .keys()
            .filter(|n| !used.contains(*n))
            .cloned()
            .collect();
        names.sort();
        names
    }

    fn fetch(&self, name: &str, shape: &Shape, dtype: DType) -> candle_core::Result<Tensor> {
        let error = match self.tensors.get(name) {
            Some(t) if t.shape() == shape => {
                self.used
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .insert(name.to_string());
                return t.to_dtype(dtype);
            }
            Some(t) => WeightsError::Shape {
                path: self.path.clone(),
                name: name.to_string(),
                expected: shape.dims().to_vec(),
                found: t.dims().to_vec(),
            },
            None => WeightsError::Missing {
                path: self.path.clone(),
                name: name.to_string(),
                expected: shape.dims().to_vec(),
            },
        };
        let msg = error.to_string();
        self.first_error
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get_or_insert(error);
        Err(candle_core::Error::Msg(msg))
    }
}

struct CheckedBackend<'a>(&'a Checkpoint);

impl SimpleBackend for CheckedBackend<'_> {
    fn get(
        &self,
        s: Shape,
        name: &str,
        _: Init,
        dtype: DType,
        _: &Device,
    ) -> candle_core::Result<Tensor> {
        self.0.fetch(name, &s, dtype)
    }

    fn get_unchecked(&self, name: &str, dtype: DType, _: &Device) -> candle_core::Result<Tensor> {
        match self.0.tensors.get(name) {
            Some(t) => self.0.fetch(name, &t.shape().clone(), dtype),
            None => candle_core::bail!(
                "weights file {} has no tensor `{name}`",
                self.0.path.display()
            ),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.0.tensors.contains_key(name)
    }
}

/// Saves named tensors as a safetensors file.
pub fn save(tensors: &HashMap<String, Tensor>, path: impl AsRef<Path>) -> Result<(), WeightsError> {
    let path = path.as_ref();
    candle_core::safetensors::save(tensors, path).map_err(|source| WeightsError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// A builder of frozen, randomly initialised tensors, reproducible from `seed`.
pub fn seeded(seed: u64, dtype: DType, device: &Device) -> VarBuilder<'static> {
    VarBuilder::from_backend(Box::new(Seeded { seed, vars: None }), dtype, device.clone())
}

/// Seeded trainable variables: build a model from [`TrainableVars::var_builder`], then hand
/// [`TrainableVars::vars`] to an optimiser and [`TrainableVars::save`] the result.
#[derive(Clone)]
pub struct TrainableVars {
    seed: u64,
    vars: Arc<Mutex<BTreeMap<String, Var>>>,
}

impl TrainableVars {
    pub fn new(seed: u64) -> Self {
        Self {
            seed,
            vars: Arc::default(),
        }
    }

    pub fn var_builder(&self, dtype: DType, device: &Device) -> VarBuilder<'static> {
        let backend = Seeded {
            seed: self.seed,
            vars: Some(self.vars.clone()),
        };
        VarBuilder::from_backend(Box::new(backend), dtype, device.clone())
    }

    /// Every variable created so far, by name.
    pub fn vars(&self) -> Vec<(String, Var)> {
        let vars = self.vars.lock().unwrap_or_else(PoisonError::into_inner);
        vars.iter().map(|(n, v)| (n.clone(), v.clone())).collect()
    }

    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), WeightsError> {
        let tensors = self
            .vars()
            .into_iter()
            .map(|(n, v)| (n, v.as_tensor().clone()))
            .collect();
        save(&tensors, path)
    }
}

struct Seeded {
    seed: u64,
    vars: Option<Arc<Mutex<BTreeMap<String, Var>>>>,
}

impl SimpleBackend for Seeded {
    fn get(
        &self,
        s: Shape,
        name: &str,
        h: Init,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Tensor> {
        let Some(vars) = &self.vars else {
            return init_tensor(self.seed, name, &s, h, dev)?.to_dtype(dtype);
        };
        let mut vars = vars.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(v) = vars.get(name) {
            if v.shape() != &s {
                candle_core::bail!(
                    "variable `{name}` requested as {s:?} and as {:?}",
                    v.shape()
                );
            }
            return Ok(v.as_tensor().clone());
        }
        let var = Var::from_tensor(&init_tensor(self.seed, name, &s, h, dev)?.to_dtype(dtype)?)?;
        vars.insert(name.to_string(), var.clone());
        Ok(var.as_tensor().clone())
    }

    fn get_unchecked(&self, name: &str, _: DType, _: &Device) -> candle_core::Result<Tensor> {
        candle_core::bail!("seeded initialisation needs the shape of `{name}`")
    }

    /// Only tensors already created: a model probing for optional names gets the plain layout.
    fn contains_tensor(&self, name: &str) -> bool {
        self.vars.as_ref().is_some_and(|v| {
            v.lock()
                .unwrap_or_else(PoisonError::into_inner)
                .contains_key(name)
        })
    }
}

/// PyTorch-style initialisation following candle's hints, from a generator seeded by
/// `seed` and the tensor's name.
fn init_tensor(
    seed: u64,
    name: &str,
    shape: &Shape,
    hint: Init,
    dev: &Device,
) -> candle_core::Result<Tensor> {
    let fnv = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ fnv);
    let n = shape.elem_count();
    let data: Vec<f32> = match hint {
        Init::Const(c) => vec![c as f32; n],
        Init::Randn { mean, stdev } => (0..n)
            .map(|_| (mean + stdev * standard_normal(&mut rng)) as f32)
            .collect(),
        Init::Uniform { lo, up } => (0..n).map(|_| rng.random_range(lo..=up) as f32).collect(),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let std = non_linearity.gain() / (fan.for_shape(shape).max(1) as f64).sqrt();
            match dist {
                NormalOrUniform::Normal => (0..n)
                    .map(|_| (std * standard_normal(&mut rng)) as f32)
                    .collect(),
                NormalOrUniform::Uniform => {
                    let bound = 3f64.sqrt() * std;
                    (0..n)
                        .map(|_| rng.random_range(-bound..=bound) as f32)
                        .collect()
                }
            }
        }
    };
    Tensor::from_vec(data, shape.clone(), dev)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_tensors_depend_on_seed_and_name_only() {
        let dev = Device::Cpu;
        let get = |seed, name| {
            seeded(seed, DType::F32, &dev)
                .get_with_hints((4, 3), name, candle_nn::init::DEFAULT_KAIMING_NORMAL)
                .unwrap()
        };
        let (a, b, c, d) = (
            get(5, "x.weight"),
            get(5, "x.weight"),
            get(6, "x.weight"),
            get(5, "y.weight"),
        );
        let v = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(v(&a), v(&b));
        assert_ne!(v(&a), v(&c));
        assert_ne!(v(&a), v(&d));
    }

    #[test]
    fn mismatches_name_the_tensor_and_both_shapes() {
        let dev = Device::Cpu;
        let t = Tensor::zeros((2, 3), DType::F32, &dev).unwrap();
        let ckpt = Checkpoint::from_tensors(
            "w.safetensors",
            HashMap::from([("a.weight".to_string(), t)]),
        );
        let err = ckpt
            .build(DType::F32, |vb| vb.get((3, 2), "a.weight"))
            .unwrap_err();
        assert!(
            matches!(&err, WeightsError::Shape { name, expected, found, .. }
            if name == "a.weight" && expected == &[3, 2] && found == &[2, 3])
        );
        assert!(err.to_string().contains("a.weight") && err.to_string().contains("[3, 2]"));
        let err = ckpt
            .build(DType::F32, |vb| vb.get(4, "b.bias"))
            .unwrap_err();
        assert!(matches!(&err, WeightsError::Missing { name, .. } if name == "b.bias"));
        let err = Checkpoint::load("/nonexistent/w.safetensors", &dev)
            .err()
            .unwrap();
        assert!(err.to_string().contains("/nonexistent/w.safetensors"));
        assert_eq!(ckpt.unused(), vec!["a.weight".to_string()]);
    }
}
