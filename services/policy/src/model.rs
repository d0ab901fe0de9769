//! π_g as the service runs it: built from `[policy]`, checked against `[cadence]`, its image and
//! proprioception encoding split from the flow-dependent rest so it can start before the flow.

use candle_core::{Device, Tensor};
use flowrt_models::policy::{self, FlowPolicy};
use flowrt_models::scheduler::{self, Scheduler};
use flowrt_models::{flow_predictor, rng};
use flowrt_runtime::bus::ReceivedSlice;
use flowrt_runtime::msg::{ACTION_DIM, FrameHeader};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rt_config::Preset;

use super::random_init::Stats;
use flowrt_infer::model::{self, InferError, ModelError};
use flowrt_infer::preprocess::{FrameError, Preprocessor};
use flowrt_infer::proprio::PROPRIO_DIM;

/// Which camera a frame comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Agent,
    Hand,
}

/// The policy, its DDIM schedule, its sampling noise and its input buffers.
pub struct PolicyModel {
    net: FlowPolicy,
    cfg: policy::Config,
    scheduler: Scheduler,
    rng: ChaCha8Rng,
    device: Device,
    image_px: usize,
    /// Mask size of the predictor's preset: the flow assumed before the first one arrives.
    flow_hw: (usize, usize),
    agent: Preprocessor,
    hand: Preprocessor,
    pixels: Vec<f32>,
}

impl PolicyModel {
    /// Builds π_g from `[policy]` for the frames of `[cameras.*]`, and runs one warm-up sample.
    pub fn configure(cfg: &rt_config::Config) -> Result<Self, ModelError> {
        let p = &cfg.policy;
        // DINOv2 takes the preset's training size: the tiny ViT's 56 px, ViT-S/14 at 224 px.
        let (net_cfg, image_px) = match p.model.preset {
            Preset::Tiny => (policy::Config::tiny(), 56),
            Preset::Paper => (policy::Config::paper(), 224),
        };
        let flow_hw = match cfg.predictor.model.preset {
            Preset::Tiny => flow_predictor::Config::tiny().mask_size,
            Preset::Paper => flow_predictor::Config::paper().mask_size,
        };
        let c = &cfg.cadence;
        model::check_horizon("cadence.h_o", c.h_o, p.model.preset, net_cfg.h_o)?;
        model::check_horizon("cadence.h_f", c.h_f, p.model.preset, net_cfg.flow.h_f)?;
        model::check_horizon("cadence.h_a", c.h_a, p.model.preset, net_cfg.horizon)?;
        let scheduler = Scheduler::new(&scheduler::Config::ddim_eta(
            p.ddim_steps as usize,
            p.ddim_eta,
        ))
        .map_err(|e| ModelError::Candle {
            what: format!(
                "policy.ddim_steps = {}, ddim_eta = {}",
                p.ddim_steps, p.ddim_eta
            ),
            source: candle_core::Error::Msg(e.to_string()),
        })?;
        let device = model::device("policy", &p.model)?;
        let random = p.model.random_weights();
        let net = model::build("policy", &p.model, &device, |vb| {
            let vb = if random {
                Stats::from_config(cfg).over(vb)?
            } else {
                vb
            };
            FlowPolicy::new(&net_cfg, vb)
        })?;
        let camera = |c: &rt_config::Camera| (c.width, c.height);
        let mut model = Self {
            net,
            scheduler,
            rng: ChaCha8Rng::seed_from_u64(p.model.seed),
            device,
            image_px,
            flow_hw,
            agent: Preprocessor::new("agent", camera(&cfg.cameras.agent), (image_px, image_px)),
            hand: Preprocessor::new("hand", camera(&cfg.cameras.hand), (image_px, image_px)),
            pixels: Vec::new(),
            cfg: net_cfg,
        };
        model.warm_up().map_err(|source| ModelError::WarmUp {
            service: "policy",
            source,
        })?;
        Ok(model)
    }

    /// Whether a frame of `view` can be used (the contract, RGB8, the configured size).
    pub fn check_frame(
        &self,
        view: View,
        header: &FrameHeader,
        payload_len: usize,
    ) -> Result<(), FrameError> {
        match view {
            View::Agent => self.agent.check(header, payload_len),
            View::Hand => self.hand.check(header, payload_len),
        }
    }

    /// Observation steps.
    pub fn h_o(&self) -> usize {
        self.cfg.h_o
    }

    /// Flow masks per observation.
    pub fn h_f(&self) -> usize {
        self.cfg.flow.h_f
    }

    /// Mask (height, width) of the flow input: the predictor preset's, which every flow must have
    /// (and the blank flow assumed when none has arrived).
    pub fn flow_hw(&self) -> (usize, usize) {
        self.flow_hw
    }

    /// The flow-independent part of the condition from h_o agent and hand frames and
    /// proprioception vectors, oldest first.
    pub fn encode_steps(
        &mut self,
        agent: &[&ReceivedSlice<FrameHeader>],
        hand: &[&ReceivedSlice<FrameHeader>],
        proprio: &[[f64; PROPRIO_DIM]],
    ) -> Result<Tensor, InferError> {
        self.pixels.clear();
        for f in agent {
            self.agent
                .push_normalised(f.header(), f.payload(), &mut self.pixels)?;
        }
        for f in hand {
            self.hand
                .push_normalised(f.header(), f.payload(), &mut self.pixels)?;
        }
        self.steps_from_pixels(proprio)
    }

    fn steps_from_pixels(&self, proprio: &[[f64; PROPRIO_DIM]]) -> Result<Tensor, InferError> {
        let (h_o, px) = (self.cfg.h_o, self.image_px);
        let views = Tensor::from_slice(&self.pixels, (2, h_o, 3, px, px), &self.device)?;
        let flat: Vec<f32> = proprio.iter().flatten().map(|&v| v as f32).collect();
        let proprio = Tensor::from_vec(flat, (1, h_o, PROPRIO_DIM), &self.device)?;
        Ok(self.net.encode_steps(
            &views.get(0)?.unsqueeze(0)?,
            &views.get(1)?.unsqueeze(0)?,
            &proprio,
        )?)
    }

    /// An action chunk (horizon rows of [`ACTION_DIM`]) from the encoded steps and flow
    /// probabilities (h_f, height, width).
    pub fn act(
        &mut self,
        steps: &Tensor,
        flow: &[f32],
        flow_hw: (usize, usize),
    ) -> Result<Vec<[f64; ACTION_DIM]>, InferError> {
        let flow = Tensor::from_slice(
            flow,
            (1, self.cfg.flow.h_f, flow_hw.0, flow_hw.1),
            &self.device,
        )?;
        let cond = self.net.condition(steps, &flow)?;
        let x_t = rng::randn(
            &mut self.rng,
            (1, self.cfg.horizon, self.cfg.action_dim),
            &self.device,
        )?;
        let actions = self
            .net
            .denoise(&cond, &self.scheduler, &x_t, &mut self.rng)?
            .squeeze(0)?
            .to_vec2::<f32>()?;
        Ok(actions
            .iter()
            .map(|row| std::array::from_fn(|k| row.get(k).map_or(0.0, |&v| f64::from(v))))
            .collect())
    }

    /// One sample on grey frames, a zero pose and an empty flow.
    fn warm_up(&mut self) -> Result<(), InferError> {
        self.pixels.clear();
        for prep in [&mut self.agent, &mut self.hand] {
            let (header, grey) = prep.grey_frame();
            for _ in 0..self.cfg.h_o {
                prep.push_normalised(&header, &grey, &mut self.pixels)?;
            }
        }
        let steps = self.steps_from_pixels(&vec![[0.0; PROPRIO_DIM]; self.cfg.h_o])?;
        let (h, w) = self.flow_hw;
        self.act(&steps, &vec![0.0; self.cfg.flow.h_f * h * w], self.flow_hw)
            .map(drop)
    }
}
