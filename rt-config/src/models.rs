//! `[predictor]` and `[policy]`: the two learned models and how they are served.

use serde::Serialize;

use crate::reader::{Choice, Reader, Section};

/// Model size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Small enough for 2 CPU cores.
    Tiny,
    /// The paper's sizes (a GPU deployment).
    Paper,
}
impl Choice for Preset {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("tiny", Preset::Tiny), ("paper", Preset::Paper)];
}

/// What the predictor publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FlowOutput {
    /// Masks thresholded at `threshold`.
    Binary,
    /// Probabilities scaled to 0..=255.
    Probability,
}
impl Choice for FlowOutput {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("binary", FlowOutput::Binary),
        ("probability", FlowOutput::Probability),
    ];
}

/// When inference runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Trigger {
    /// On each `infer/request` of the servo.
    Request,
    /// Back to back, as fast as it goes.
    Continuous,
}
impl Choice for Trigger {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("request", Trigger::Request),
        ("continuous", Trigger::Continuous),
    ];
}

/// What the policy does when the flow for an observation misses its deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FlowTimeout {
    /// Use the newest flow there is.
    Proceed,
    /// Skip this request (the servo handles it as late).
    Skip,
}
impl Choice for FlowTimeout {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("proceed", FlowTimeout::Proceed),
        ("skip", FlowTimeout::Skip),
    ];
}

/// Which process answers the servo's inference requests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PolicyBackend {
    /// flowrt-policy, started by `flowrt up`.
    Rust,
    /// A node of the user's own on the bus (e.g. python/examples/policy_node.py); `flowrt up`
    /// does not start flowrt-policy.
    External,
}
impl Choice for PolicyBackend {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("rust", PolicyBackend::Rust),
        ("external", PolicyBackend::External),
    ];
}

/// Settings both models share.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelCommon {
    /// Size preset.
    pub preset: Preset,
    /// A safetensors file, or "random" for a seeded random initialisation. A relative path is
    /// relative to the directory of the file that names it (the embedded default's is `config/`
    /// of the source tree flowrt was built from), so a configuration works from any directory.
    pub weights: String,
    /// Seed of the random initialisation and of sampling.
    pub seed: u64,
    /// "cpu", or "cuda:N" where built with CUDA.
    pub device: String,
    /// When inference runs.
    pub trigger: Trigger,
}

impl ModelCommon {
    fn read(r: &mut Reader<'_>, seed: u64) -> Self {
        let device = r.string("device", "cpu", true);
        if device != "cpu"
            && !device
                .strip_prefix("cuda:")
                .is_some_and(|n| n.parse::<u32>().is_ok())
        {
            r.problem(
                "device",
                Some(&toml::Value::String(device.clone())),
                "must be \"cpu\" or \"cuda:N\"",
            );
        }
        Self {
            preset: r.choice("preset", Preset::Tiny),
            weights: r.string("weights", "random", true),
            seed: r.uint("seed", seed, 0..=u64::from(u32::MAX)),
            device,
            trigger: r.choice("trigger", Trigger::Request),
        }
    }

    /// Whether the weights are a seeded random initialisation rather than a file.
    pub fn random_weights(&self) -> bool {
        self.weights == "random"
    }

    /// Makes a relative weights path relative to `dir` instead of the working directory.
    pub(crate) fn resolve_weights(&mut self, dir: &std::path::Path) {
        if !self.random_weights() && std::path::Path::new(&self.weights).is_relative() {
            self.weights = dir.join(&self.weights).display().to_string();
        }
    }
}

/// `[predictor]`: the object-flow predictor pi_f.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Predictor {
    /// Shared model settings.
    #[serde(flatten)]
    pub model: ModelCommon,
    /// The task instruction, encoded once at start-up.
    pub instruction: String,
    /// What encodes the instruction: "seeded" (a random embedding drawn from the text and `seed`,
    /// a stand-in for BERT that lets the tiny preset run without a language model), a directory
    /// holding a BERT (`config.json`, `tokenizer.json`, `model.safetensors`), or a `.safetensors`
    /// table of precomputed embeddings named by instruction text.
    pub text_encoder: String,
    /// Binary masks or probabilities.
    pub output: FlowOutput,
    /// Threshold of binary masks.
    pub threshold: f64,
}

impl Section for Predictor {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            model: ModelCommon::read(r, 0),
            instruction: r.string(
                "instruction",
                "push the black box to the left red point",
                true,
            ),
            text_encoder: r.string("text_encoder", "seeded", true),
            output: r.choice("output", FlowOutput::Binary),
            threshold: r.float("threshold", 0.5, 0.0..=1.0),
        }
    }
}

/// `[policy]`: the flow-conditioned diffusion policy pi_g.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Policy {
    /// Who runs the policy: flowrt-policy, or an external (Python) node.
    pub backend: PolicyBackend,
    /// Shared model settings.
    #[serde(flatten)]
    pub model: ModelCommon,
    /// DDIM denoising steps at inference.
    pub ddim_steps: u32,
    /// DDIM's eta: 0 is the deterministic sampler, 1 adds DDPM's posterior noise at every step.
    /// The tiny policies trained here sample closer to their demos with 1 (held-out
    /// first-4-action error 3.95 mm against 5.04 mm at 10 steps, and chunks as smooth as the
    /// demos' instead of twice as rough): an under-trained noise model leaves its error in a
    /// deterministic sample, the fresh noise washes it out.
    pub ddim_eta: f64,
    /// How long to wait for the flow of an observation, ms.
    pub flow_deadline_ms: f64,
    /// What to do when it does not come.
    pub on_flow_timeout: FlowTimeout,
}

impl Section for Policy {
    fn read(r: &mut Reader<'_>) -> Self {
        Self {
            backend: r.choice("backend", PolicyBackend::Rust),
            model: ModelCommon::read(r, 1),
            ddim_steps: r.uint("ddim_steps", 10, 1..=100) as u32,
            ddim_eta: r.float("ddim_eta", 1.0, 0.0..=1.0),
            flow_deadline_ms: r.float("flow_deadline_ms", 200.0, 0.0..=10_000.0),
            on_flow_timeout: r.choice("on_flow_timeout", FlowTimeout::Proceed),
        }
    }
}
