//! The arguments of `flowrt train predictor|policy` and what runs them: load the demos at the
//! preset's sizes, train, print the report.

use std::path::PathBuf;

use candle_core::Device;
use clap::{Args, ValueEnum};
use flowrt_models::{flow_predictor, policy as policy_model, scheduler};
use rt_config::Config;

use super::augment::Augment;
use super::policy::{FlowSource, Flows, predicted_flows};
use super::{TrainError, device, policy, predictor};
use crate::dataset::episode_paths;
use crate::{Embodiment, Episode, LoadOptions, load};

/// Model sizes (as `[predictor]`/`[policy]` `preset`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PresetArg {
    Tiny,
    Paper,
}

impl PresetArg {
    fn predictor(self) -> flow_predictor::Config {
        match self {
            PresetArg::Tiny => flow_predictor::Config::tiny(),
            PresetArg::Paper => flow_predictor::Config::paper(),
        }
    }

    /// The policy and the side of the views its ViT takes (as flowrt-policy builds it).
    fn policy(self) -> (policy_model::Config, usize) {
        match self {
            PresetArg::Tiny => (policy_model::Config::tiny(), 56),
            PresetArg::Paper => (policy_model::Config::paper(), 224),
        }
    }
}

/// What both trainings take.
#[derive(Debug, Clone, Args)]
pub struct Common {
    /// Demo directories (or episode files) from `flowrt demos`.
    #[arg(long, required = true, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Where to write the weights (safetensors); checkpoints and the report go next to it.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value = "tiny")]
    pub preset: PresetArg,
    /// Optimiser steps.
    #[arg(long, default_value_t = 2000)]
    pub steps: usize,
    /// Samples per step.
    #[arg(long, default_value_t = 16)]
    pub batch: usize,
    /// Peak learning rate (after the warm-up).
    #[arg(long, default_value_t = 3e-4)]
    pub lr: f64,
    #[arg(long, default_value_t = 1e-4)]
    pub weight_decay: f64,
    /// Seed of the initialisation, the split, the batch order, augmentation and noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episodes kept out of training for the held-out report.
    #[arg(long, default_value_t = 2)]
    pub held_out: usize,
    /// Steps between checkpoints (`<out>.stepN.safetensors`); 0 for none.
    #[arg(long, default_value_t = 500)]
    pub checkpoint_every: usize,
    /// "cpu", or "cuda:N" in a build with candle's cuda feature.
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// The deployment the weights are for: its `[predictor]` text encoder, seed, output and
    /// threshold, and `[robot]` action convention (default: the embedded one).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also train on episodes that ended in a fault (a lost input device, a protective stop:
    /// their summary has `fault`), which are skipped by default.
    #[arg(long)]
    pub include_faulted: bool,
}

#[derive(Debug, Clone, Args)]
pub struct PredictorArgs {
    #[command(flatten)]
    pub common: Common,
    /// Train on the frames as recorded (no colour jitter, no translation).
    #[arg(long)]
    pub no_augment: bool,
}

#[derive(Debug, Clone, Args)]
pub struct PolicyArgs {
    #[command(flatten)]
    pub common: Common,
    /// The flow to condition on: the trained predictor's (as deployed), the demos' own, or none
    /// (BC-0).
    #[arg(long, value_enum, default_value = "predicted")]
    pub flow: FlowSource,
    /// The trained predictor (needed for `--flow predicted`).
    #[arg(long)]
    pub predictor: Option<PathBuf>,
    /// Pretrained DINOv2 ViT-S/14 weights (safetensors, official names) for the paper preset.
    #[arg(long)]
    pub dinov2: Option<PathBuf>,
}

/// The output folder made, the deployment read, the device opened: what both trainings need
/// before loading demos.
fn prepare(common: &Common) -> Result<(Config, Device), TrainError> {
    super::prepare_out(&common.out)?;
    let cfg = Config::load(common.config.as_deref()).map_err(|e| TrainError::Option {
        flag: "--config",
        value: common
            .config
            .as_ref()
            .map_or_else(String::new, |p| p.display().to_string()),
        reason: e.to_string(),
    })?;
    Ok((cfg, device(&common.device)?))
}

fn load_options(
    cfg: &Config,
    common: &Common,
    agent_hw: (usize, usize),
    mask_hw: (usize, usize),
) -> LoadOptions {
    LoadOptions {
        include_faulted: common.include_faulted,
        agent_hw,
        hand_hw: None,
        mask_hw: vec![mask_hw],
        step_dt_ms: None,
        successful_only: true,
        embodiment: None,
        action_frame: cfg.robot.action_frame,
        rotation: cfg.robot.rotation,
    }
}

/// The episodes of `dirs`; one that cannot be read (e.g. a label image the recorder lost) is
/// skipped with a warning naming it, so one damaged file does not cost a whole training.
fn load_demos(dirs: &[PathBuf], options: &LoadOptions) -> Result<Vec<Episode>, TrainError> {
    let mut episodes = Vec::new();
    for path in episode_paths(dirs)? {
        match load(std::slice::from_ref(&path), options) {
            Ok(mut e) => episodes.append(&mut e),
            Err(e) => eprintln!("flowrt train: skipping {}: {e}", path.display()),
        }
    }
    if episodes.is_empty() {
        return Err(TrainError::Data(format!(
            "no successful {} demo episodes in {dirs:?}",
            options
                .embodiment
                .map_or_else(|| "robot or human".to_owned(), |e| e.to_string())
        )));
    }
    Ok(episodes)
}

/// `flowrt train predictor`.
pub fn run_predictor(args: &PredictorArgs) -> Result<predictor::Report, TrainError> {
    let c = &args.common;
    let (cfg, dev) = prepare(c)?;
    let model = c.preset.predictor();
    let episodes = load_demos(
        &c.data,
        &load_options(&cfg, c, model.image_size, model.mask_size),
    )?;
    let opts = predictor::Options {
        model,
        steps: c.steps,
        batch: c.batch,
        lr: c.lr,
        weight_decay: c.weight_decay,
        seed: c.seed,
        held_out: c.held_out,
        augment: (!args.no_augment).then(Augment::default),
        checkpoint_every: c.checkpoint_every,
        out: c.out.clone(),
        text_encoder: cfg.predictor.text_encoder.clone(),
        instruction_seed: cfg.predictor.model.seed,
    };
    predictor::train(&episodes, &opts, &dev)
}

/// `flowrt train policy`.
pub fn run_policy(args: &PolicyArgs) -> Result<policy::Report, TrainError> {
    let c = &args.common;
    let predictor = match (args.flow, &args.predictor) {
        (FlowSource::Predicted, None) => {
            return Err(TrainError::Option {
                flag: "--predictor",
                value: String::new(),
                reason: "--flow predicted (the default) needs the trained predictor's weights; or pass --flow ground-truth|none".into(),
            });
        }
        (FlowSource::Predicted, Some(path)) => Some(path),
        _ => None,
    };
    let (cfg, dev) = prepare(c)?;
    let (model, px) = c.preset.policy();
    let predictor_cfg = c.preset.predictor();
    let mut options = load_options(&cfg, c, (px, px), predictor_cfg.mask_size);
    options.hand_hw = Some((px, px));
    options.embodiment = Some(Embodiment::Robot);
    let episodes = load_demos(&c.data, &options)?;
    let flows = match predictor {
        None if args.flow == FlowSource::GroundTruth => Flows::GroundTruth,
        None => Flows::Zero,
        Some(path) => {
            let mut at_predictor = options.clone();
            at_predictor.agent_hw = predictor_cfg.image_size;
            at_predictor.hand_hw = None;
            let frames = load_demos(&c.data, &at_predictor)?;
            let same = frames.len() == episodes.len()
                && frames
                    .iter()
                    .zip(&episodes)
                    .all(|(a, b)| a.steps.len() == b.steps.len());
            if !same {
                return Err(TrainError::Data(
                    "the demos changed while loading (episode or step counts differ)".into(),
                ));
            }
            Flows::Predicted(predicted_flows(
                &frames,
                path,
                &predictor_cfg,
                &cfg.predictor,
                &dev,
            )?)
        }
    };
    let opts = policy::Options {
        model,
        image_px: px,
        flow_hw: predictor_cfg.mask_size,
        flow: args.flow,
        steps: c.steps,
        batch: c.batch,
        lr: c.lr,
        weight_decay: c.weight_decay,
        seed: c.seed,
        held_out: c.held_out,
        checkpoint_every: c.checkpoint_every,
        out: c.out.clone(),
        dinov2: args.dinov2.clone(),
        sampling: scheduler::Config::ddim_eta(cfg.policy.ddim_steps as usize, cfg.policy.ddim_eta),
    };
    policy::train(&episodes, &flows, &opts, &dev)
}
