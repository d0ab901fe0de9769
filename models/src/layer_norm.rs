//! LayerNorm and softmax that record gradients when training: candle's fused kernels have no
//! backward, so they run only when nothing in the call tracks gradients.

use candle_core::{D, Module, Result, Tensor};
use candle_nn::VarBuilder;

/// LayerNorm over the last dimension with weight and bias (PyTorch's `nn.LayerNorm` names).
#[derive(Debug, Clone)]
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f64,
}

impl LayerNorm {
    pub fn new(dim: usize, eps: f64, vb: VarBuilder) -> Result<Self> {
        let weight = vb.get_with_hints(dim, "weight", candle_nn::init::ONE)?;
        let bias = vb.get_with_hints(dim, "bias", candle_nn::init::ZERO)?;
        Ok(Self { weight, bias, eps })
    }
}

impl Module for LayerNorm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let tracked = x.track_op() || self.weight.track_op() || self.bias.track_op();
        if !tracked && x.is_contiguous() {
            return candle_nn::ops::layer_norm(x, &self.weight, &self.bias, self.eps as f32);
        }
        let mean = x.mean_keepdim(D::Minus1)?;
        let centred = x.broadcast_sub(&mean)?;
        let var = centred.sqr()?.mean_keepdim(D::Minus1)?;
        centred
            .broadcast_div(&(var + self.eps)?.sqrt()?)?
            .broadcast_mul(&self.weight)?
            .broadcast_add(&self.bias)
    }
}

/// Softmax over the last dimension; fused unless gradients are tracked.
pub fn softmax_last_dim(x: &Tensor) -> Result<Tensor> {
    if x.track_op() {
        candle_nn::ops::softmax(x, D::Minus1)
    } else {
        candle_nn::ops::softmax_last_dim(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::max_abs_diff;
    use candle_core::{DType, Device, Var};

    #[test]
    fn fused_and_primitive_paths_agree_and_only_the_primitive_one_has_gradients() {
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 2., (3, 5, 16), &dev).unwrap();
        let w = Tensor::randn(1f32, 0.1, 16, &dev).unwrap();
        let b = Tensor::randn(0f32, 0.1, 16, &dev).unwrap();
        let fused = LayerNorm {
            weight: w.clone(),
            bias: b.clone(),
            eps: 1e-6,
        };
        let wv = Var::from_tensor(&w).unwrap();
        let tracked = LayerNorm {
            weight: wv.as_tensor().clone(),
            bias: b,
            eps: 1e-6,
        };
        let y0 = fused.forward(&x).unwrap();
        let y1 = tracked.forward(&x).unwrap();
        assert!(max_abs_diff(&y0, &y1) < 1e-5);
        let grads = y1.sqr().unwrap().sum_all().unwrap().backward().unwrap();
        let g = grads.get(wv.as_tensor()).expect("weight gradient");
        assert!(
            g.abs()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
                > 0.0
        );

        let xv = Var::from_tensor(&x).unwrap();
        let s0 = softmax_last_dim(&x).unwrap();
        let s1 = softmax_last_dim(xv.as_tensor()).unwrap();
        assert!(max_abs_diff(&s0, &s1) < 1e-6);
        let loss = (s1.narrow(2, 0, 1).unwrap().sum_all().unwrap())
            .to_dtype(DType::F32)
            .unwrap();
        let grads = loss.backward().unwrap();
        assert!(grads.get(xv.as_tensor()).is_some());
    }
}
