//! Numerically stable softplus and Mish: candle's `mish` takes `log(1 + exp(x))`, whose gradient
//! is NaN once `exp` overflows and which loses all precision in f32 for x below about -5.

use candle_core::{Result, Tensor};

/// `log(1 + exp(x))` as `max(x, 0) + log1p(exp(-|x|))`, accurate to f32 precision everywhere.
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    x.relu()? + log1p(&x.abs()?.neg()?.exp()?)?
}

/// `log(1 + u)` for u >= 0 by Goldberg's correction `log(w)·u/(w - 1)`, `w = 1 + u` rounded
/// (candle has no log1p); `u` itself where `w` rounds to 1.
fn log1p(u: &Tensor) -> Result<Tensor> {
    let w = (u + 1.0)?;
    let d = (&w - 1.0)?;
    let exact = d.eq(0.0)?;
    // Keep the unused branch finite so its gradient is not NaN.
    let d_safe = exact.where_cond(&d.ones_like()?, &d)?;
    let corrected = (w.log()? * u)?.div(&d_safe)?;
    exact.where_cond(u, &corrected)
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
        let x = Var::new(&[-200f32, -20.0, -8.0, -1.0, 0.0, 1.0, 200.0], &Device::Cpu).unwrap();
        let y = softplus(x.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        let expect = [
            0.0,
            2.061_153_6e-9,
            3.354_063_7e-4,
            0.313_261_69,
            std::f64::consts::LN_2,
            1.313_261_69,
            200.0,
        ];
        for (a, b) in y.iter().zip(expect) {
            // Relative accuracy, also for the small values that log(1 + exp(x)) rounds badly.
            assert!((*a as f64 - b).abs() <= 1e-6 * b, "{a} vs {b}");
        }
        let g = mish(x.as_tensor())
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let g = g.get(x.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        assert!(g.iter().all(|v| v.is_finite()), "{g:?}");
        assert!((g[6] - 1.0).abs() < 1e-5);
    }
}
