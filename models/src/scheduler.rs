//! DDPM training noise and DDPM/DDIM sampling with diffusers' semantics, coefficients in f64.
//!
//! Written here because candle 0.11's `squaredcos_cap_v2` betas use integer division and its DDIM
//! has neither `clip_sample` nor `set_alpha_to_one`. Timesteps are spaced as diffusers' "leading"
//! spacing with `steps_offset = 0`: `arange(n)·(T / n)`, reversed.
//!
//! ```
//! use flowrt_models::scheduler::{Config, Scheduler};
//! let s = Scheduler::new(&Config::ddim(10)).unwrap();
//! assert_eq!(s.timesteps(), &[90, 80, 70, 60, 50, 40, 30, 20, 10, 0]);
//! assert!((s.betas()[0] - 6.3128e-4).abs() < 1e-7);
//! ```

use crate::rng::randn;
use candle_core::{Result, Tensor};
use rand::Rng;

/// The reverse process. The alpha_bar before step 0 is 1 for DDPM and for DDIM with `set_alpha_to_one`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sampler {
    /// Ancestral DDPM with the "fixed_small" variance.
    Ddpm,
    /// DDIM; `eta = 0` is deterministic. `set_alpha_to_one` makes the last step's previous
    /// alpha_bar 1 rather than alpha_bar_0.
    Ddim { eta: f64, set_alpha_to_one: bool },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    pub num_train_timesteps: usize,
    pub num_inference_steps: usize,
    pub sampler: Sampler,
    /// Clamp the predicted clean sample to ±`clip_sample_range` at each step.
    pub clip_sample: bool,
    pub clip_sample_range: f64,
}

impl Config {
    /// Diffusion Policy's DDPM: 100 training and sampling steps, clipped.
    pub fn ddpm() -> Self {
        Self {
            num_train_timesteps: 100,
            num_inference_steps: 100,
            sampler: Sampler::Ddpm,
            clip_sample: true,
            clip_sample_range: 1.0,
        }
    }

    /// Deterministic DDIM over `steps` of the 100 training steps, clipped, `set_alpha_to_one`.
    pub fn ddim(steps: usize) -> Self {
        Self::ddim_eta(steps, 0.0)
    }

    /// [`Config::ddim`] with `eta` times DDPM's posterior noise added at every step.
    pub fn ddim_eta(steps: usize, eta: f64) -> Self {
        Self {
            num_inference_steps: steps,
            sampler: Sampler::Ddim {
                eta,
                set_alpha_to_one: true,
            },
            ..Self::ddpm()
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SchedulerError {
    #[error(
        "scheduler num_inference_steps {steps} must be between 1 and num_train_timesteps {train}"
    )]
    Steps { steps: usize, train: usize },
    #[error("scheduler clip_sample_range must be positive, got {0}")]
    ClipRange(f64),
    #[error("scheduler timestep {t} is outside the {train} training steps")]
    Timestep { t: usize, train: usize },
}

#[derive(Debug, Clone)]
pub struct Scheduler {
    cfg: Config,
    betas: Vec<f64>,
    alphas_cumprod: Vec<f64>,
    timesteps: Vec<usize>,
}

impl Scheduler {
    pub fn new(cfg: &Config) -> std::result::Result<Self, SchedulerError> {
        let (train, steps) = (cfg.num_train_timesteps, cfg.num_inference_steps);
        if steps == 0 || steps > train {
            return Err(SchedulerError::Steps { steps, train });
        }
        if !(cfg.clip_sample_range > 0.0) {
            return Err(SchedulerError::ClipRange(cfg.clip_sample_range));
        }
        let betas = squaredcos_cap_v2(train);
        let alphas_cumprod = betas
            .iter()
            .scan(1.0, |acc, b| {
                *acc *= 1.0 - b;
                Some(*acc)
            })
            .collect();
        let ratio = train / steps;
        let timesteps = (0..steps).rev().map(|i| i * ratio).collect();
        Ok(Self {
            cfg: cfg.clone(),
            betas,
            alphas_cumprod,
            timesteps,
        })
    }

    pub fn betas(&self) -> &[f64] {
        &self.betas
    }

    pub fn alphas_cumprod(&self) -> &[f64] {
        &self.alphas_cumprod
    }

    /// The sampling timesteps, from noisiest to cleanest.
    pub fn timesteps(&self) -> &[usize] {
        &self.timesteps
    }

    pub fn num_train_timesteps(&self) -> usize {
        self.cfg.num_train_timesteps
    }

    /// The forward process for training: `sqrt(ab_t)·x0 + sqrt(1 - ab_t)·noise`, with one timestep
    /// per batch element (the leading dimension).
    pub fn add_noise(&self, x0: &Tensor, noise: &Tensor, t: &[usize]) -> Result<Tensor> {
        let b = x0.dim(0)?;
        if t.len() != b {
            candle_core::bail!("add_noise got {} timesteps for a batch of {b}", t.len());
        }
        let mut shape = vec![1; x0.rank()];
        shape[0] = b;
        let mut signal = Vec::with_capacity(b);
        let mut sigma = Vec::with_capacity(b);
        for &ti in t {
            let ab = self.alpha_bar(ti)?;
            signal.push(ab.sqrt() as f32);
            sigma.push((1.0 - ab).sqrt() as f32);
        }
        let signal = Tensor::from_vec(signal, shape.clone(), x0.device())?;
        let sigma = Tensor::from_vec(sigma, shape, x0.device())?;
        x0.broadcast_mul(&signal)? + noise.broadcast_mul(&sigma)?
    }

    /// One reverse step from `sample` at timestep `t` given the predicted noise `eps`, drawing
    /// the step's noise (DDPM, DDIM with eta > 0) from `rng`.
    pub fn step<R: Rng + ?Sized>(
        &self,
        eps: &Tensor,
        t: usize,
        sample: &Tensor,
        rng: &mut R,
    ) -> Result<Tensor> {
        self.step_inner(eps, t, sample, || {
            randn(rng, sample.shape(), sample.device())
        })
    }

    /// [`Scheduler::step`] with the step's standard normal noise given, to replay another
    /// implementation's draws.
    pub fn step_with_noise(
        &self,
        eps: &Tensor,
        t: usize,
        sample: &Tensor,
        noise: &Tensor,
    ) -> Result<Tensor> {
        self.step_inner(eps, t, sample, || Ok(noise.clone()))
    }

    fn step_inner(
        &self,
        eps: &Tensor,
        t: usize,
        sample: &Tensor,
        noise: impl FnOnce() -> Result<Tensor>,
    ) -> Result<Tensor> {
        let ab_t = self.alpha_bar(t)?;
        let prev = t as i64 - (self.cfg.num_train_timesteps / self.cfg.num_inference_steps) as i64;
        let ab_prev = if prev >= 0 {
            self.alphas_cumprod[prev as usize]
        } else {
            match self.cfg.sampler {
                Sampler::Ddim {
                    set_alpha_to_one: false,
                    ..
                } => self.alphas_cumprod[0],
                _ => 1.0,
            }
        };
        let beta_prod_t = 1.0 - ab_t;
        let mut x0 = ((sample - (eps * beta_prod_t.sqrt())?)? / ab_t.sqrt())?;
        if self.cfg.clip_sample {
            let r = self.cfg.clip_sample_range;
            x0 = x0.clamp(-r, r)?;
        }
        // Posterior variance (1 - ab_prev)/(1 - ab_t)·(1 - ab_t/ab_prev), shared by both samplers.
        let variance = (1.0 - ab_prev) / beta_prod_t * (1.0 - ab_t / ab_prev);
        match self.cfg.sampler {
            Sampler::Ddpm => {
                let alpha_t = ab_t / ab_prev;
                let coef_x0 = ab_prev.sqrt() * (1.0 - alpha_t) / beta_prod_t;
                let coef_xt = alpha_t.sqrt() * (1.0 - ab_prev) / beta_prod_t;
                let mean = ((x0 * coef_x0)? + (sample * coef_xt)?)?;
                if t == 0 {
                    return Ok(mean);
                }
                mean + (noise()? * variance.max(1e-20).sqrt())?
            }
            Sampler::Ddim { eta, .. } => {
                let std = eta * variance.sqrt();
                let direction = (eps * (1.0 - ab_prev - std * std).max(0.0).sqrt())?;
                let prev_sample = ((x0 * ab_prev.sqrt())? + direction)?;
                if eta > 0.0 {
                    prev_sample + (noise()? * std)?
                } else {
                    Ok(prev_sample)
                }
            }
        }
    }

    fn alpha_bar(&self, t: usize) -> Result<f64> {
        self.alphas_cumprod.get(t).copied().ok_or_else(|| {
            candle_core::Error::wrap(SchedulerError::Timestep {
                t,
                train: self.cfg.num_train_timesteps,
            })
        })
    }
}

/// `beta_i = min(1 - ab((i+1)/T)/ab(i/T), 0.999)`, `ab(s) = cos²((s + 0.008)/1.008 · π/2)`.
fn squaredcos_cap_v2(train: usize) -> Vec<f64> {
    let ab = |s: f64| {
        ((s + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
            .cos()
            .powi(2)
    };
    (0..train)
        .map(|i| (1.0 - ab((i + 1) as f64 / train as f64) / ab(i as f64 / train as f64)).min(0.999))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use rand::SeedableRng;

    #[test]
    fn squaredcos_schedule_has_the_known_values() {
        let s = Scheduler::new(&Config::ddpm()).unwrap();
        assert!((s.betas()[0] - 6.3128e-4).abs() < 1e-8, "{}", s.betas()[0]);
        assert!(
            (s.alphas_cumprod()[50] - 0.478265).abs() < 1e-6,
            "{}",
            s.alphas_cumprod()[50]
        );
        assert_eq!(s.betas()[99], 0.999);
        assert_eq!(s.timesteps().len(), 100);
        assert_eq!(s.timesteps()[0], 99);
    }

    #[test]
    fn bad_configs_are_rejected() {
        assert_eq!(
            Scheduler::new(&Config::ddim(0)).unwrap_err(),
            SchedulerError::Steps {
                steps: 0,
                train: 100
            }
        );
        assert!(Scheduler::new(&Config::ddim(101)).is_err());
        let cfg = Config {
            clip_sample_range: 0.0,
            ..Config::ddim(4)
        };
        assert!(Scheduler::new(&cfg).is_err());
    }

    #[test]
    fn ddim_with_the_true_noise_recovers_the_clean_sample() {
        // With the exact noise as the model output, every DDIM step stays on the same trajectory.
        let dev = Device::Cpu;
        let s = Scheduler::new(&Config::ddim(10)).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let x0 = Tensor::new(&[[0.5f32, -0.25, 0.9]], &dev).unwrap();
        let noise = randn(&mut rng, (1, 3), &dev).unwrap();
        let mut x = s.add_noise(&x0, &noise, &[90]).unwrap();
        for &t in s.timesteps() {
            x = s.step(&noise, t, &x, &mut rng).unwrap();
        }
        let err: f32 = (x - x0)
            .unwrap()
            .abs()
            .unwrap()
            .max(1)
            .unwrap()
            .squeeze(0)
            .unwrap()
            .to_scalar()
            .unwrap();
        assert!(err < 1e-4, "{err}");
    }
}
