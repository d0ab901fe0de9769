//! ConvTranspose1d with a backward pass: candle's `conv_transpose1d` has none, so the transposed
//! convolution is computed as zero insertion, zero padding and a `conv1d` with the flipped kernel,
//! from the same `weight` (in, out, k) and `bias` tensors as PyTorch's `nn.ConvTranspose1d`
//! ([`crate::conv1d`]: candle's own conv1d has wrong gradients too).

use candle_core::{D, Module, Result, Tensor};
use candle_nn::VarBuilder;

#[derive(Debug, Clone)]
pub struct ConvTranspose1d {
    /// (in, out, k), as PyTorch stores it. The flipped kernel is derived from it on every
    /// forward: derived once, it would be a copy the optimiser's in-place updates never reach.
    weight: Tensor,
    /// Indices k-1 .. 0, to flip the kernel.
    flip: Tensor,
    bias: Tensor,
    stride: usize,
    padding: usize,
}

impl ConvTranspose1d {
    pub fn new(
        cin: usize,
        cout: usize,
        k: usize,
        stride: usize,
        padding: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        if stride == 0 || padding + 1 > k {
            candle_core::bail!(
                "ConvTranspose1d needs stride >= 1 and padding < kernel ({padding} >= {k})"
            );
        }
        let bound = 1.0 / ((cout * k) as f64).sqrt();
        let init = candle_nn::Init::Uniform {
            lo: -bound,
            up: bound,
        };
        let weight = vb.get_with_hints((cin, cout, k), "weight", init)?;
        let bias = vb.get_with_hints(cout, "bias", init)?;
        let flip = Tensor::from_vec((0..k as u32).rev().collect::<Vec<_>>(), k, weight.device())?;
        Ok(Self {
            weight,
            flip,
            bias,
            stride,
            padding,
        })
    }
}

impl Module for ConvTranspose1d {
    /// (B, in, L) -> (B, out, (L - 1)·stride - 2·padding + k).
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, c, l) = x.dims3()?;
        if l == 0 {
            candle_core::bail!("ConvTranspose1d got an empty sequence");
        }
        // (out, in, k), flipped along k.
        let kernel = self
            .weight
            .transpose(0, 1)?
            .contiguous()?
            .index_select(&self.flip, 2)?
            .contiguous()?;
        let k = kernel.dim(D::Minus1)?;
        let spread = if self.stride > 1 {
            let zeros = Tensor::zeros((b, c, l, self.stride - 1), x.dtype(), x.device())?;
            Tensor::cat(&[&x.unsqueeze(3)?, &zeros], 3)?
                .reshape((b, c, l * self.stride))?
                .narrow(2, 0, (l - 1) * self.stride + 1)?
        } else {
            x.clone()
        };
        let edge = k - 1 - self.padding;
        let padded = spread.pad_with_zeros(2, edge, edge)?;
        crate::conv1d::conv1d(&padded, &kernel, 0, 1)?.broadcast_add(&self.bias.reshape((
            1,
            (),
            1,
        ))?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};

    #[test]
    fn matches_candle_conv_transpose1d_and_has_gradients() {
        let dev = Device::Cpu;
        for (k, stride, pad) in [(4, 2, 1), (3, 1, 1), (5, 3, 2)] {
            let w = Tensor::randn(0f32, 1.0, (6, 5, k), &dev).unwrap();
            let bias = Tensor::randn(0f32, 1.0, 5, &dev).unwrap();
            let x = Var::randn(0f32, 1.0, (2, 6, 7), &dev).unwrap();
            let map = std::collections::HashMap::from([
                ("weight".to_string(), w.clone()),
                ("bias".to_string(), bias.clone()),
            ]);
            let vb = VarBuilder::from_tensors(map, DType::F32, &dev);
            let ours = ConvTranspose1d::new(6, 5, k, stride, pad, vb)
                .unwrap()
                .forward(x.as_tensor())
                .unwrap();
            let theirs = x
                .as_tensor()
                .conv_transpose1d(&w, pad, 0, stride, 1, 1)
                .unwrap()
                .broadcast_add(&bias.reshape((1, 5, 1)).unwrap())
                .unwrap();
            assert_eq!(ours.dims(), theirs.dims());
            let err = crate::max_abs_diff(&ours, &theirs);
            assert!(err < 1e-4, "k {k} stride {stride}: max error {err}");
            let grads = ours.sqr().unwrap().sum_all().unwrap().backward().unwrap();
            assert!(grads.get(x.as_tensor()).is_some());
        }
    }

    #[test]
    fn an_update_of_the_weight_variable_changes_the_output() {
        let dev = Device::Cpu;
        let vm = candle_nn::VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &dev);
        let conv = ConvTranspose1d::new(3, 2, 4, 2, 1, vb).unwrap();
        let x = Tensor::ones((1, 3, 5), DType::F32, &dev).unwrap();
        let before = conv.forward(&x).unwrap().sum_all().unwrap();
        let before: f32 = before.to_scalar().unwrap();
        let weight = &vm.data().lock().unwrap()["weight"];
        weight.set(&(weight.as_tensor() + 1.0).unwrap()).unwrap();
        let after: f32 = conv
            .forward(&x)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar()
            .unwrap();
        assert!((after - before).abs() > 1.0, "{before} -> {after}");
    }
}
