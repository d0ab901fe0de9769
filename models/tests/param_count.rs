//! The paper-size UNet has Diffusion Policy's parameter count, 62,989,959 + 14,336·G for a
//! global condition of width G (built on shapes only: every tensor is a broadcast zero).

use candle_core::{DType, Device, Shape, Tensor};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder};
use flowrt_models::unet1d::{ConditionalUnet1D, Config};
use std::sync::{Arc, Mutex};

#[derive(Default)]
struct Count(Arc<Mutex<usize>>);

impl SimpleBackend for Count {
    fn get(
        &self,
        s: Shape,
        _: &str,
        _: Init,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Tensor> {
        *self.0.lock().unwrap() += s.elem_count();
        Tensor::zeros((), dtype, dev)?.broadcast_as(s)
    }
    fn get_unchecked(&self, name: &str, _: DType, _: &Device) -> candle_core::Result<Tensor> {
        candle_core::bail!("no shape for {name}")
    }
    fn contains_tensor(&self, _: &str) -> bool {
        true
    }
}

fn count(cfg: &Config) -> usize {
    let total = Arc::new(Mutex::new(0));
    let vb = VarBuilder::from_backend(Box::new(Count(total.clone())), DType::F32, Device::Cpu);
    ConditionalUnet1D::new(cfg, vb).unwrap();
    *total.lock().unwrap()
}

#[test]
fn paper_unet_has_the_reference_parameter_count() {
    assert_eq!(count(&Config::paper(7, 1024)), 77_670_023);
    let g = flowrt_models::policy::Config::paper().global_cond_dim();
    assert_eq!(count(&Config::paper(7, g)), 62_989_959 + 14_336 * g);
}
