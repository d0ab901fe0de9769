//! The object-flow predictor π_f: a transformer over the patch tokens of the last h_o agent-view
//! frames plus one instruction token, predicting logits of the next h_f object masks.
//!
//! Each frame is cut into patches (`patch_embed.proj`), tokens get a spatial (`pos_embed`) and a
//! temporal (`time_embed`) embedding, the projected instruction (`instr_proj`) is one more token,
//! ViT blocks (`blocks.N`, DINOv2's layout) mix them, and a linear head (`head`) turns each token
//! of the newest frame into the h_f × (mask pixels per patch) logits of its patch.
//!
//! ```
//! use candle_core::{DType, Device, Tensor};
//! use flowrt_models::flow_predictor::{Config, FlowPredictor};
//! let (cfg, dev) = (Config::tiny(), Device::Cpu);
//! let p = FlowPredictor::new(&cfg, flowrt_models::weights::seeded(0, DType::F32, &dev)).unwrap();
//! let (h, w) = cfg.image_size;
//! let frames = Tensor::zeros((1, cfg.h_o, 3, h, w), DType::F32, &dev).unwrap();
//! let instr = Tensor::zeros((1, cfg.instr_dim), DType::F32, &dev).unwrap();
//! let logits = p.predict(&frames, &instr).unwrap();
//! assert_eq!(logits.dims(), &[1, cfg.h_f, cfg.mask_size.0, cfg.mask_size.1]);
//! ```

use crate::layer_norm::LayerNorm;
use crate::vit_block::Block;
use candle_core::{Module, Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, Linear, VarBuilder, conv2d, linear};

#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Input frame (height, width), multiples of `patch_size`.
    pub image_size: (usize, usize),
    pub patch_size: usize,
    pub dim: usize,
    pub depth: usize,
    pub heads: usize,
    pub mlp_ratio: usize,
    /// Observed frames (h_o).
    pub h_o: usize,
    /// Predicted future masks (h_f).
    pub h_f: usize,
    /// Output mask (height, width), a whole multiple of the patch grid.
    pub mask_size: (usize, usize),
    /// Width of the instruction embedding (BERT's hidden size).
    pub instr_dim: usize,
}

impl Config {
    /// Fast on two CPU cores: 96x96 frames, 8-pixel patches, 2 blocks of width 64, 48x48 masks.
    pub fn tiny() -> Self {
        Self {
            image_size: (96, 96),
            patch_size: 8,
            dim: 64,
            depth: 2,
            heads: 2,
            mlp_ratio: 2,
            h_o: 3,
            h_f: 16,
            mask_size: (48, 48),
            instr_dim: 32,
        }
    }

    /// A GPU-sized predictor: 224x224 frames, ViT-S/14 width and depth, 64x64 masks, BERT-base text.
    pub fn paper() -> Self {
        Self {
            image_size: (224, 224),
            patch_size: 14,
            dim: 384,
            depth: 12,
            heads: 6,
            mlp_ratio: 4,
            h_o: 3,
            h_f: 16,
            mask_size: (64, 64),
            instr_dim: 768,
        }
    }

    fn grid(&self) -> (usize, usize) {
        (
            self.image_size.0 / self.patch_size,
            self.image_size.1 / self.patch_size,
        )
    }

    fn check(&self) -> Result<()> {
        let (gh, gw) = self.grid();
        let (mh, mw) = self.mask_size;
        let ok = self.patch_size > 0
            && gh * self.patch_size == self.image_size.0
            && gw * self.patch_size == self.image_size.1
            && gh > 0
            && gw > 0
            && mh % gh == 0
            && mw % gw == 0
            && mh >= gh
            && mw >= gw;
        if !ok {
            candle_core::bail!(
                "flow predictor config: image {:?} must be a multiple of patch {} and mask {:?} of the patch grid ({gh}, {gw})",
                self.image_size,
                self.patch_size,
                self.mask_size
            );
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
pub struct FlowPredictor {
    patch_embed: Conv2d,
    pos_embed: Tensor,
    time_embed: Tensor,
    instr_proj: Linear,
    blocks: Vec<Block>,
    norm: LayerNorm,
    head: Linear,
    cfg: Config,
}

impl FlowPredictor {
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Self> {
        cfg.check()?;
        let (gh, gw) = cfg.grid();
        let (mh, mw) = cfg.mask_size;
        let conv = Conv2dConfig {
            stride: cfg.patch_size,
            ..Default::default()
        };
        let init = candle_nn::Init::Randn {
            mean: 0.0,
            stdev: 0.02,
        };
        Ok(Self {
            patch_embed: conv2d(
                3,
                cfg.dim,
                cfg.patch_size,
                conv,
                vb.pp("patch_embed").pp("proj"),
            )?,
            pos_embed: vb.get_with_hints((1, gh * gw, cfg.dim), "pos_embed", init)?,
            time_embed: vb.get_with_hints((1, cfg.h_o, 1, cfg.dim), "time_embed", init)?,
            instr_proj: linear(cfg.instr_dim, cfg.dim, vb.pp("instr_proj"))?,
            blocks: (0..cfg.depth)
                .map(|i| {
                    Block::new(
                        cfg.dim,
                        cfg.heads,
                        cfg.mlp_ratio,
                        1e-6,
                        vb.pp("blocks").pp(i),
                    )
                })
                .collect::<Result<_>>()?,
            norm: LayerNorm::new(cfg.dim, 1e-6, vb.pp("norm"))?,
            head: linear(cfg.dim, cfg.h_f * (mh / gh) * (mw / gw), vb.pp("head"))?,
            cfg: cfg.clone(),
        })
    }

    /// Normalised frames (B, h_o, 3, H, W), oldest first, and instruction embeddings
    /// (B, instr_dim) -> mask logits (B, h_f, mask_h, mask_w).
    pub fn predict(&self, frames: &Tensor, instr: &Tensor) -> Result<Tensor> {
        let (b, h_o, c, h, w) = frames.dims5()?;
        if h_o != self.cfg.h_o || (h, w) != self.cfg.image_size {
            candle_core::bail!(
                "flow predictor expects {} frames of {:?}, got {h_o} of ({h}, {w})",
                self.cfg.h_o,
                self.cfg.image_size
            );
        }
        let (gh, gw) = self.cfg.grid();
        let (n, dim) = (gh * gw, self.cfg.dim);
        let patches = self
            .patch_embed
            .forward(&frames.reshape((b * h_o, c, h, w))?)?;
        let tokens = patches
            .flatten_from(2)?
            .transpose(1, 2)?
            .reshape((b, h_o, n, dim))?
            .broadcast_add(&self.pos_embed.unsqueeze(0)?)?
            .broadcast_add(&self.time_embed)?
            .reshape((b, h_o * n, dim))?;
        let instr = self.instr_proj.forward(instr)?.unsqueeze(1)?;
        let mut x = Tensor::cat(&[&instr, &tokens], 1)?;
        for block in &self.blocks {
            x = block.forward(&x)?;
        }
        let newest = self.norm.forward(&x.narrow(1, 1 + (h_o - 1) * n, n)?)?;
        let (mh, mw) = self.cfg.mask_size;
        let (ph, pw) = (mh / gh, mw / gw);
        self.head
            .forward(&newest)?
            .reshape((b, gh, gw, self.cfg.h_f, ph, pw))?
            .permute((0, 3, 1, 4, 2, 5))?
            .reshape((b, self.cfg.h_f, mh, mw))
    }
}
