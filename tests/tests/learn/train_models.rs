//! `flowrt train`'s library on small synthetic episodes (a box sliding across the table, its mask,
//! a steady push): a few steps lower the loss, the same seed gives the same weights, the
//! checkpoints load in flowrt-predictor's and flowrt-policy's model construction unchanged, and
//! BC-0's saved policy ignores the flow it is given.

use std::path::Path;

use candle_core::{DType, Device};
use flowrt_infer::preprocess::{MEAN, STD};
use flowrt_learn::train::augment::Augment;
use flowrt_learn::train::policy::{self, FlowSource, Flows};
use flowrt_learn::train::predictor;
use flowrt_learn::{Embodiment, Episode, EpisodeMeta, Step};
use flowrt_models::{flow_predictor, policy as policy_model};
use flowrt_policy::model::PolicyModel;
use flowrt_predictor::model::FlowModel;

const STEPS: usize = 14;

/// A normalised (3, px, px) frame: grey table, a dark box of side px/4 at column `x` (0..1).
fn frame(px: usize, x: f32) -> Vec<f32> {
    let side = px / 4;
    let x0 = ((px - side) as f32 * x) as usize;
    let mut out = Vec::with_capacity(3 * px * px);
    for c in 0..3 {
        for r in 0..px {
            for col in 0..px {
                let in_box = (px / 2..px / 2 + side).contains(&r) && (x0..x0 + side).contains(&col);
                let v = if in_box { 0.05 } else { 0.6 };
                out.push((v - MEAN[c]) / STD[c]);
            }
        }
    }
    out
}

/// The box's mask at (side, side).
fn mask(side: usize, x: f32) -> Vec<f32> {
    let b = side / 4;
    let x0 = ((side - b) as f32 * x) as usize;
    (0..side * side)
        .map(|i| {
            let (r, c) = (i / side, i % side);
            f32::from((side / 2..side / 2 + b).contains(&r) && (x0..x0 + b).contains(&c))
        })
        .collect()
}

/// Episodes whose agent view is `agent_px` wide (plus a hand view of `hand_px`) and masks 48x48.
fn episodes(n: usize, agent_px: usize, hand_px: Option<usize>) -> Vec<Episode> {
    (0..n)
        .map(|e| {
            let start = 0.1 * e as f32;
            let steps = (0..STEPS)
                .map(|t| {
                    let x = start + 0.04 * t as f32;
                    Step {
                        t_unix_ns: t as u64 * 100_000_000,
                        agent: frame(agent_px, x),
                        hand: hand_px.map(|px| frame(px, 1.0 - x)),
                        masks: vec![mask(48, x)],
                        proprio: Some([0.1 + 0.004 * t as f32, -0.5, 0.2, 3.14, 0.0, 0.0, 0.04]),
                        chunk: Some(vec![
                            [0.004, 0.0005 * e as f32, 0.0, 0.0, 0.0, 0.001, 0.04];
                            16
                        ]),
                    }
                })
                .collect();
            Episode {
                meta: EpisodeMeta {
                    path: format!("synthetic-{e}.mcap").into(),
                    task: 1,
                    scenario: "seen".into(),
                    seed: e as u64,
                    embodiment: Embodiment::Robot,
                    behavior: "push".into(),
                    instruction: "push the black box to the left red point".into(),
                    success: true,
                    action_dt_ms: 100.0,
                    h_e: 4,
                    labels: flowrt_learn::meta::Labels::Planned,
                    convention: flowrt_learn::demos::expert::CONVENTION,
                    fault: None,
                },
                steps,
            }
        })
        .collect()
}

fn predictor_options(out: &Path, steps: usize) -> predictor::Options {
    predictor::Options {
        model: flow_predictor::Config::tiny(),
        steps,
        batch: 4,
        lr: 1e-3,
        weight_decay: 1e-4,
        seed: 7,
        held_out: 1,
        augment: Some(Augment::default()),
        checkpoint_every: 0,
        out: out.to_owned(),
        text_encoder: "seeded".into(),
        instruction_seed: 0,
    }
}

fn policy_options(out: &Path, flow: FlowSource, steps: usize) -> policy::Options {
    policy::Options {
        model: policy_model::Config::tiny(),
        image_px: 56,
        flow_hw: (48, 48),
        flow,
        steps,
        batch: 4,
        lr: 1e-3,
        weight_decay: 1e-6,
        seed: 3,
        held_out: 1,
        checkpoint_every: 0,
        out: out.to_owned(),
        dinov2: None,
        sampling: flowrt_models::scheduler::Config::ddim_eta(10, 1.0),
    }
}

/// The embedded deployment with trained weights.
fn deployment(predictor: Option<&Path>, policy: Option<&Path>) -> rt_config::Config {
    let mut cfg = rt_config::Config::embedded();
    cfg.predictor.model.weights = predictor.map_or("random".into(), |p| p.display().to_string());
    cfg.policy.model.weights = policy.map_or("random".into(), |p| p.display().to_string());
    cfg
}

#[test]
fn the_predictor_learns_is_reproducible_and_loads_in_the_service() {
    let dir = tempfile::tempdir().unwrap();
    let data = episodes(3, 96, None);
    let (a, b) = (
        dir.path().join("a.safetensors"),
        dir.path().join("b.safetensors"),
    );
    let report = predictor::train(&data, &predictor_options(&a, 40), &Device::Cpu).unwrap();
    eprintln!("{report:?}");
    assert!(
        report.run.last_loss < 0.9 * report.run.first_loss,
        "L_flow {} -> {}",
        report.run.first_loss,
        report.run.last_loss
    );
    let held = report.held_out.as_ref().expect("one episode held out");
    assert_eq!((held.episodes, held.samples), (1, STEPS));
    assert_eq!(held.iou_per_timestep.len(), 16);
    assert!(held.dice_loss > 0.0 && held.dice_loss < 1.0 && held.focal_loss > 0.0);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("a.report.json")).unwrap())
            .unwrap();
    assert_eq!(
        json["held_out"]["iou_per_timestep"]
            .as_array()
            .unwrap()
            .len(),
        16
    );

    // Reproducibility on short runs: the same seed, the same bytes; another seed, others.
    let (c, d) = (
        dir.path().join("c.safetensors"),
        dir.path().join("d.safetensors"),
    );
    predictor::train(&data, &predictor_options(&b, 4), &Device::Cpu).unwrap();
    predictor::train(&data, &predictor_options(&c, 4), &Device::Cpu).unwrap();
    let mut other = predictor_options(&d, 4);
    other.seed = 8;
    predictor::train(&data, &other, &Device::Cpu).unwrap();
    let bytes = |p: &Path| std::fs::read(p).unwrap();
    assert_eq!(
        bytes(&b),
        bytes(&c),
        "the same seed must give the same weights"
    );
    assert_ne!(bytes(&b), bytes(&d));

    let model = FlowModel::configure(&deployment(Some(&a), None)).unwrap();
    assert_eq!(model.mask_shape(), (16, 48, 48));
}

#[test]
fn the_policy_learns_on_each_flow_and_loads_in_the_service() {
    let dir = tempfile::tempdir().unwrap();
    let data = episodes(3, 56, Some(56));

    let gt = dir.path().join("gt.safetensors");
    let report = policy::train(
        &data,
        &Flows::GroundTruth,
        &policy_options(&gt, FlowSource::GroundTruth, 60),
        &Device::Cpu,
    )
    .unwrap();
    eprintln!("{report:?}");
    assert!(
        report.run.last_loss < 0.85 * report.run.first_loss,
        "Eq. 13 {} -> {}",
        report.run.first_loss,
        report.run.last_loss
    );
    // The normalizer holds the demos' action range (zero motion included).
    assert!((report.action_max[0] - 0.004).abs() < 1e-6 && report.action_min[0] == 0.0);
    assert_eq!(report.held_out.as_ref().unwrap().action_mae.len(), 7);
    PolicyModel::configure(&deployment(None, Some(&gt))).unwrap();

    // Predicted flow: a (briefly) trained predictor's masks, as deployment encodes them.
    let pf = dir.path().join("pf.safetensors");
    predictor::train(
        &episodes(3, 96, None),
        &predictor_options(&pf, 3),
        &Device::Cpu,
    )
    .unwrap();
    let cfg = rt_config::Config::embedded();
    let flows = policy::predicted_flows(
        &episodes(3, 96, None),
        &pf,
        &flow_predictor::Config::tiny(),
        &cfg.predictor,
        &Device::Cpu,
    )
    .unwrap();
    assert_eq!(flows.flows[0].len(), STEPS);
    assert!(flows.flows[0][0].iter().all(|&v| v <= 1), "binary masks");
    let predicted = dir.path().join("predicted.safetensors");
    policy::train(
        &data,
        &Flows::Predicted(flows),
        &policy_options(&predicted, FlowSource::Predicted, 3),
        &Device::Cpu,
    )
    .unwrap();
    PolicyModel::configure(&deployment(Some(&pf), Some(&predicted))).unwrap();

    // BC-0: the saved flow encoder is a constant.
    let bc0 = dir.path().join("bc0.safetensors");
    policy::train(
        &data,
        &Flows::Zero,
        &policy_options(&bc0, FlowSource::None, 3),
        &Device::Cpu,
    )
    .unwrap();
    let tensors = candle_core::safetensors::load(&bc0, &Device::Cpu).unwrap();
    let w = &tensors["obs_encoder.flow_encoder.proj.weight"];
    assert_eq!(
        w.abs()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap(),
        0.0
    );
    let bias = tensors["obs_encoder.flow_encoder.proj.bias"]
        .to_dtype(DType::F32)
        .unwrap();
    assert!(
        bias.abs()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
            > 0.0
    );
    let ckpt = flowrt_models::weights::Checkpoint::load(&bc0, &Device::Cpu).unwrap();
    let cfg = policy_model::Config::tiny();
    let net = ckpt
        .build(DType::F32, |vb| policy_model::FlowPolicy::new(&cfg, vb))
        .unwrap();
    let steps = candle_core::Tensor::zeros(
        (1, cfg.global_cond_dim() - cfg.flow.out_dim),
        DType::F32,
        &Device::Cpu,
    )
    .unwrap();
    let cond = |v: f64| {
        let flow = (candle_core::Tensor::ones((1, 16, 48, 48), DType::F32, &Device::Cpu).unwrap()
            * v)
            .unwrap();
        net.condition(&steps, &flow)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    assert_eq!(cond(0.0), cond(1.0), "BC-0 must not depend on the flow");
}
