//! Training π_g: the diffusion objective (Eq. 13, ε-prediction under Diffusion Policy's 100-step
//! squaredcos_cap_v2 DDPM schedule) on robot demo steps, conditioned on one of three flows:
//!
//! - `predicted`: what a trained predictor gives for the observation, encoded as deployment's
//!   `[predictor] output`/`threshold` encode it (so the policy learns from the flow it will get);
//! - `ground-truth`: the demo's own future masks;
//! - `none` (BC-0, the paper's baseline without object flow): trained on an all-zero flow, and
//!   saved with the flow encoder's projection folded into its bias (weight 0, bias = its output
//!   on zero flow), so the same network computes the same actions and ignores whatever flow the
//!   predictor sends at deployment.
//!
//! Normalizers (min/max of the training actions and proprioception) go into the checkpoint, and
//! the saved weights are the EMA of the trained ones.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use flowrt_models::flow_predictor::{self, FlowPredictor};
use flowrt_models::policy::{self, FlowPolicy, PolicyObs};
use flowrt_models::scheduler::{self, Scheduler};
use flowrt_models::weights::{self, Checkpoint, TrainableVars};
use flowrt_runtime::msg::{ACTION_DIM, FlowHeader};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::optim::{Ema, Trainer};
use super::progress::Progress;
use super::samples::{At, Batches, future, observed, planned_steps, split};
use super::{Run, TrainError, sibling, write_json};
use crate::Episode;
use flowrt_infer::model::embed_instruction;
use flowrt_infer::proprio::PROPRIO_DIM;
use flowrt_predictor::masks::MaskEncoder;

/// The smallest range of an action dimension's normalizer (m, rad, m): 1 mm or 1 mrad each way.
const MIN_ACTION_RANGE: f32 = 2e-3;

/// The flow the policy is conditioned on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FlowSource {
    Predicted,
    GroundTruth,
    None,
}

/// How to train.
#[derive(Debug, Clone)]
pub struct Options {
    pub model: policy::Config,
    /// Side of the square views the policy's ViT takes (the loader resizes to it).
    pub image_px: usize,
    /// (height, width) of the flow masks (the predictor preset's mask size).
    pub flow_hw: (usize, usize),
    pub flow: FlowSource,
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
    pub weight_decay: f64,
    pub seed: u64,
    pub held_out: usize,
    pub checkpoint_every: usize,
    pub out: PathBuf,
    /// Pretrained DINOv2 weights (official names) for a frozen ViT.
    pub dinov2: Option<PathBuf>,
    /// How the held-out actions are sampled: the deployment's `[policy] ddim_steps`, `ddim_eta`.
    pub sampling: scheduler::Config,
}

/// Held-out numbers: the objective, and the actions DDIM samples against the demo's.
#[derive(Debug, Clone, Serialize)]
pub struct HeldOut {
    pub episodes: usize,
    pub samples: usize,
    /// Eq. 13 on the held-out steps (fixed noise).
    pub diffusion_loss: f64,
    /// Samples the actions were drawn for (with [`Options::sampling`]).
    pub sampled: usize,
    /// Mean absolute error of the first h_e = 4 sampled actions, per action dimension (m, rad,
    /// m for the gripper).
    pub action_mae: Vec<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Its losses are Eq. 13's.
    #[serde(flatten)]
    pub run: Run,
    pub flow: FlowSource,
    /// The action normalizer's limits.
    pub action_min: Vec<f32>,
    pub action_max: Vec<f32>,
    pub held_out: Option<HeldOut>,
}

/// Per episode and step, a flow as bytes of `encoding` (see [`predicted_flows`]).
pub struct EncodedFlows {
    pub flows: Vec<Vec<Vec<u8>>>,
    pub header: FlowHeader,
}

/// The flow a trained predictor publishes for every step of `episodes` (loaded at the
/// predictor's sizes, in the same order as the policy's), as deployment encodes it.
pub fn predicted_flows(
    episodes: &[Episode],
    predictor: &Path,
    cfg: &flow_predictor::Config,
    deployment: &rt_config::Predictor,
    device: &Device,
) -> Result<EncodedFlows, TrainError> {
    let ckpt = Checkpoint::load(predictor, device)?;
    let net = ckpt.build(DType::F32, |vb| FlowPredictor::new(cfg, vb))?;
    let encoder = MaskEncoder::new(deployment.output, deployment.threshold);
    let (h, w) = cfg.image_size;
    let what = || TrainError::candle("predicting the flow of the demos");
    let mut flows = Vec::with_capacity(episodes.len());
    for e in episodes {
        let instr = embed_instruction(
            &deployment.text_encoder,
            &e.meta.instruction,
            deployment.model.seed,
            cfg.instr_dim,
            device,
        )?;
        let mut out = Vec::with_capacity(e.steps.len());
        let ts: Vec<usize> = (0..e.steps.len()).collect();
        for chunk in ts.chunks(16) {
            let mut frames = Vec::new();
            for &t in chunk {
                for k in observed(t, cfg.h_o) {
                    frames.extend_from_slice(&e.steps[k].agent);
                }
            }
            let b = chunk.len();
            let frames = Tensor::from_vec(frames, (b, cfg.h_o, 3, h, w), device).map_err(what())?;
            let instr = instr.repeat((b, 1)).map_err(what())?;
            let logits = net.predict(&frames, &instr).map_err(what())?;
            let per = cfg.h_f * cfg.mask_size.0 * cfg.mask_size.1;
            let logits = logits
                .flatten_all()
                .map_err(what())?
                .to_vec1::<f32>()
                .map_err(what())?;
            for l in logits.chunks_exact(per) {
                let mut bytes = vec![0u8; per];
                encoder.encode(l, &mut bytes);
                out.push(bytes);
            }
        }
        flows.push(out);
    }
    Ok(EncodedFlows {
        flows,
        header: FlowHeader {
            encoding: encoder.encoding().code(),
            h_f: cfg.h_f as u32,
            height: cfg.mask_size.0 as u32,
            width: cfg.mask_size.1 as u32,
            ..Default::default()
        },
    })
}

/// Where each sample's flow comes from.
pub enum Flows {
    Predicted(EncodedFlows),
    GroundTruth,
    Zero,
}

struct Data<'a> {
    episodes: &'a [Episode],
    flows: &'a Flows,
    cfg: &'a policy::Config,
    px: usize,
    flow_hw: (usize, usize),
    device: Device,
}

impl Data<'_> {
    /// Observations and the expert's chunks (B, horizon, 7) of planned steps.
    fn batch(&self, at: &[At]) -> Result<(PolicyObs, Tensor), TrainError> {
        let (cfg, b) = (self.cfg, at.len());
        let (mut agent, mut hand, mut proprio) = (Vec::new(), Vec::new(), Vec::new());
        let (mut flow, mut actions) = (Vec::new(), Vec::new());
        let (fh, fw) = self.flow_hw;
        for a in at {
            let steps = &self.episodes[a.episode].steps;
            for k in observed(a.t, cfg.h_o) {
                let s = &steps[k];
                agent.extend_from_slice(&s.agent);
                hand.extend_from_slice(s.hand.as_deref().unwrap_or_default());
                proprio.extend_from_slice(&s.proprio.unwrap_or_default());
            }
            match self.flows {
                Flows::Predicted(p) => {
                    flowrt_policy::flow::decode(&p.header, &p.flows[a.episode][a.t], &mut flow)
                }
                Flows::GroundTruth => {
                    for k in future(a.t, cfg.flow.h_f, steps.len()) {
                        flow.extend_from_slice(&steps[k].masks[0]);
                    }
                }
                Flows::Zero => flow.resize(flow.len() + cfg.flow.h_f * fh * fw, 0.0),
            }
            // Chunks shorter than the horizon hold zero motion with their last gripper width.
            let chunk = steps[a.t].chunk.as_deref().unwrap_or_default();
            let mut last = [0f32; ACTION_DIM];
            for j in 0..cfg.horizon {
                let a = chunk.get(j).copied().unwrap_or_else(|| {
                    std::array::from_fn(|k| if k == ACTION_DIM - 1 { last[k] } else { 0.0 })
                });
                last = a;
                actions.extend_from_slice(&a);
            }
        }
        let what = || TrainError::candle("assembling a policy batch");
        let px = self.px;
        let dev = &self.device;
        let obs = PolicyObs {
            agent: Tensor::from_vec(agent, (b, cfg.h_o, 3, px, px), dev).map_err(what())?,
            hand: Tensor::from_vec(hand, (b, cfg.h_o, 3, px, px), dev).map_err(what())?,
            proprio: Tensor::from_vec(proprio, (b, cfg.h_o, PROPRIO_DIM), dev).map_err(what())?,
            flow: Tensor::from_vec(flow, (b, cfg.flow.h_f, fh, fw), dev).map_err(what())?,
        };
        let actions =
            Tensor::from_vec(actions, (b, cfg.horizon, ACTION_DIM), dev).map_err(what())?;
        Ok((obs, actions))
    }
}

/// Checks that every episode is a robot demo at the policy's sizes.
fn check_steps(episodes: &[Episode], opts: &Options) -> Result<(), TrainError> {
    let px = opts.image_px;
    let (fh, fw) = opts.flow_hw;
    for e in episodes {
        let bad = e.steps.iter().find(|s| {
            s.agent.len() != 3 * px * px
                || s.hand.as_ref().map(Vec::len) != Some(3 * px * px)
                || s.proprio.is_none()
                || s.masks.first().map(Vec::len) != Some(fh * fw)
        });
        let planned = e.steps.iter().any(|s| s.chunk.is_some());
        if bad.is_some() || !planned {
            return Err(TrainError::Data(format!(
                "{}: the policy trains on robot demos with both views at {px}x{px}, proprioception, {fh}x{fw} masks and the expert's recorded chunks; this episode ({} demo) has no such steps",
                e.meta.path.display(),
                e.meta.embodiment
            )));
        }
    }
    Ok(())
}

/// Min and max over the steps' values of `get`, per dimension.
fn limits<'a, const N: usize, I: IntoIterator<Item = &'a [f32; N]>>(
    episodes: &'a [Episode],
    which: &[usize],
    get: impl Fn(&'a crate::Step) -> I,
) -> ([f32; N], [f32; N]) {
    let (mut lo, mut hi) = ([f32::INFINITY; N], [f32::NEG_INFINITY; N]);
    for &e in which {
        for v in episodes[e].steps.iter().flat_map(&get) {
            for k in 0..N {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
    }
    for k in 0..N {
        if lo[k] > hi[k] {
            (lo[k], hi[k]) = (-1.0, 1.0);
        }
    }
    (lo, hi)
}

/// Trains a policy on the robot demos `episodes` with `flows`, writes the EMA weights to
/// `opts.out` (checkpoints and the report next to it) and returns the report.
pub fn train(
    episodes: &[Episode],
    flows: &Flows,
    opts: &Options,
    device: &Device,
) -> Result<Report, TrainError> {
    check_steps(episodes, opts)?;
    let cfg = &opts.model;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let (train_eps, held_eps) = split(episodes.len(), opts.held_out, &mut rng);
    let what = |s: &str| TrainError::candle(s.to_owned());

    // Build once to create the variables, set the normalizers from the data, then build the
    // network that reads them (MinMax takes its scale at construction).
    let vars = TrainableVars::new(opts.seed);
    FlowPolicy::new(cfg, vars.var_builder(DType::F32, device))
        .map_err(what("building the policy"))?;
    let (mut a_lo, mut a_hi) = limits(episodes, &train_eps, |s| s.chunk.iter().flatten());
    // Chunks past an episode's end hold zero motion: keep zero inside the range. A (nearly)
    // constant dimension gets a range of MIN_ACTION_RANGE around its value: MinMax would map
    // it by a shift, and a sample short of -1 would then move up to 2 m or 2 rad in one step.
    for k in 0..ACTION_DIM {
        if k < ACTION_DIM - 1 {
            (a_lo[k], a_hi[k]) = (a_lo[k].min(0.0), a_hi[k].max(0.0));
        }
        if a_hi[k] - a_lo[k] < MIN_ACTION_RANGE {
            let mid = 0.5 * (a_lo[k] + a_hi[k]);
            (a_lo[k], a_hi[k]) = (mid - MIN_ACTION_RANGE / 2.0, mid + MIN_ACTION_RANGE / 2.0);
        }
    }
    let (p_lo, p_hi) = limits(episodes, &train_eps, |s| s.proprio.as_ref());
    let named: HashMap<String, _> = vars.vars().into_iter().collect();
    for (name, v) in [
        ("normalizer.action.min", &a_lo[..]),
        ("normalizer.action.max", &a_hi[..]),
        ("normalizer.proprio.min", &p_lo[..]),
        ("normalizer.proprio.max", &p_hi[..]),
    ] {
        let t = Tensor::new(v, device).map_err(what("normalizer"))?;
        named[name]
            .set(&t)
            .map_err(what("setting the normalizer"))?;
    }
    if let Some(path) = &opts.dinov2 {
        load_dinov2(path, &named, device)?;
    } else if cfg.freeze_vit {
        return Err(TrainError::Option {
            flag: "--dinov2",
            value: String::new(),
            reason: "this preset keeps a frozen pretrained DINOv2: pass its weights (dinov2_vits14 as safetensors)".into(),
        });
    }
    let net = FlowPolicy::new(cfg, vars.var_builder(DType::F32, device))
        .map_err(what("building the policy"))?;
    let trained: Vec<(String, _)> = vars
        .vars()
        .into_iter()
        .filter(|(n, _)| {
            !n.starts_with("normalizer.")
                && !(cfg.freeze_vit && n.starts_with("obs_encoder.dinov2."))
        })
        .collect();
    let mut ema = Ema::new(&trained).map_err(what("EMA"))?;
    let params = trained.iter().map(|(_, v)| v.clone()).collect();
    let mut trainer = Trainer::new(params, opts.lr, opts.weight_decay, opts.steps)
        .map_err(what("setting up AdamW"))?;
    let ddpm =
        Scheduler::new(&scheduler::Config::ddpm()).map_err(|e| TrainError::Data(e.to_string()))?;
    let data = Data {
        episodes,
        flows,
        cfg,
        px: opts.image_px,
        flow_hw: opts.flow_hw,
        device: device.clone(),
    };
    let samples = planned_steps(episodes, &train_eps);
    let n_train = samples.len();
    let mut batches = Batches::new(samples);
    let mut progress = Progress::new("policy", opts.steps);
    progress.note(&format!(
        "training the policy ({:?} flow) on {} episodes ({n_train} samples), {} held out; {} steps of {}",
        opts.flow,
        train_eps.len(),
        held_eps.len(),
        opts.steps,
        opts.batch
    ));
    let started = Instant::now();
    for step in 0..opts.steps {
        let at = batches.next(opts.batch, &mut rng);
        let (obs, actions) = data.batch(&at)?;
        let loss = net
            .loss(&obs, &actions, &ddpm, &mut rng)
            .map_err(what(&format!("policy step {step}")))?;
        let lr = trainer
            .step(&loss)
            .map_err(what(&format!("policy step {step}")))?;
        ema.update().map_err(what("EMA"))?;
        let value = f64::from(loss.to_scalar::<f32>().map_err(what("loss"))?);
        progress.step(step, value, lr)?;
        if let Some(path) = progress.checkpoint(step, opts.checkpoint_every, &opts.out) {
            weights::save(&saved_tensors(&vars, &ema, opts, device)?, path)?;
        }
    }
    progress.finish();
    let seconds = started.elapsed().as_secs_f64();
    let tensors = saved_tensors(&vars, &ema, opts, device)?;
    weights::save(&tensors, &opts.out)?;
    let held_out = if held_eps.is_empty() {
        None
    } else {
        let ckpt = Checkpoint::from_tensors(&opts.out, tensors);
        let ema_net = ckpt.build(DType::F32, |vb| FlowPolicy::new(cfg, vb))?;
        Some(evaluate(&ema_net, &data, &held_eps, opts, &ddpm)?)
    };
    let report = Report {
        run: Run::new(
            &opts.out,
            (opts.seed, opts.batch),
            (train_eps.len(), n_train),
            seconds,
            progress.losses(),
        ),
        flow: opts.flow,
        action_min: a_lo.to_vec(),
        action_max: a_hi.to_vec(),
        held_out,
    };
    write_json(&sibling(&opts.out, ".report.json"), &report)?;
    Ok(report)
}

/// Every variable, the trained ones as their EMA; for BC-0 the flow encoder folded (module doc).
fn saved_tensors(
    vars: &TrainableVars,
    ema: &Ema,
    opts: &Options,
    device: &Device,
) -> Result<HashMap<String, Tensor>, TrainError> {
    let mut tensors: HashMap<String, Tensor> = vars
        .vars()
        .into_iter()
        .map(|(n, v)| (n, v.as_tensor().clone()))
        .collect();
    tensors.extend(ema.tensors());
    if opts.flow != FlowSource::None {
        return Ok(tensors);
    }
    let cfg = &opts.model;
    let what = || TrainError::candle("folding the flow encoder of BC-0");
    let net = Checkpoint::from_tensors(&opts.out, tensors.clone())
        .build(DType::F32, |vb| FlowPolicy::new(cfg, vb))?;
    let steps_dim = cfg.global_cond_dim() - cfg.flow.out_dim;
    let (fh, fw) = opts.flow_hw;
    let zero_steps = Tensor::zeros((1, steps_dim), DType::F32, device).map_err(what())?;
    let zero_flow = Tensor::zeros((1, cfg.flow.h_f, fh, fw), DType::F32, device).map_err(what())?;
    let bias = net
        .condition(&zero_steps, &zero_flow)
        .and_then(|c| c.narrow(1, steps_dim, cfg.flow.out_dim)?.squeeze(0))
        .map_err(what())?;
    let proj = "obs_encoder.flow_encoder.proj";
    let weight = tensors[&format!("{proj}.weight")]
        .zeros_like()
        .map_err(what())?;
    tensors.insert(format!("{proj}.weight"), weight);
    tensors.insert(format!("{proj}.bias"), bias);
    Ok(tensors)
}

/// Copies pretrained DINOv2 tensors (official names) into the policy's `obs_encoder.dinov2.*`.
fn load_dinov2(
    path: &Path,
    vars: &HashMap<String, candle_core::Var>,
    device: &Device,
) -> Result<(), TrainError> {
    let file = candle_core::safetensors::load(path, device).map_err(|source| {
        TrainError::Weights(weights::WeightsError::Read {
            path: path.to_owned(),
            source,
        })
    })?;
    for (name, var) in vars {
        let Some(short) = name.strip_prefix("obs_encoder.dinov2.") else {
            continue;
        };
        let t = file.get(short).ok_or_else(|| {
            TrainError::Data(format!(
                "--dinov2 {}: no tensor `{short}` (shape {:?}); pass DINOv2 ViT-S/14 weights with their official names",
                path.display(),
                var.dims()
            ))
        })?;
        var.set(t).map_err(|e| {
            TrainError::Data(format!(
                "--dinov2 {}: `{short}` is {:?}, the policy's ViT expects {:?}: {e}",
                path.display(),
                t.dims(),
                var.dims()
            ))
        })?;
    }
    Ok(())
}

/// Eq. 13 on the held-out steps and the error of DDIM-sampled actions on up to 64 of them.
fn evaluate(
    net: &FlowPolicy,
    data: &Data,
    held: &[usize],
    opts: &Options,
    ddpm: &Scheduler,
) -> Result<HeldOut, TrainError> {
    let batch = opts.batch;
    let samples = planned_steps(data.episodes, held);
    let what = || TrainError::candle("evaluating the held-out episodes");
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (mut loss, mut n) = (0.0, 0.0);
    for chunk in samples.chunks(batch.max(1)) {
        let (obs, actions) = data.batch(chunk)?;
        let l = net.loss(&obs, &actions, ddpm, &mut rng).map_err(what())?;
        loss += chunk.len() as f64 * f64::from(l.to_scalar::<f32>().map_err(what())?);
        n += chunk.len() as f64;
    }
    let stride = samples.len().div_ceil(64).max(1);
    let picked: Vec<At> = samples.iter().step_by(stride).copied().collect();
    let ddim = Scheduler::new(&opts.sampling).map_err(|e| TrainError::Data(e.to_string()))?;
    let h_e = 4.min(data.cfg.horizon);
    let mut mae = vec![0.0; ACTION_DIM];
    for chunk in picked.chunks(batch.max(1)) {
        let (obs, actions) = data.batch(chunk)?;
        let sampled = net.sample(&obs, &ddim, &mut rng).map_err(what())?;
        let err = (sampled - actions)
            .and_then(|d| d.narrow(1, 0, h_e)?.abs()?.sum((0, 1))?.to_vec1::<f32>())
            .map_err(what())?;
        for (m, e) in mae.iter_mut().zip(err) {
            *m += f64::from(e);
        }
    }
    let count = (picked.len() * h_e).max(1) as f64;
    Ok(HeldOut {
        episodes: held.len(),
        samples: samples.len(),
        diffusion_loss: loss / n.max(1.0),
        sampled: picked.len(),
        action_mae: mae.iter().map(|m| m / count).collect(),
    })
}
