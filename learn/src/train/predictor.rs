//! Training π_f: L_flow (Eq. 8, alpha = 5) on augmented observation windows of demo episodes,
//! AdamW with warm-up and cosine decay, and a held-out report: Table II's Dice and focal losses
//! and the per-timestep IoU of Fig. 10.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use flowrt_models::flow_predictor::{self, FlowPredictor};
use flowrt_models::losses::{ALPHA, flow_loss};
use flowrt_models::metrics::{flow_report, iou_per_timestep};
use flowrt_models::weights::TrainableVars;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::augment::Augment;
use super::optim::Trainer;
use super::progress::Progress;
use super::samples::{At, Batches, every_step, future, observed, split};
use super::{Run, TrainError, sibling, write_json};
use crate::Episode;
use flowrt_infer::model::embed_instruction;

/// How to train.
#[derive(Debug, Clone)]
pub struct Options {
    pub model: flow_predictor::Config,
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
    pub weight_decay: f64,
    pub seed: u64,
    /// Episodes kept out of training for the report.
    pub held_out: usize,
    /// None trains on the frames as they are.
    pub augment: Option<Augment>,
    /// Steps between checkpoints (0: none).
    pub checkpoint_every: usize,
    pub out: PathBuf,
    /// `[predictor] text_encoder` and `seed` of the deployment: the instruction embedding the
    /// predictor will be given there.
    pub text_encoder: String,
    pub instruction_seed: u64,
}

/// The held-out numbers (Table II, Fig. 10).
#[derive(Debug, Clone, Serialize)]
pub struct HeldOut {
    pub episodes: usize,
    pub samples: usize,
    /// 1 - mean Dice coefficient.
    pub dice_loss: f64,
    /// Mean focal loss (Eq. 6).
    pub focal_loss: f64,
    /// L_flow (Eq. 8) and its terms.
    pub l_flow: f64,
    pub l_ff: f64,
    pub l_fc: f64,
    /// IoU of the thresholded prediction per future step (1..=h_f).
    pub iou_per_timestep: Vec<f64>,
}

/// What [`train`] reports (and writes next to the weights).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Its losses are L_flow.
    #[serde(flatten)]
    pub run: Run,
    pub held_out: Option<HeldOut>,
}

/// One batch as tensors: frames (B, h_o, 3, H, W), instructions (B, instr_dim), target masks
/// (B, h_f, h, w).
struct Batch {
    frames: Tensor,
    instr: Tensor,
    target: Tensor,
}

struct Data<'a> {
    episodes: &'a [Episode],
    cfg: &'a flow_predictor::Config,
    instructions: HashMap<String, Tensor>,
    device: Device,
}

impl Data<'_> {
    fn batch(
        &self,
        at: &[At],
        augment: Option<&Augment>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Batch, TrainError> {
        let cfg = self.cfg;
        let (mut frames, mut masks, mut instr) = (Vec::new(), Vec::new(), Vec::new());
        for a in at {
            let steps = &self.episodes[a.episode].steps;
            let (f0, m0) = (frames.len(), masks.len());
            for k in observed(a.t, cfg.h_o) {
                frames.extend_from_slice(&steps[k].agent);
            }
            for k in future(a.t, cfg.h_f, steps.len()) {
                masks.extend_from_slice(&steps[k].masks[0]);
            }
            if let Some(aug) = augment {
                let d = aug.draw(rng);
                d.frames(&mut frames[f0..], cfg.image_size);
                d.masks(&mut masks[m0..], cfg.mask_size);
            }
            instr.push(self.instructions[&self.episodes[a.episode].meta.instruction].clone());
        }
        let b = at.len();
        let (h, w) = cfg.image_size;
        let (mh, mw) = cfg.mask_size;
        let what = TrainError::candle("assembling a predictor batch");
        Ok(Batch {
            frames: Tensor::from_vec(frames, (b, cfg.h_o, 3, h, w), &self.device).map_err(what)?,
            instr: Tensor::cat(&instr, 0).map_err(TrainError::candle("instruction batch"))?,
            target: Tensor::from_vec(masks, (b, cfg.h_f, mh, mw), &self.device)
                .map_err(TrainError::candle("mask batch"))?,
        })
    }
}

/// Checks that the loaded steps have the sizes `cfg` takes.
fn check_sizes(episodes: &[Episode], cfg: &flow_predictor::Config) -> Result<(), TrainError> {
    let (h, w) = cfg.image_size;
    let (mh, mw) = cfg.mask_size;
    for e in episodes {
        if let Some(s) = e.steps.first()
            && (s.agent.len() != 3 * h * w || s.masks.first().map(Vec::len) != Some(mh * mw))
        {
            return Err(TrainError::Data(format!(
                "{}: steps hold {} agent values and masks of {:?}, the predictor takes 3x{h}x{w} frames and {mh}x{mw} masks: load with the preset's sizes",
                e.meta.path.display(),
                s.agent.len(),
                s.masks.first().map(Vec::len)
            )));
        }
    }
    Ok(())
}

/// Trains a predictor on `episodes`, writes its weights to `opts.out` (and checkpoints and the
/// report next to it), and returns the report.
pub fn train(episodes: &[Episode], opts: &Options, device: &Device) -> Result<Report, TrainError> {
    let cfg = &opts.model;
    check_sizes(episodes, cfg)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let (train_eps, held_eps) = split(episodes.len(), opts.held_out, &mut rng);
    let mut instructions = HashMap::new();
    for e in episodes {
        if !instructions.contains_key(&e.meta.instruction) {
            let t = embed_instruction(
                &opts.text_encoder,
                &e.meta.instruction,
                opts.instruction_seed,
                cfg.instr_dim,
                device,
            )?;
            instructions.insert(e.meta.instruction.clone(), t);
        }
    }
    let data = Data {
        episodes,
        cfg,
        instructions,
        device: device.clone(),
    };
    let train_samples = every_step(episodes, &train_eps);
    if train_samples.is_empty() {
        return Err(TrainError::Data("the demo episodes have no steps".into()));
    }
    let n_train = train_samples.len();

    let vars = TrainableVars::new(opts.seed);
    let net = FlowPredictor::new(cfg, vars.var_builder(DType::F32, device))
        .map_err(TrainError::candle("building the predictor"))?;
    let params: Vec<_> = vars.vars().into_iter().map(|(_, v)| v).collect();
    let mut trainer = Trainer::new(params, opts.lr, opts.weight_decay, opts.steps)
        .map_err(TrainError::candle("setting up AdamW"))?;
    let mut batches = Batches::new(train_samples);
    let mut progress = Progress::new("predictor", opts.steps);
    progress.note(&format!(
        "training the predictor on {} episodes ({n_train} samples), {} held out; {} steps of {}",
        train_eps.len(),
        held_eps.len(),
        opts.steps,
        opts.batch
    ));
    let started = Instant::now();
    for step in 0..opts.steps {
        let at = batches.next(opts.batch, &mut rng);
        let b = data.batch(&at, opts.augment.as_ref(), &mut rng)?;
        let what = || TrainError::candle(format!("predictor step {step}"));
        let logits = net.predict(&b.frames, &b.instr).map_err(what())?;
        let loss = flow_loss(&logits, &b.target, ALPHA).map_err(what())?.total;
        let lr = trainer.step(&loss).map_err(what())?;
        let value = f64::from(loss.to_scalar::<f32>().map_err(what())?);
        progress.step(step, value, lr)?;
        if let Some(path) = progress.checkpoint(step, opts.checkpoint_every, &opts.out) {
            vars.save(path)?;
        }
    }
    progress.finish();
    let seconds = started.elapsed().as_secs_f64();
    vars.save(&opts.out)?;
    let held_out = if held_eps.is_empty() {
        None
    } else {
        Some(evaluate(&net, &data, &held_eps, opts.batch)?)
    };
    let report = Report {
        run: Run::new(
            &opts.out,
            (opts.seed, opts.batch),
            (train_eps.len(), n_train),
            seconds,
            progress.losses(),
        ),
        held_out,
    };
    write_json(&sibling(&opts.out, ".report.json"), &report)?;
    Ok(report)
}

/// Table II's losses and Fig. 10's IoU over every step of the held-out episodes, unaugmented.
fn evaluate(
    net: &FlowPredictor,
    data: &Data,
    held: &[usize],
    batch: usize,
) -> Result<HeldOut, TrainError> {
    let samples = every_step(data.episodes, held);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (mut n, mut dice, mut focal, mut l_flow, mut l_ff, mut l_fc) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut iou = vec![0.0; data.cfg.h_f];
    let what = || TrainError::candle("evaluating the held-out episodes");
    let scalar = |t: &Tensor| -> Result<f64, TrainError> {
        Ok(f64::from(t.to_scalar::<f32>().map_err(what())?))
    };
    for chunk in samples.chunks(batch.max(1)) {
        let b = data.batch(chunk, None, &mut rng)?;
        let logits = net.predict(&b.frames, &b.instr).map_err(what())?;
        let k = chunk.len() as f64;
        let r = flow_report(&logits, &b.target).map_err(what())?;
        let l = flow_loss(&logits, &b.target, ALPHA).map_err(what())?;
        dice += k * r.dice;
        focal += k * r.focal;
        l_flow += k * scalar(&l.total)?;
        l_ff += k * scalar(&l.frame)?;
        l_fc += k * scalar(&l.combined)?;
        for (acc, v) in iou
            .iter_mut()
            .zip(iou_per_timestep(&logits, &b.target).map_err(what())?)
        {
            *acc += k * v;
        }
        n += k;
    }
    Ok(HeldOut {
        episodes: held.len(),
        samples: samples.len(),
        dice_loss: 1.0 - dice / n,
        focal_loss: focal / n,
        l_flow: l_flow / n,
        l_ff: l_ff / n,
        l_fc: l_fc / n,
        iou_per_timestep: iou.iter().map(|v| v / n).collect(),
    })
}
