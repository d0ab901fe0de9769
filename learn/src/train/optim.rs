//! What both trainings step with: AdamW (candle-nn) under a linear warm-up then cosine decay of
//! the learning rate, and an exponential moving average of the weights (Diffusion Policy's
//! `EMAModel`: decay `1 - (1 + step)^-0.75`, capped at 0.9999), which is what gets saved.

use std::collections::HashMap;

use candle_core::{Result, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};

/// Learning rate at `step` of `total`: linear from 0 over `warmup` steps, then a cosine to 0.
pub fn learning_rate(base: f64, step: usize, warmup: usize, total: usize) -> f64 {
    if step < warmup {
        return base * (step + 1) as f64 / warmup as f64;
    }
    let span = total.saturating_sub(warmup).max(1) as f64;
    let progress = ((step - warmup) as f64 / span).min(1.0);
    base * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
}

/// AdamW over named variables with the schedule of [`learning_rate`].
pub struct Trainer {
    opt: AdamW,
    base_lr: f64,
    warmup: usize,
    total: usize,
    step: usize,
}

impl Trainer {
    pub fn new(vars: Vec<Var>, lr: f64, weight_decay: f64, total: usize) -> Result<Self> {
        let params = ParamsAdamW {
            lr: 0.0,
            weight_decay,
            ..ParamsAdamW::default()
        };
        Ok(Self {
            opt: AdamW::new(vars, params)?,
            base_lr: lr,
            // Diffusion Policy warms up over 500 of its many steps; short runs over a tenth.
            warmup: (total / 10).clamp(1, 500),
            total,
            step: 0,
        })
    }

    /// Back-propagates `loss` and takes one step; returns the learning rate it used.
    pub fn step(&mut self, loss: &Tensor) -> Result<f64> {
        let lr = learning_rate(self.base_lr, self.step, self.warmup, self.total);
        self.opt.set_learning_rate(lr);
        self.opt.backward_step(loss)?;
        self.step += 1;
        Ok(lr)
    }
}

/// The moving average of some variables' values.
pub struct Ema {
    shadow: Vec<(String, Var, Tensor)>,
    updates: usize,
}

impl Ema {
    const POWER: f64 = 0.75;
    const MAX_DECAY: f64 = 0.9999;

    pub fn new(vars: &[(String, Var)]) -> Result<Self> {
        let shadow = vars
            .iter()
            .map(|(n, v)| Ok((n.clone(), v.clone(), v.as_tensor().detach().copy()?)))
            .collect::<Result<_>>()?;
        Ok(Self { shadow, updates: 0 })
    }

    /// Folds the variables' current values in.
    pub fn update(&mut self) -> Result<()> {
        let decay =
            (1.0 - (1.0 + self.updates as f64).powf(-Self::POWER)).clamp(0.0, Self::MAX_DECAY);
        for (_, var, avg) in &mut self.shadow {
            // Detached: a tracked op would chain every step's copy of the weights into memory.
            *avg = ((&*avg * decay)? + (var.as_tensor().detach() * (1.0 - decay))?)?.detach();
        }
        self.updates += 1;
        Ok(())
    }

    /// The averaged values by name.
    pub fn tensors(&self) -> HashMap<String, Tensor> {
        self.shadow
            .iter()
            .map(|(n, _, avg)| (n.clone(), avg.clone()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn the_rate_warms_up_linearly_then_decays_to_zero() {
        assert!((learning_rate(1.0, 0, 10, 100) - 0.1).abs() < 1e-12);
        assert!((learning_rate(1.0, 9, 10, 100) - 1.0).abs() < 1e-12);
        assert!((learning_rate(1.0, 10, 10, 100) - 1.0).abs() < 1e-12);
        assert!((learning_rate(1.0, 55, 10, 100) - 0.5).abs() < 1e-12);
        assert!(learning_rate(1.0, 100, 10, 100).abs() < 1e-12);
    }

    #[test]
    fn the_average_starts_at_the_latest_value_and_then_lags() {
        let var = Var::new(&[0f32], &Device::Cpu).unwrap();
        let mut ema = Ema::new(&[("w".into(), var.clone())]).unwrap();
        var.set(&Tensor::new(&[4f32], &Device::Cpu).unwrap())
            .unwrap();
        // First update: decay 0, the average is the value.
        ema.update().unwrap();
        let avg = |e: &Ema| e.tensors()["w"].to_vec1::<f32>().unwrap()[0];
        assert_eq!(avg(&ema), 4.0);
        var.set(&Tensor::new(&[8f32], &Device::Cpu).unwrap())
            .unwrap();
        ema.update().unwrap();
        // decay 1 - 2^-0.75 = 0.405: between the old and the new value.
        let a = avg(&ema);
        assert!(
            a > 4.0 && a < 8.0 && (a - (4.0 * 0.4054 + 8.0 * 0.5946)).abs() < 1e-2,
            "{a}"
        );
    }
}
