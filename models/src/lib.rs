//! flowrt-models: the object-flow predictor π_f and the flow-conditioned diffusion policy π_g in
//! candle, with the paper's losses and metrics and diffusers-exact schedulers. No IPC here.
//!
//! # What the inference services call
//!
//! ```text
//! // start-up
//! let ckpt = weights::Checkpoint::load(path, &device)?;            // or weights::seeded(seed, ..)
//! let predictor = ckpt.build(DType::F32, |vb| FlowPredictor::new(&flow_predictor::Config::tiny(), vb))?;
//! let instr = InstructionEncoder::from_bert_dir(dir, &device)?      // or ::from_table(file, ..)
//!     .embed("push the black jello box to the left red point")?;    // (1, instr_dim), once
//! let policy = ckpt.build(DType::F32, |vb| FlowPolicy::new(&policy::Config::tiny(), vb))?;
//! let ddim = Scheduler::new(&scheduler::Config::ddim(10))?;
//!
//! // each request
//! let logits = predictor.predict(&frames, &instr)?;   // (B, h_o, 3, H, W) normalised -> (B, h_f, h, w)
//! let obs = PolicyObs { agent, hand, proprio, flow: sigmoid(&logits)? };
//! let actions = policy.sample(&obs, &ddim, &mut rng)?; // (B, h_a, 7) raw delta pose + gripper
//! ```
//!
//! Models follow candle-transformers' layout: a `Config` with presets (`tiny` for two CPU cores,
//! `paper` for the real sizes), `Model::new(&cfg, vb)` with `vb.pp(..)` mirroring the checkpoint's
//! names, and `forward`. Forward passes record gradients when their inputs or weights do (see
//! [`layer_norm`], [`conv1d`], [`conv_transpose`]), so the same models train.

pub mod activation;
pub mod attention;
pub mod conv1d;
pub mod conv_transpose;
pub mod dinov2;
pub mod flow_cnn;
pub mod flow_predictor;
pub mod instruction;
pub mod layer_norm;
pub mod losses;
pub mod metrics;
pub mod normalizer;
pub mod policy;
pub mod rng;
pub mod scheduler;
pub mod unet1d;
pub mod vit_block;
pub mod weights;

/// The largest absolute difference between two tensors of the same shape, for unit tests.
#[cfg(test)]
pub(crate) fn max_abs_diff(a: &candle_core::Tensor, b: &candle_core::Tensor) -> f64 {
    (a - b)
        .and_then(|d| {
            d.abs()?
                .flatten_all()?
                .max(0)?
                .to_dtype(candle_core::DType::F64)
        })
        .and_then(|m| m.to_scalar::<f64>())
        .expect("tensors of the same shape")
}
