//! The CNN over predicted flow masks in the policy's observation encoder, trained from scratch:
//! stride-2 Conv2d(3) -> GroupNorm -> Mish stages, a spatial soft-argmax, a linear projection.
//!
//! The flow says *where* the object is and goes: a global average pool keeps what the features
//! are but throws that away (a policy with one trained on the demos fell 5 cm beside the box), so
//! each channel is reduced to the expected (x, y) of its softmax over positions, as Diffusion
//! Policy's robomimic encoders (`SpatialSoftmax`, after Levine et al. 2016) reduce image features.

use crate::activation::mish;
use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, GroupNorm, Linear, VarBuilder, conv2d, group_norm, linear};

#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Input channels: the h_f predicted masks.
    pub h_f: usize,
    pub channels: Vec<usize>,
    pub n_groups: usize,
    pub out_dim: usize,
}

#[derive(Debug, Clone)]
pub struct FlowCnn {
    convs: Vec<(Conv2d, GroupNorm)>,
    proj: Linear,
}

impl FlowCnn {
    /// Names as `nn.ModuleList([nn.Sequential(Conv2d, GroupNorm, Mish), ...])` then `proj`
    /// (2 · last channels -> out_dim).
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Self> {
        let stride2 = Conv2dConfig {
            stride: 2,
            padding: 1,
            ..Default::default()
        };
        let mut cin = cfg.h_f;
        let mut convs = Vec::with_capacity(cfg.channels.len());
        for (i, &cout) in cfg.channels.iter().enumerate() {
            let vb = vb.pp("convs").pp(i);
            convs.push((
                conv2d(cin, cout, 3, stride2, vb.pp(0))?,
                group_norm(cfg.n_groups, cout, 1e-5, vb.pp(1))?,
            ));
            cin = cout;
        }
        Ok(Self {
            convs,
            proj: linear(2 * cin, cfg.out_dim, vb.pp("proj"))?,
        })
    }
}

impl Module for FlowCnn {
    /// Mask probabilities (B, h_f, h, w) -> features (B, out_dim).
    fn forward(&self, flow: &Tensor) -> Result<Tensor> {
        let mut x = flow.clone();
        for (conv, norm) in &self.convs {
            x = mish(&norm.forward(&conv.forward(&x)?)?)?;
        }
        self.proj.forward(&spatial_soft_argmax(&x)?)
    }
}

/// (B, C, H, W) -> (B, 2C): per channel the expected x then y, in [-1, 1] (pixel centres at
/// `linspace(-1, 1)`), under its softmax over the H·W positions.
pub fn spatial_soft_argmax(x: &Tensor) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    // candle_nn's softmax, not softmax_last_dim: the fused kernel records no gradient.
    let p = candle_nn::ops::softmax(&x.reshape((b, c, h * w))?, D::Minus1)?;
    let lin = |n: usize| -> Vec<f32> {
        (0..n)
            .map(|i| {
                if n == 1 {
                    0.0
                } else {
                    -1.0 + 2.0 * i as f32 / (n - 1) as f32
                }
            })
            .collect()
    };
    let (xs, ys) = (lin(w), lin(h));
    let coords: Vec<f32> = (0..h * w).flat_map(|k| [xs[k % w], ys[k / w]]).collect();
    let coords = Tensor::from_vec(coords, (h * w, 2), x.device())?.to_dtype(x.dtype())?;
    p.broadcast_matmul(&coords)?.reshape((b, 2 * c))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    #[test]
    fn the_soft_argmax_finds_a_peak_and_moves_with_it() {
        let dev = Device::Cpu;
        let mut v = vec![0f32; 2 * 5 * 4];
        v[2 * 4 + 3] = 50.0; // channel 0: row 2, column 3 (the right edge)
        v[20 + 4 * 4] = 50.0; // channel 1: row 4 (the bottom), column 0
        let x = Tensor::from_vec(v, (1, 2, 5, 4), &dev).unwrap();
        let got = spatial_soft_argmax(&x).unwrap().to_vec2::<f32>().unwrap();
        let want = [1.0, 0.0, -1.0, 1.0];
        for (g, w) in got[0].iter().zip(want) {
            assert!((g - w).abs() < 1e-4, "{got:?} != {want:?}");
        }
        // Uniform features: the centre.
        let flat = Tensor::zeros((1, 1, 3, 3), DType::F32, &dev).unwrap();
        let got = spatial_soft_argmax(&flat)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        assert!(got[0].iter().all(|g| g.abs() < 1e-6), "{got:?}");
    }

    #[test]
    fn the_flow_features_tell_where_the_mask_is() {
        // Two masks with the same content at different places: a mean pool of a translation-
        // equivariant CNN gives (nearly) the same features, the soft-argmax must not.
        let (dev, cfg) = (
            Device::Cpu,
            Config {
                h_f: 1,
                channels: vec![8, 8],
                n_groups: 4,
                out_dim: 16,
            },
        );
        let net = FlowCnn::new(&cfg, crate::weights::seeded(3, DType::F32, &dev)).unwrap();
        let square = |r: usize, c: usize| {
            let mut v = vec![0f32; 32 * 32];
            for i in r..r + 4 {
                for j in c..c + 4 {
                    v[i * 32 + j] = 1.0;
                }
            }
            Tensor::from_vec(v, (1, 1, 32, 32), &dev).unwrap()
        };
        let a = net.forward(&square(8, 8)).unwrap();
        let b = net.forward(&square(8, 20)).unwrap();
        let d = (a - b).unwrap().abs().unwrap().max_all().unwrap();
        assert!(d.to_scalar::<f32>().unwrap() > 1e-2);
    }
}
