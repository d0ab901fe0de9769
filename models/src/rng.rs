//! Seeded Gaussian noise: candle's CPU generator cannot be seeded, and sampling and the seeded
//! initialisation must be reproducible.

use candle_core::{Device, Result, Shape, Tensor};
use rand::Rng;

/// One draw from N(0, 1) by the Box-Muller transform.
pub fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // 1 - u lies in (0, 1], so the logarithm is finite.
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// An f32 tensor of independent N(0, 1) draws.
pub fn randn<R: Rng + ?Sized, S: Into<Shape>>(
    rng: &mut R,
    shape: S,
    device: &Device,
) -> Result<Tensor> {
    let shape = shape.into();
    let data: Vec<f32> = (0..shape.elem_count())
        .map(|_| standard_normal(rng) as f32)
        .collect();
    Tensor::from_vec(data, shape, device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn draws_have_unit_variance_and_repeat_with_the_seed() {
        let mut a = ChaCha8Rng::seed_from_u64(7);
        let xs: Vec<f64> = (0..20_000).map(|_| standard_normal(&mut a)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
        let mut b = ChaCha8Rng::seed_from_u64(7);
        assert_eq!(standard_normal(&mut b), xs[0]);
    }
}
