//! DINOv2 image encoder (ViT with registers-free layout, official names), returning the CLS feature.
//!
//! Differs from candle-transformers' dinov2 where DINOv2 itself does: LayerNorm eps 1e-6 and a
//! bicubic interpolation of the position embedding (`interpolate_pos_encoding`, with its +0.1
//! offset in the scale factor) to the input's patch grid.
//!
//! ```
//! use candle_core::{DType, Device, Tensor};
//! use flowrt_models::dinov2::{Config, DinoV2};
//! let cfg = Config::tiny();
//! let vb = flowrt_models::weights::seeded(1, DType::F32, &Device::Cpu);
//! let vit = DinoV2::new(&cfg, vb).unwrap();
//! let img = Tensor::zeros((2, 3, 56, 56), DType::F32, &Device::Cpu).unwrap();
//! assert_eq!(vit.forward(&img).unwrap().dims(), &[2, cfg.dim]);
//! ```

use crate::layer_norm::LayerNorm;
use crate::vit_block::Block;
use candle_core::{Device, Module, Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, VarBuilder, conv2d};

/// DINOv2's offset added to the target grid in the interpolation's scale factor.
const INTERPOLATE_OFFSET: f64 = 0.1;
/// Cubic convolution coefficient of PyTorch's bicubic mode.
const CUBIC_A: f64 = -0.75;

#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Side of the square image the position embedding was trained at (518 for the hub models).
    pub img_size: usize,
    pub patch_size: usize,
    pub dim: usize,
    pub depth: usize,
    pub heads: usize,
    pub mlp_ratio: usize,
    pub layer_norm_eps: f64,
}

impl Config {
    /// ViT-S/14 as released (dinov2_vits14): 384 wide, 12 blocks, 6 heads.
    pub fn vit_s14() -> Self {
        Self {
            img_size: 518,
            patch_size: 14,
            dim: 384,
            depth: 12,
            heads: 6,
            mlp_ratio: 4,
            layer_norm_eps: 1e-6,
        }
    }

    /// A small stand-in for tests and the CPU demo.
    pub fn tiny() -> Self {
        Self {
            img_size: 56,
            patch_size: 14,
            dim: 64,
            depth: 2,
            heads: 2,
            mlp_ratio: 2,
            layer_norm_eps: 1e-6,
        }
    }

    fn grid(&self) -> usize {
        self.img_size / self.patch_size
    }
}

#[derive(Debug, Clone)]
pub struct DinoV2 {
    patch_embed: Conv2d,
    cls_token: Tensor,
    pos_embed: Tensor,
    blocks: Vec<Block>,
    norm: LayerNorm,
    patch_size: usize,
}

impl DinoV2 {
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Self> {
        if cfg.patch_size == 0 || cfg.img_size % cfg.patch_size != 0 {
            candle_core::bail!(
                "DINOv2 img_size {} is not a multiple of patch_size {}: fix the config",
                cfg.img_size,
                cfg.patch_size
            );
        }
        let conv = Conv2dConfig {
            stride: cfg.patch_size,
            ..Default::default()
        };
        let patch_embed = conv2d(
            3,
            cfg.dim,
            cfg.patch_size,
            conv,
            vb.pp("patch_embed").pp("proj"),
        )?;
        let init = candle_nn::Init::Randn {
            mean: 0.0,
            stdev: 0.02,
        };
        let cls_token = vb.get_with_hints((1, 1, cfg.dim), "cls_token", init)?;
        let n = cfg.grid() * cfg.grid() + 1;
        let pos_embed = vb.get_with_hints((1, n, cfg.dim), "pos_embed", init)?;
        let blocks = (0..cfg.depth)
            .map(|i| {
                Block::new(
                    cfg.dim,
                    cfg.heads,
                    cfg.mlp_ratio,
                    cfg.layer_norm_eps,
                    vb.pp("blocks").pp(i),
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let norm = LayerNorm::new(cfg.dim, cfg.layer_norm_eps, vb.pp("norm"))?;
        Ok(Self {
            patch_embed,
            cls_token,
            pos_embed,
            blocks,
            norm,
            patch_size: cfg.patch_size,
        })
    }

    /// Normalised images (B, 3, H, W), H and W multiples of the patch size -> CLS features (B, dim).
    pub fn forward(&self, images: &Tensor) -> Result<Tensor> {
        let (_, _, h, w) = images.dims4()?;
        if h % self.patch_size != 0 || w % self.patch_size != 0 {
            candle_core::bail!(
                "DINOv2 input {h}x{w} is not a multiple of the patch size {}",
                self.patch_size
            );
        }
        let mut x = self.tokens(images)?;
        for block in &self.blocks {
            x = block.forward(&x)?;
        }
        self.norm.forward(&x)?.narrow(1, 0, 1)?.squeeze(1)
    }

    /// Patch tokens with the CLS token prepended and position embeddings added: (B, 1 + N, dim).
    fn tokens(&self, images: &Tensor) -> Result<Tensor> {
        let (b, _, h, w) = images.dims4()?;
        let x = self
            .patch_embed
            .forward(images)?
            .flatten_from(2)?
            .transpose(1, 2)?;
        let dim = x.dim(2)?;
        let cls = self.cls_token.broadcast_as((b, 1, dim))?;
        let x = Tensor::cat(&[&cls, &x], 1)?;
        x.broadcast_add(&self.pos_embed_for(h / self.patch_size, w / self.patch_size)?)
    }

    /// DINOv2's `interpolate_pos_encoding` for a (gh, gw) patch grid.
    fn pos_embed_for(&self, gh: usize, gw: usize) -> Result<Tensor> {
        let (_, n, dim) = self.pos_embed.dims3()?;
        let m = ((n - 1) as f64).sqrt().round() as usize;
        if m * m != n - 1 {
            candle_core::bail!(
                "DINOv2 pos_embed has {} patch positions, not a square grid",
                n - 1
            );
        }
        if gh == m && gw == m {
            return Ok(self.pos_embed.clone());
        }
        let dev = self.pos_embed.device();
        let cls = self.pos_embed.narrow(1, 0, 1)?;
        let grid = self.pos_embed.narrow(1, 1, n - 1)?.reshape((m, m * dim))?;
        let wy = bicubic_matrix(m, gh, (gh as f64 + INTERPOLATE_OFFSET) / m as f64, dev)?;
        let wx = bicubic_matrix(m, gw, (gw as f64 + INTERPOLATE_OFFSET) / m as f64, dev)?;
        // Rows, then columns: (gh, m, dim) -> (m, gh, dim) -> (gw, gh, dim) -> (gh, gw, dim).
        let rows = wy
            .matmul(&grid)?
            .reshape((gh, m, dim))?
            .transpose(0, 1)?
            .reshape((m, gh * dim))?;
        let both = wx.matmul(&rows)?.reshape((gw, gh, dim))?.transpose(0, 1)?;
        let patches = both.reshape((1, gh * gw, dim))?;
        Tensor::cat(&[&cls, &patches], 1)
    }
}

/// The (out, inp) matrix of PyTorch's 1-D bicubic resampling (`align_corners=False`, no antialias,
/// border samples clamped) for a given scale factor: `src = (dst + 0.5) / scale - 0.5`.
fn bicubic_matrix(inp: usize, out: usize, scale: f64, dev: &Device) -> Result<Tensor> {
    let cubic = |t: f64| -> [f64; 4] {
        let near = |x: f64| ((CUBIC_A + 2.0) * x - (CUBIC_A + 3.0)) * x * x + 1.0;
        let far = |x: f64| ((CUBIC_A * x - 5.0 * CUBIC_A) * x + 8.0 * CUBIC_A) * x - 4.0 * CUBIC_A;
        [far(t + 1.0), near(t), near(1.0 - t), far(2.0 - t)]
    };
    let mut m = vec![0f32; out * inp];
    for o in 0..out {
        let src = (o as f64 + 0.5) / scale - 0.5;
        let base = src.floor();
        let coeffs = cubic(src - base);
        for (k, c) in coeffs.iter().enumerate() {
            let i = (base as i64 - 1 + k as i64).clamp(0, inp as i64 - 1) as usize;
            m[o * inp + i] += *c as f32;
        }
    }
    Tensor::from_vec(m, (out, inp), dev)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bicubic_rows_sum_to_one_and_identity_scale_is_identity() {
        let m = bicubic_matrix(5, 5, 1.0, &Device::Cpu)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        for (o, row) in m.iter().enumerate() {
            for (i, v) in row.iter().enumerate() {
                assert!((v - if i == o { 1.0 } else { 0.0 }).abs() < 1e-6);
            }
        }
        let m = bicubic_matrix(37, 16, 16.1 / 37.0, &Device::Cpu)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        for row in m {
            assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
    }
}
