//! Min-max normalisation to [-1, 1], stored with the weights as `min` and `max` buffers:
//! Diffusion Policy's LinearNormalizer in "limits" mode (a range under 1e-4 maps by a shift).

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

const RANGE_EPS: f64 = 1e-4;

#[derive(Debug, Clone)]
pub struct MinMax {
    scale: Tensor,
    offset: Tensor,
}

impl MinMax {
    /// Loads `min` and `max` of width `dim`; a seeded builder gives the identity map on [-1, 1].
    pub fn new(dim: usize, vb: VarBuilder) -> Result<Self> {
        let min = vb
            .get_with_hints(dim, "min", candle_nn::Init::Const(-1.0))?
            .detach();
        let max = vb
            .get_with_hints(dim, "max", candle_nn::Init::Const(1.0))?
            .detach();
        let range = (&max - &min)?;
        let tiny = range.lt(RANGE_EPS)?;
        let range = tiny.where_cond(&range.ones_like()?.affine(2.0, 0.0)?, &range)?;
        let scale = (range.recip()? * 2.0)?;
        let offset = ((&scale * &min)?.neg()? - 1.0)?;
        Ok(Self { scale, offset })
    }

    /// Raw values (..., dim) -> [-1, 1].
    pub fn normalize(&self, x: &Tensor) -> Result<Tensor> {
        x.broadcast_mul(&self.scale)?.broadcast_add(&self.offset)
    }

    /// [-1, 1] -> raw values.
    pub fn unnormalize(&self, x: &Tensor) -> Result<Tensor> {
        x.broadcast_sub(&self.offset)?.broadcast_div(&self.scale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use std::collections::HashMap;

    #[test]
    fn maps_limits_to_unit_range_and_round_trips() {
        let dev = Device::Cpu;
        let t = |v: &[f32]| Tensor::new(v, &dev).unwrap();
        let map = HashMap::from([
            ("min".to_string(), t(&[0.0, -2.0, 5.0])),
            ("max".to_string(), t(&[1.0, 2.0, 5.0])),
        ]);
        let n = MinMax::new(3, VarBuilder::from_tensors(map, DType::F32, &dev)).unwrap();
        let x = t(&[1.0, -2.0, 5.0]);
        let y = n.normalize(&x).unwrap().to_vec1::<f32>().unwrap();
        // The constant third dimension maps by a shift to -1, as in Diffusion Policy.
        assert_eq!(y, vec![1.0, -1.0, -1.0]);
        let back = n
            .unnormalize(&n.normalize(&x).unwrap())
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert_eq!(back, vec![1.0, -2.0, 5.0]);
    }
}
