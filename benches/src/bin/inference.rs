//! Inference benchmark: CPU latency of one flow-predictor forward, one full policy sample (both
//! views through DINOv2, the flow CNN, the proprio MLP, then DDIM) and one UNet call, for the
//! `tiny` or `paper` preset, with seeded random weights and the shapes the services use.
//! `models/reference/reference.py --time` measures the same architectures in PyTorch;
//! docs/performance-inference.md puts the two side by side.
//!
//! `cargo run --release -p flowrt-benches --bin inference -- --preset tiny --json inference.json`

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use candle_core::{DType, Device, Tensor};
use clap::{Parser, ValueEnum};
use flowrt_benches::{Percentiles, latency_histogram};
use flowrt_models::flow_predictor::{self, FlowPredictor};
use flowrt_models::policy::{self, FlowPolicy, PolicyObs};
use flowrt_models::scheduler::{self, Scheduler};
use flowrt_models::unet1d::ConditionalUnet1D;
use flowrt_models::weights::seeded;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Untimed calls before measuring (the first forward pass allocates).
const WARMUP: usize = 2;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
enum Preset {
    Tiny,
    Paper,
}

#[derive(Debug, Parser)]
#[command(about = "CPU inference latency of flowrt-models (predictor, policy sample, UNet call)")]
struct Args {
    #[arg(long, value_enum, default_value_t = Preset::Tiny)]
    preset: Preset,
    /// Write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Timed calls of each (default: 50 tiny, 5 paper).
    #[arg(long)]
    samples: Option<usize>,
    /// DDIM denoising steps of a policy sample (`policy.ddim_steps`).
    #[arg(long, default_value_t = 10)]
    ddim_steps: usize,
}

#[derive(Debug, Serialize)]
struct Tail {
    p50: f64,
    p99: f64,
}

#[derive(Debug, Serialize)]
struct Median {
    p50: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    preset: Preset,
    predictor_ms: Tail,
    policy_ms: Tail,
    unet_call_ms: Median,
    ddim_steps: usize,
    threads: usize,
}

/// Percentiles in ms of `samples` timed calls of `f` after [`WARMUP`] untimed ones.
fn time(samples: usize, mut f: impl FnMut() -> Result<()>) -> Result<Percentiles> {
    for _ in 0..WARMUP {
        f()?;
    }
    let mut h = latency_histogram();
    for _ in 0..samples {
        let t0 = Instant::now();
        f()?;
        h.record(t0.elapsed().as_nanos() as u64)
            .context("recording a latency")?;
    }
    Ok(Percentiles::of(&h))
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

fn main() -> Result<()> {
    let args = Args::parse();
    let dev = Device::Cpu;
    // DINOv2 takes the preset's training size, as flowrt-policy feeds it.
    let (pred_cfg, pol_cfg, image_px, default_samples) = match args.preset {
        Preset::Tiny => (
            flow_predictor::Config::tiny(),
            policy::Config::tiny(),
            56,
            50,
        ),
        Preset::Paper => (
            flow_predictor::Config::paper(),
            policy::Config::paper(),
            224,
            5,
        ),
    };
    let samples = args.samples.unwrap_or(default_samples).max(1);
    let zeros = |shape: &[usize]| Tensor::zeros(shape, DType::F32, &dev);

    let predictor = FlowPredictor::new(&pred_cfg, seeded(0, DType::F32, &dev))?;
    let (h, w) = pred_cfg.image_size;
    let frames = zeros(&[1, pred_cfg.h_o, 3, h, w])?;
    let instr = zeros(&[1, pred_cfg.instr_dim])?;
    let predictor_ms = time(samples, || {
        predictor.predict(&frames, &instr)?;
        Ok(())
    })?;

    let policy = FlowPolicy::new(&pol_cfg, seeded(1, DType::F32, &dev))?;
    let (mh, mw) = pred_cfg.mask_size;
    let obs = PolicyObs {
        agent: zeros(&[1, pol_cfg.h_o, 3, image_px, image_px])?,
        hand: zeros(&[1, pol_cfg.h_o, 3, image_px, image_px])?,
        proprio: zeros(&[1, pol_cfg.h_o, pol_cfg.proprio_dim])?,
        flow: zeros(&[1, pol_cfg.flow.h_f, mh, mw])?,
    };
    let ddim = Scheduler::new(&scheduler::Config::ddim(args.ddim_steps))?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let policy_ms = time(samples, || {
        policy.sample(&obs, &ddim, &mut rng)?;
        Ok(())
    })?;

    let unet = ConditionalUnet1D::new(&pol_cfg.unet, seeded(2, DType::F32, &dev))?;
    let x = zeros(&[1, pol_cfg.horizon, pol_cfg.action_dim])?;
    let t = Tensor::full(50f32, 1, &dev)?;
    let cond = zeros(&[1, pol_cfg.global_cond_dim()])?;
    let unet_ms = time(samples.max(10), || {
        unet.forward(&x, &t, &cond)?;
        Ok(())
    })?;

    let report = Report {
        preset: args.preset,
        predictor_ms: Tail {
            p50: ms(predictor_ms.p50_ns),
            p99: ms(predictor_ms.p99_ns),
        },
        policy_ms: Tail {
            p50: ms(policy_ms.p50_ns),
            p99: ms(policy_ms.p99_ns),
        },
        unet_call_ms: Median {
            p50: ms(unet_ms.p50_ns),
        },
        ddim_steps: args.ddim_steps,
        threads: candle_core::utils::get_num_threads(),
    };
    let text = serde_json::to_string(&report)?;
    println!("{text}");
    if let Some(path) = &args.json {
        std::fs::write(path, &text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
