//! Evaluation metrics: per-timestep IoU of predicted and true flow (the paper's Fig. 10), Dice and
//! focal reports (Table II).

use crate::losses::{dice, focal};
use candle_core::{DType, Result, Tensor};
use candle_nn::ops::sigmoid;

/// IoU of the thresholded predicted mask (logit > 0, p > 0.5) and the target at each of the h_f
/// future steps, averaged over the batch: (B, h_f, h, w) -> h_f values. Two empty masks count 1.
pub fn iou_per_timestep(logits: &Tensor, target: &Tensor) -> Result<Vec<f64>> {
    let pred = logits.gt(0.0)?.to_dtype(DType::F64)?;
    let target = target.gt(0.5)?.to_dtype(DType::F64)?;
    let inter = (&pred * &target)?.sum((2, 3))?;
    let union = ((&pred + &target)?.sum((2, 3))? - &inter)?;
    let (inter, union) = (inter.to_vec2::<f64>()?, union.to_vec2::<f64>()?);
    let (b, k) = (inter.len(), inter.first().map_or(0, Vec::len));
    Ok((0..k)
        .map(|j| {
            let sum: f64 = (0..b)
                .map(|i| {
                    if union[i][j] == 0.0 {
                        1.0
                    } else {
                        inter[i][j] / union[i][j]
                    }
                })
                .sum();
            sum / b as f64
        })
        .collect())
}

/// Table II's numbers for a batch of predicted flows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowReport {
    /// Mean dice coefficient `(2 Σ p∘y + eps)/(Σ p + Σ y + eps)` over frames, in (0, 1].
    pub dice: f64,
    /// Mean focal loss (Eq. 6) over frames.
    pub focal: f64,
}

pub fn flow_report(logits: &Tensor, target: &Tensor) -> Result<FlowReport> {
    let mean =
        |t: Tensor| -> Result<f64> { t.to_dtype(DType::F64)?.mean_all()?.to_scalar::<f64>() };
    Ok(FlowReport {
        dice: -mean(dice(&sigmoid(logits)?, target)?)?,
        focal: mean(focal(logits, target)?)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn iou_counts_overlap_per_step() {
        let dev = Device::Cpu;
        // Step 0: pred {0,1}, target {1} -> 1/2. Step 1: both empty -> 1.
        let logits = Tensor::new(&[[[[5f32, 5.0, -5.0]], [[-5.0, -5.0, -5.0]]]], &dev).unwrap();
        let target = Tensor::new(&[[[[0f32, 1.0, 0.0]], [[0.0, 0.0, 0.0]]]], &dev).unwrap();
        assert_eq!(iou_per_timestep(&logits, &target).unwrap(), vec![0.5, 1.0]);
    }

    #[test]
    fn report_of_a_confident_perfect_prediction() {
        let dev = Device::Cpu;
        let target = Tensor::new(&[[[[1f32, 0.0]]]], &dev).unwrap();
        let logits = ((&target * 60.0).unwrap() - 30.0).unwrap();
        let r = flow_report(&logits, &target).unwrap();
        assert!((r.dice - 1.0).abs() < 1e-6 && r.focal < 1e-9, "{r:?}");
    }
}
