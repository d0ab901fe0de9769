//! Numerically stable softplus and Mish: candle's `mish` takes `log(1 + exp(x))`, whose gradient
//! is NaN once `exp` overflows, and whose value is 0 in f32 below x ≈ -17.

use candle_core::{Result, Tensor};

/// Below this, softplus(x) = exp(x) to f32 precision, and `1 + exp(x)` would round to 1.
const SMALL: f64 = -15.0;

/// `log(1 + exp(x))`: `exp(x)` for very negative x, else `max(x, 0) + log(1 + exp(-|x|))`.
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    let general = (x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
    let tail = x.minimum(SMALL)?.exp()?;
    x.lt(SMALL)?.where_cond(&tail, &general)
}

/// `x · tanh(softplus(x))`, PyTorch's `nn.Mish`.
pub fn mish(x: &Tensor) -> Result<Tensor> {
    x * softplus(x)?.tanh()?
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn softplus_is_accurate_with_finite_gradients_for_extreme_inputs() {
        let x = Var::new(&[-200f32, -20.0, -1.0, 0.0, 1.0, 200.0], &Device::Cpu).unwrap();
        let y = softplus(x.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        let expect = [
            0.0,
            2.061_153_6e-9,
            0.313_261_7,
            std::f32::consts::LN_2,
            1.313_261_7,
            200.0,
        ];
        for (a, b) in y.iter().zip(expect) {
            assert!(
                (a - b).abs() <= 1e-6 * b.abs().max(1.0) && (b == 0.0 || *a > 0.0),
                "{a} vs {b}"
            );
        }
        let g = mish(x.as_tensor())
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let g = g.get(x.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        assert!(g.iter().all(|v| v.is_finite()), "{g:?}");
        assert!((g[5] - 1.0).abs() < 1e-5);
    }
}
