//! Diffusion Policy's ConditionalUnet1D (real-stanford/diffusion_policy,
//! `model/diffusion/conditional_unet1d.py`) with its parameter names, so its state_dicts load as is.
//!
//! Conv1dBlock = Conv1d(k, pad k/2) -> GroupNorm -> Mish; residual blocks with FiLM conditioning on
//! [sinusoidal step embedding MLP, global condition]; Conv1d(3, stride 2) down, ConvTranspose1d(4,
//! stride 2, pad 1) up (with a backward, see [`crate::conv_transpose`]).

use crate::activation::mish;
use crate::conv_transpose::ConvTranspose1d;
use crate::conv1d::Conv1d;
use candle_core::{D, Module, Result, Tensor};
use candle_nn::{GroupNorm, Linear, VarBuilder, group_norm, linear};

#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Action dimension (channels of the denoised sequence).
    pub input_dim: usize,
    pub global_cond_dim: usize,
    pub down_dims: Vec<usize>,
    pub kernel_size: usize,
    pub n_groups: usize,
    pub diffusion_step_embed_dim: usize,
    /// FiLM with a predicted scale and bias (Diffusion Policy's CNN configs use `true`).
    pub cond_predict_scale: bool,
}

impl Config {
    /// Diffusion Policy's common CNN configuration: down_dims (256, 512, 1024), kernel 5, 8 groups, dsed 128.
    pub fn paper(input_dim: usize, global_cond_dim: usize) -> Self {
        Self {
            input_dim,
            global_cond_dim,
            down_dims: vec![256, 512, 1024],
            kernel_size: 5,
            n_groups: 8,
            diffusion_step_embed_dim: 128,
            cond_predict_scale: true,
        }
    }

    /// The same layout at 1/8 of the width, fast on two CPU cores.
    pub fn tiny(input_dim: usize, global_cond_dim: usize) -> Self {
        Self {
            down_dims: vec![32, 64, 128],
            diffusion_step_embed_dim: 32,
            ..Self::paper(input_dim, global_cond_dim)
        }
    }

    /// The horizon must halve cleanly at each downsampling.
    pub fn horizon_divisor(&self) -> usize {
        1 << self.down_dims.len().saturating_sub(1)
    }
}

/// `nn.Sequential(Conv1d, GroupNorm, Mish)` named `block.0`, `block.1`.
#[derive(Debug, Clone)]
struct Conv1dBlock {
    conv: Conv1d,
    norm: GroupNorm,
}

impl Conv1dBlock {
    fn new(cin: usize, cout: usize, k: usize, n_groups: usize, vb: VarBuilder) -> Result<Self> {
        let vb = vb.pp("block");
        Ok(Self {
            conv: Conv1d::new(cin, cout, k, k / 2, 1, vb.pp(0))?,
            norm: group_norm(n_groups, cout, 1e-5, vb.pp(1))?,
        })
    }
}

impl Module for Conv1dBlock {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        mish(&self.norm.forward(&self.conv.forward(x)?)?)
    }
}

#[derive(Debug, Clone)]
struct ResidualBlock {
    blocks: [Conv1dBlock; 2],
    cond_encoder: Linear,
    residual_conv: Option<Conv1d>,
    out_channels: usize,
    predict_scale: bool,
}

impl ResidualBlock {
    fn new(cin: usize, cout: usize, cfg: &Config, vb: VarBuilder) -> Result<Self> {
        let cond_dim = cfg.diffusion_step_embed_dim + cfg.global_cond_dim;
        let (k, g) = (cfg.kernel_size, cfg.n_groups);
        let cond_channels = if cfg.cond_predict_scale {
            2 * cout
        } else {
            cout
        };
        let residual_conv = if cin == cout {
            None
        } else {
            Some(Conv1d::new(cin, cout, 1, 0, 1, vb.pp("residual_conv"))?)
        };
        Ok(Self {
            blocks: [
                Conv1dBlock::new(cin, cout, k, g, vb.pp("blocks").pp(0))?,
                Conv1dBlock::new(cout, cout, k, g, vb.pp("blocks").pp(1))?,
            ],
            // nn.Sequential(Mish, Linear, Rearrange): the Linear is entry 1.
            cond_encoder: linear(cond_dim, cond_channels, vb.pp("cond_encoder").pp(1))?,
            residual_conv,
            out_channels: cout,
            predict_scale: cfg.cond_predict_scale,
        })
    }

    fn forward(&self, x: &Tensor, cond: &Tensor) -> Result<Tensor> {
        let out = self.blocks[0].forward(x)?;
        let embed = self.cond_encoder.forward(&mish(cond)?)?.unsqueeze(2)?;
        let out = if self.predict_scale {
            let scale = embed.narrow(1, 0, self.out_channels)?;
            let bias = embed.narrow(1, self.out_channels, self.out_channels)?;
            out.broadcast_mul(&scale)?.broadcast_add(&bias)?
        } else {
            out.broadcast_add(&embed)?
        };
        let out = self.blocks[1].forward(&out)?;
        match &self.residual_conv {
            Some(conv) => out + conv.forward(x)?,
            None => out + x,
        }
    }
}

/// One level of the encoder or decoder: two residual blocks and an optional resampling.
#[derive(Debug, Clone)]
struct Level<R> {
    res: [ResidualBlock; 2],
    resample: Option<R>,
}

#[derive(Debug, Clone)]
pub struct ConditionalUnet1D {
    step_fc1: Linear,
    step_fc2: Linear,
    step_dim: usize,
    down: Vec<Level<Conv1d>>,
    mid: [ResidualBlock; 2],
    up: Vec<Level<ConvTranspose1d>>,
    final_block: Conv1dBlock,
    final_conv: Conv1d,
}

impl ConditionalUnet1D {
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Self> {
        if cfg.down_dims.is_empty()
            || cfg.diffusion_step_embed_dim < 4
            || cfg.diffusion_step_embed_dim % 2 != 0
        {
            candle_core::bail!(
                "UNet config needs down_dims and an even diffusion_step_embed_dim >= 4: {cfg:?}"
            );
        }
        let dsed = cfg.diffusion_step_embed_dim;
        let step = vb.pp("diffusion_step_encoder");
        let mut dims = vec![cfg.input_dim];
        dims.extend(&cfg.down_dims);
        let in_out: Vec<(usize, usize)> = dims.windows(2).map(|w| (w[0], w[1])).collect();

        let down_vb = vb.pp("down_modules");
        let mut down = Vec::new();
        for (i, &(din, dout)) in in_out.iter().enumerate() {
            let vb = down_vb.pp(i);
            let is_last = i + 1 == in_out.len();
            down.push(Level {
                res: [
                    ResidualBlock::new(din, dout, cfg, vb.pp(0))?,
                    ResidualBlock::new(dout, dout, cfg, vb.pp(1))?,
                ],
                resample: if is_last {
                    None
                } else {
                    Some(Conv1d::new(dout, dout, 3, 1, 2, vb.pp(2).pp("conv"))?)
                },
            });
        }
        let mid_dim = *dims.last().unwrap_or(&cfg.input_dim);
        let mid_vb = vb.pp("mid_modules");
        let mid = [
            ResidualBlock::new(mid_dim, mid_dim, cfg, mid_vb.pp(0))?,
            ResidualBlock::new(mid_dim, mid_dim, cfg, mid_vb.pp(1))?,
        ];
        let up_vb = vb.pp("up_modules");
        let mut up = Vec::new();
        for (i, &(din, dout)) in in_out.iter().skip(1).rev().enumerate() {
            let vb = up_vb.pp(i);
            // As in the reference: `is_last = ind >= len(in_out) - 1`, never true here.
            let is_last = i + 1 >= in_out.len();
            up.push(Level {
                res: [
                    ResidualBlock::new(2 * dout, din, cfg, vb.pp(0))?,
                    ResidualBlock::new(din, din, cfg, vb.pp(1))?,
                ],
                resample: if is_last {
                    None
                } else {
                    Some(ConvTranspose1d::new(
                        din,
                        din,
                        4,
                        2,
                        1,
                        vb.pp(2).pp("conv"),
                    )?)
                },
            });
        }
        let start = cfg.down_dims[0];
        let fin = vb.pp("final_conv");
        Ok(Self {
            step_fc1: linear(dsed, 4 * dsed, step.pp(1))?,
            step_fc2: linear(4 * dsed, dsed, step.pp(3))?,
            step_dim: dsed,
            down,
            mid,
            up,
            final_block: Conv1dBlock::new(start, start, cfg.kernel_size, cfg.n_groups, fin.pp(0))?,
            final_conv: Conv1d::new(start, cfg.input_dim, 1, 0, 1, fin.pp(1))?,
        })
    }

    /// `sample` (B, T, input_dim), `timesteps` (B,) f32, `global_cond` (B, G) -> predicted noise
    /// (B, T, input_dim).
    pub fn forward(
        &self,
        sample: &Tensor,
        timesteps: &Tensor,
        global_cond: &Tensor,
    ) -> Result<Tensor> {
        let emb = self.step_fc2.forward(&mish(
            &self.step_fc1.forward(&self.step_embedding(timesteps)?)?,
        )?)?;
        let cond = Tensor::cat(&[&emb, global_cond], D::Minus1)?;
        let mut x = sample.transpose(1, 2)?.contiguous()?;
        let mut skips = Vec::with_capacity(self.down.len());
        for level in &self.down {
            x = level.res[0].forward(&x, &cond)?;
            x = level.res[1].forward(&x, &cond)?;
            skips.push(x.clone());
            if let Some(down) = &level.resample {
                x = down.forward(&x)?;
            }
        }
        for block in &self.mid {
            x = block.forward(&x, &cond)?;
        }
        for level in &self.up {
            let Some(skip) = skips.pop() else {
                candle_core::bail!("UNet has more up than down levels")
            };
            x = Tensor::cat(&[&x, &skip], 1)?;
            x = level.res[0].forward(&x, &cond)?;
            x = level.res[1].forward(&x, &cond)?;
            if let Some(up) = &level.resample {
                x = up.forward(&x)?;
            }
        }
        let x = self.final_conv.forward(&self.final_block.forward(&x)?)?;
        x.transpose(1, 2)
    }

    /// SinusoidalPosEmb: [sin(t·f), cos(t·f)] with f_i = exp(-i·ln(10000)/(half - 1)).
    fn step_embedding(&self, t: &Tensor) -> Result<Tensor> {
        let half = self.step_dim / 2;
        let step = (10000f64).ln() / (half - 1) as f64;
        let freqs: Vec<f32> = (0..half)
            .map(|i| (-(i as f64) * step).exp() as f32)
            .collect();
        let freqs = Tensor::from_vec(freqs, (1, half), t.device())?;
        let args = t.unsqueeze(1)?.broadcast_mul(&freqs)?;
        Tensor::cat(&[&args.sin()?, &args.cos()?], D::Minus1)
    }
}
