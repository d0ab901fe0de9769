//! The pre-norm ViT block with LayerScale of DINOv2 (timm/DINOv2 names `norm1`, `attn`, `ls1.gamma`,
//! `norm2`, `mlp.fc1`, `mlp.fc2`, `ls2.gamma`), shared by the image encoder and the flow predictor.

use crate::attention::Attention;
use crate::layer_norm::LayerNorm;
use candle_core::{Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder, linear};

#[derive(Debug, Clone)]
pub struct Block {
    norm1: LayerNorm,
    attn: Attention,
    ls1: Tensor,
    norm2: LayerNorm,
    fc1: Linear,
    fc2: Linear,
    ls2: Tensor,
}

impl Block {
    /// `mlp_ratio` sets the hidden width of the MLP (4 in ViT-S/14); `eps` is the LayerNorm epsilon.
    pub fn new(
        dim: usize,
        heads: usize,
        mlp_ratio: usize,
        eps: f64,
        vb: VarBuilder,
    ) -> Result<Self> {
        let gamma = candle_nn::Init::Const(1.0);
        Ok(Self {
            norm1: LayerNorm::new(dim, eps, vb.pp("norm1"))?,
            attn: Attention::new(dim, heads, vb.pp("attn"))?,
            ls1: vb.pp("ls1").get_with_hints(dim, "gamma", gamma)?,
            norm2: LayerNorm::new(dim, eps, vb.pp("norm2"))?,
            fc1: linear(dim, mlp_ratio * dim, vb.pp("mlp").pp("fc1"))?,
            fc2: linear(mlp_ratio * dim, dim, vb.pp("mlp").pp("fc2"))?,
            ls2: vb.pp("ls2").get_with_hints(dim, "gamma", gamma)?,
        })
    }
}

impl Module for Block {
    /// `x`: (B, N, C) -> (B, N, C).
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let a = self.attn.forward(&self.norm1.forward(x)?)?;
        let x = (x + a.broadcast_mul(&self.ls1)?)?;
        let h = self.fc1.forward(&self.norm2.forward(&x)?)?.gelu_erf()?;
        let m = self.fc2.forward(&h)?;
        x + m.broadcast_mul(&self.ls2)?
    }
}
