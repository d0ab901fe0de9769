//! The object-flow losses of the paper: focal (Eq. 6), dice (Eq. 7), frame-by-frame L_ff (Eq. 9),
//! frame-combination L_fc over the OR of the h_f masks (Eqs. 10-11) and L_flow (Eq. 8).
//!
//! Masks are (..., h, w); the per-mask losses reduce the last two dimensions.
//!
//! ```
//! use candle_core::{Device, Tensor};
//! use flowrt_models::losses::{flow_loss, ALPHA};
//! let logits = Tensor::zeros((2, 16, 8, 8), candle_core::DType::F32, &Device::Cpu).unwrap();
//! let target = Tensor::ones((2, 16, 8, 8), candle_core::DType::F32, &Device::Cpu).unwrap();
//! let l = flow_loss(&logits, &target, ALPHA).unwrap();
//! assert!(l.total.to_scalar::<f32>().unwrap() > 0.0);
//! ```

use crate::activation::softplus;
use candle_core::{D, Result, Tensor};
use candle_nn::ops::sigmoid;

/// The paper's weight of L_ff in L_flow.
pub const ALPHA: f64 = 5.0;
/// Dice smoothing (Eq. 7).
pub const DICE_EPS: f64 = 1e-6;
/// Floor of the OR's probability inside its logarithm, so a saturated prediction keeps finite
/// values and gradients.
const LOG_FLOOR: f64 = 1e-30;

/// Eq. 6: `1/(4hw) · Σ_ij (p + y - p∘y)² · BCE(p, y)`, BCE taken on the logits.
pub fn focal(logits: &Tensor, target: &Tensor) -> Result<Tensor> {
    let bce = (softplus(logits)? - (logits * target)?)?;
    focal_weighted(&sigmoid(logits)?, target, &bce)
}

/// Eq. 7: `-(2 Σ p∘y + eps) / (Σ p + Σ y + eps)`, in [-1, 0).
pub fn dice(prob: &Tensor, target: &Tensor) -> Result<Tensor> {
    let inter = sum_hw(&(prob * target)?)?;
    let denom = ((sum_hw(prob)? + sum_hw(target)?)? + DICE_EPS)?;
    ((inter * 2.0)? + DICE_EPS)?.div(&denom)?.neg()
}

/// The terms of Eq. 8, each averaged over the batch.
#[derive(Debug, Clone)]
pub struct FlowLoss {
    /// `alpha · frame + combined`.
    pub total: Tensor,
    /// L_ff, Eq. 9.
    pub frame: Tensor,
    /// L_fc, Eq. 11.
    pub combined: Tensor,
}

/// L_flow for logits and binary targets of shape (B, h_f, h, w).
pub fn flow_loss(logits: &Tensor, target: &Tensor, alpha: f64) -> Result<FlowLoss> {
    let (_, k, _, _) = logits.dims4()?;
    let prob = sigmoid(logits)?;
    let per_frame = (dice(&prob, target)? + focal(logits, target)?)?;
    let frame = ((per_frame.sum(1)? + k as f64)?).mean_all()?;

    // OR of the targets; differentiable OR of the predictions: 1 - Π_k (1 - p_k), with
    // log(1 - ĉ) = -Σ_k softplus(x_k) kept in log space.
    let c = target.max(1)?;
    let s = softplus(logits)?.sum(1)?;
    let c_hat = neg_expm1_neg(&s)?;
    let log_c_hat = c_hat.maximum(LOG_FLOOR)?.log()?;
    let bce = ((&c * log_c_hat)? - ((1.0 - &c)? * &s)?)?.neg()?;
    let combined = ((dice(&c_hat, &c)? + focal_weighted(&c_hat, &c, &bce)?)? + 1.0)?.mean_all()?;
    let total = ((&frame * alpha)? + &combined)?;
    Ok(FlowLoss {
        total,
        frame,
        combined,
    })
}

/// `(p + y - p∘y)² · bce`, summed over (h, w) and divided by 4hw.
fn focal_weighted(prob: &Tensor, target: &Tensor, bce: &Tensor) -> Result<Tensor> {
    let (h, w) = (prob.dim(D::Minus2)?, prob.dim(D::Minus1)?);
    let weight = ((prob + target)? - (prob * target)?)?.sqr()?;
    sum_hw(&(weight * bce)?)? / (4 * h * w) as f64
}

/// `1 - exp(-s)` for s >= 0, by its series near 0 where the subtraction would cancel.
fn neg_expm1_neg(s: &Tensor) -> Result<Tensor> {
    let series = (s * (1.0 - ((s / 2.0)? * (1.0 - (s / 3.0)?)?)?)?)?;
    let direct = (1.0 - s.neg()?.exp()?)?;
    s.lt(0.01)?.where_cond(&series, &direct)
}

fn sum_hw(x: &Tensor) -> Result<Tensor> {
    x.sum(D::Minus1)?.sum(D::Minus1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn scalar(t: &Tensor) -> f64 {
        t.to_dtype(candle_core::DType::F64)
            .unwrap()
            .to_scalar::<f64>()
            .unwrap()
    }

    #[test]
    fn hand_built_masks_give_hand_computed_values() {
        let dev = Device::Cpu;
        // One 1x2 mask: logits 0 (p = 0.5) on both pixels, target [1, 0].
        let logits = Tensor::new(&[[[0f32, 0.0]]], &dev).unwrap();
        let target = Tensor::new(&[[[1f32, 0.0]]], &dev).unwrap();
        // focal: weights (0.5 + 1 - 0.5)² = 1 and 0.25, BCE ln 2 each, over 4·1·2 = 8.
        let expect_focal = (1.0 + 0.25) * std::f64::consts::LN_2 / 8.0;
        assert!(
            (scalar(&focal(&logits, &target).unwrap().squeeze(0).unwrap()) - expect_focal).abs()
                < 1e-6
        );
        // dice: -(2·0.5 + eps)/(1 + 1 + eps).
        let p = sigmoid(&logits).unwrap();
        let expect_dice = -(1.0 + 1e-6) / (2.0 + 1e-6);
        assert!(
            (scalar(&dice(&p, &target).unwrap().squeeze(0).unwrap()) - expect_dice).abs() < 1e-7
        );
        // A perfect, confident prediction: dice -> -1, focal -> ~0, L_flow -> 0.
        let target = Tensor::new(&[[[[1f32, 0.0]], [[0.0, 0.0]]]], &dev).unwrap();
        let logits = ((&target * 2.0).unwrap() - 1.0)
            .unwrap()
            .affine(30.0, 0.0)
            .unwrap();
        let l = flow_loss(&logits, &target, ALPHA).unwrap();
        // The empty second frame has dice -(eps)/(eps) = -1 too.
        assert!(scalar(&l.frame).abs() < 1e-4, "{}", scalar(&l.frame));
        assert!(scalar(&l.combined).abs() < 1e-4);
    }

    #[test]
    fn the_or_of_saturated_predictions_has_finite_gradients() {
        let dev = Device::Cpu;
        let logits = Var::new(&[[[[-200f32, 40.0]], [[-30.0, 0.0]]]], &dev).unwrap();
        let target = Tensor::new(&[[[[1f32, 1.0]], [[0.0, 0.0]]]], &dev).unwrap();
        let l = flow_loss(logits.as_tensor(), &target, ALPHA).unwrap();
        assert!(scalar(&l.total).is_finite());
        let g = l.total.backward().unwrap();
        let g = g
            .get(logits.as_tensor())
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert!(g.iter().all(|v| v.is_finite()), "{g:?}");
        assert!(
            g[0] < 0.0,
            "a missed object pixel must pull its logit up: {g:?}"
        );
    }
}
