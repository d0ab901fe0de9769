//! Fixture access shared by the integration tests.

use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;
use std::path::PathBuf;

pub fn fixture_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// A fixture's tensors, floats as f32 (some are stored as f16 to keep the fixtures small).
pub fn load(name: &str) -> HashMap<String, Tensor> {
    let tensors =
        candle_core::safetensors::load(fixture_path(name), &Device::Cpu).unwrap_or_else(|e| {
            panic!("fixture {name}: {e}; regenerate with models/reference/reference.py")
        });
    tensors
        .into_iter()
        .map(|(k, t)| {
            let t = if t.dtype() == DType::F16 {
                t.to_dtype(DType::F32).unwrap()
            } else {
                t
            };
            (k, t)
        })
        .collect()
}

/// `max |a - b| / max |b|`, in f64.
pub fn rel_err(a: &Tensor, b: &Tensor) -> f64 {
    assert_eq!(a.dims(), b.dims(), "shapes differ");
    let a = a.to_dtype(DType::F64).unwrap();
    let b = b.to_dtype(DType::F64).unwrap();
    let diff = (&a - &b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap();
    let scale = b.abs().unwrap().flatten_all().unwrap().max(0).unwrap();
    diff.to_scalar::<f64>().unwrap() / scale.to_scalar::<f64>().unwrap().max(1e-12)
}
