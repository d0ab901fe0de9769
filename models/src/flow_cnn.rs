//! The CNN over predicted flow masks in the policy's observation encoder, trained from scratch:
//! stride-2 Conv2d(3) -> GroupNorm -> Mish stages, global average pooling, a linear projection.

use crate::activation::mish;
use candle_core::{Module, Result, Tensor};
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
    /// Names as `nn.ModuleList([nn.Sequential(Conv2d, GroupNorm, Mish), ...])` then `proj`.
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
            proj: linear(cin, cfg.out_dim, vb.pp("proj"))?,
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
        self.proj.forward(&x.mean((2, 3))?)
    }
}
