//! The flow-conditioned diffusion policy π_g: an observation encoder (DINOv2 CLS features of the
//! agent and hand views, frozen in the paper preset, a flow CNN, a proprioception MLP, over h_o
//! steps) gives the global condition of a ConditionalUnet1D that denoises an action chunk; min-max
//! normalizers of actions and proprioception are stored with the weights.
//!
//! Checkpoint names: `obs_encoder.{dinov2,flow_encoder,proprio_encoder}.*`, `model.*` (the UNet,
//! as in Diffusion Policy), `normalizer.{action,proprio}.{min,max}`.
//!
//! ```
//! use candle_core::{DType, Device, Tensor};
//! use flowrt_models::policy::{Config, FlowPolicy, PolicyObs};
//! use flowrt_models::scheduler::{self, Scheduler};
//! use rand::SeedableRng;
//! let (cfg, dev) = (Config::tiny(), Device::Cpu);
//! let policy = FlowPolicy::new(&cfg, flowrt_models::weights::seeded(0, DType::F32, &dev)).unwrap();
//! let px = cfg.vit.img_size;
//! let obs = PolicyObs {
//!     agent: Tensor::zeros((1, cfg.h_o, 3, px, px), DType::F32, &dev).unwrap(),
//!     hand: Tensor::zeros((1, cfg.h_o, 3, px, px), DType::F32, &dev).unwrap(),
//!     proprio: Tensor::zeros((1, cfg.h_o, cfg.proprio_dim), DType::F32, &dev).unwrap(),
//!     flow: Tensor::zeros((1, cfg.flow.h_f, 32, 32), DType::F32, &dev).unwrap(),
//! };
//! let s = Scheduler::new(&scheduler::Config::ddim(8)).unwrap();
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
//! let actions = policy.sample(&obs, &s, &mut rng).unwrap();
//! assert_eq!(actions.dims(), &[1, cfg.horizon, cfg.action_dim]);
//! ```

use crate::activation::mish;
use crate::dinov2::{self, DinoV2};
use crate::flow_cnn::{self, FlowCnn};
use crate::normalizer::MinMax;
use crate::rng::randn;
use crate::scheduler::Scheduler;
use crate::unet1d::{self, ConditionalUnet1D};
use candle_core::{D, DType, Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder, linear};
use rand::Rng;

#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Observation steps (h_o).
    pub h_o: usize,
    /// Action chunk length (h_a).
    pub horizon: usize,
    /// Delta TCP pose (translation, Euler XYZ) and gripper target.
    pub action_dim: usize,
    /// TCP pose and gripper width.
    pub proprio_dim: usize,
    pub proprio_hidden: usize,
    pub vit: dinov2::Config,
    /// Keep the image encoder fixed (pretrained DINOv2); false trains it with the rest (the tiny
    /// preset's small ViT, for which no pretrained weights exist).
    pub freeze_vit: bool,
    pub flow: flow_cnn::Config,
    /// Its `global_cond_dim` must equal [`Config::global_cond_dim`].
    pub unet: unet1d::Config,
}

impl Config {
    /// Fast on two CPU cores: tiny ViT (56 px, trained from scratch), UNet (32, 64, 128).
    pub fn tiny() -> Self {
        let flow = flow_cnn::Config {
            h_f: 16,
            channels: vec![16, 32],
            n_groups: 8,
            out_dim: 64,
        };
        Self {
            freeze_vit: false,
            ..Self::with(dinov2::Config::tiny(), flow, 32, unet1d::Config::tiny)
        }
    }

    /// The paper's policy: ViT-S/14 DINOv2, UNet (256, 512, 1024).
    pub fn paper() -> Self {
        let flow = flow_cnn::Config {
            h_f: 16,
            channels: vec![32, 64, 128],
            n_groups: 8,
            out_dim: 256,
        };
        Self::with(dinov2::Config::vit_s14(), flow, 64, unet1d::Config::paper)
    }

    fn with(
        vit: dinov2::Config,
        flow: flow_cnn::Config,
        proprio_hidden: usize,
        unet: fn(usize, usize) -> unet1d::Config,
    ) -> Self {
        let mut cfg = Self {
            h_o: 3,
            horizon: 16,
            action_dim: 7,
            proprio_dim: 7,
            proprio_hidden,
            vit,
            freeze_vit: true,
            flow,
            unet: unet(7, 0),
        };
        cfg.unet.global_cond_dim = cfg.global_cond_dim();
        cfg
    }

    /// `h_o · (2 · vit.dim + proprio_hidden) + flow.out_dim`.
    pub fn global_cond_dim(&self) -> usize {
        self.h_o * (2 * self.vit.dim + self.proprio_hidden) + self.flow.out_dim
    }
}

/// One observation batch. Images are normalised the way DINOv2 expects (ImageNet mean and std),
/// H and W multiples of its patch size; proprioception is raw (it is normalised here).
#[derive(Debug, Clone)]
pub struct PolicyObs {
    /// (B, h_o, 3, H, W).
    pub agent: Tensor,
    /// (B, h_o, 3, H, W).
    pub hand: Tensor,
    /// (B, h_o, proprio_dim).
    pub proprio: Tensor,
    /// Predicted flow as probabilities (B, h_f, h, w).
    pub flow: Tensor,
}

#[derive(Debug, Clone)]
pub struct FlowPolicy {
    dinov2: DinoV2,
    flow_encoder: FlowCnn,
    proprio_fc1: Linear,
    proprio_fc2: Linear,
    model: ConditionalUnet1D,
    action_norm: MinMax,
    proprio_norm: MinMax,
    cfg: Config,
}

impl FlowPolicy {
    pub fn new(cfg: &Config, vb: VarBuilder) -> Result<Self> {
        if cfg.unet.global_cond_dim != cfg.global_cond_dim() || cfg.unet.input_dim != cfg.action_dim
        {
            candle_core::bail!(
                "policy config: the UNet expects global_cond_dim {} and input_dim {}, the encoders give {} and {}",
                cfg.unet.global_cond_dim,
                cfg.unet.input_dim,
                cfg.global_cond_dim(),
                cfg.action_dim
            );
        }
        if cfg.horizon % cfg.unet.horizon_divisor() != 0 {
            candle_core::bail!(
                "policy horizon {} must be a multiple of {}",
                cfg.horizon,
                cfg.unet.horizon_divisor()
            );
        }
        let enc = vb.pp("obs_encoder");
        let prop = enc.pp("proprio_encoder");
        let norm = vb.pp("normalizer");
        Ok(Self {
            dinov2: DinoV2::new(&cfg.vit, enc.pp("dinov2"))?,
            flow_encoder: FlowCnn::new(&cfg.flow, enc.pp("flow_encoder"))?,
            proprio_fc1: linear(cfg.proprio_dim, cfg.proprio_hidden, prop.pp(0))?,
            proprio_fc2: linear(cfg.proprio_hidden, cfg.proprio_hidden, prop.pp(2))?,
            model: ConditionalUnet1D::new(&cfg.unet, vb.pp("model"))?,
            action_norm: MinMax::new(cfg.action_dim, norm.pp("action"))?,
            proprio_norm: MinMax::new(cfg.proprio_dim, norm.pp("proprio"))?,
            cfg: cfg.clone(),
        })
    }

    /// The global condition (B, G): per step [agent CLS, hand CLS, proprio features], in time
    /// order, then the flow features. A frozen DINOv2 (`freeze_vit`) gets no gradient.
    pub fn encode(&self, obs: &PolicyObs) -> Result<Tensor> {
        let steps = self.encode_steps(&obs.agent, &obs.hand, &obs.proprio)?;
        self.condition(&steps, &obs.flow)
    }

    /// The part of the global condition that does not depend on the flow, (B, h_o·(2·vit.dim +
    /// proprio_hidden)): an inference service computes it while the flow predictor still runs.
    pub fn encode_steps(&self, agent: &Tensor, hand: &Tensor, proprio: &Tensor) -> Result<Tensor> {
        let (b, h_o, c, h, w) = agent.dims5()?;
        if h_o != self.cfg.h_o {
            candle_core::bail!(
                "policy expects {} observation steps, got {h_o}",
                self.cfg.h_o
            );
        }
        // Both views through DINOv2 in one batch.
        let views = Tensor::cat(&[agent, hand], 0)?.reshape((2 * b * h_o, c, h, w))?;
        let mut cls = self.dinov2.forward(&views)?;
        if self.cfg.freeze_vit {
            cls = cls.detach();
        }
        let cls = cls.reshape((2, b, h_o, ()))?;
        let proprio = self.proprio_norm.normalize(proprio)?;
        let proprio = self
            .proprio_fc2
            .forward(&mish(&self.proprio_fc1.forward(&proprio)?)?)?;
        Tensor::cat(&[cls.get(0)?, cls.get(1)?, proprio], D::Minus1)?.flatten_from(1)
    }

    /// The global condition from [`FlowPolicy::encode_steps`] and flow probabilities (B, h_f, h, w).
    pub fn condition(&self, steps: &Tensor, flow: &Tensor) -> Result<Tensor> {
        Tensor::cat(&[steps, &self.flow_encoder.forward(flow)?], D::Minus1)
    }

    /// Samples an action chunk (B, horizon, action_dim) in raw units from Gaussian noise.
    pub fn sample<R: Rng + ?Sized>(
        &self,
        obs: &PolicyObs,
        scheduler: &Scheduler,
        rng: &mut R,
    ) -> Result<Tensor> {
        let b = obs.agent.dim(0)?;
        let x_t = randn(
            rng,
            (b, self.cfg.horizon, self.cfg.action_dim),
            obs.agent.device(),
        )?;
        self.sample_from(obs, scheduler, &x_t, rng)
    }

    /// [`FlowPolicy::sample`] from a given initial noise `x_t` (B, horizon, action_dim).
    pub fn sample_from<R: Rng + ?Sized>(
        &self,
        obs: &PolicyObs,
        scheduler: &Scheduler,
        x_t: &Tensor,
        rng: &mut R,
    ) -> Result<Tensor> {
        self.denoise(&self.encode(obs)?, scheduler, x_t, rng)
    }

    /// Denoises `x_t` (B, horizon, action_dim) under the global condition `cond` (B, G) into an
    /// action chunk in raw units.
    pub fn denoise<R: Rng + ?Sized>(
        &self,
        cond: &Tensor,
        scheduler: &Scheduler,
        x_t: &Tensor,
        rng: &mut R,
    ) -> Result<Tensor> {
        let b = x_t.dim(0)?;
        let mut x = x_t.clone();
        for &t in scheduler.timesteps() {
            let ts = Tensor::full(t as f32, b, x.device())?;
            let eps = self.model.forward(&x, &ts, cond)?;
            x = scheduler.step(&eps, t, &x, rng)?;
        }
        self.action_norm.unnormalize(&x)
    }

    /// The training loss of Eq. 13: MSE between the noise added to the normalised actions
    /// (B, horizon, action_dim) at random timesteps and the UNet's prediction of it.
    pub fn loss<R: Rng + ?Sized>(
        &self,
        obs: &PolicyObs,
        actions: &Tensor,
        scheduler: &Scheduler,
        rng: &mut R,
    ) -> Result<Tensor> {
        let b = actions.dim(0)?;
        let x0 = self.action_norm.normalize(actions)?;
        let noise = randn(rng, x0.shape(), x0.device())?;
        let t: Vec<usize> = (0..b)
            .map(|_| rng.random_range(0..scheduler.num_train_timesteps()))
            .collect();
        let noisy = scheduler.add_noise(&x0, &noise, &t)?;
        let ts = Tensor::from_vec(
            t.iter().map(|&t| t as f32).collect::<Vec<_>>(),
            b,
            x0.device(),
        )?;
        let pred = self.model.forward(&noisy, &ts, &self.encode(obs)?)?;
        (pred - noise)?.sqr()?.mean_all()?.to_dtype(DType::F32)
    }
}
