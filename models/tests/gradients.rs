//! Training readiness: one loss step gives every trainable parameter a non-zero gradient (fused
//! LayerNorm, softmax and ConvTranspose1d would each leave some without one), and the frozen
//! DINOv2 none.

use candle_core::{DType, Device, Tensor};
use flowrt_models::flow_predictor::{self, FlowPredictor};
use flowrt_models::losses::{ALPHA, flow_loss};
use flowrt_models::policy::{self, FlowPolicy, PolicyObs};
use flowrt_models::rng::randn;
use flowrt_models::scheduler::{self, Scheduler};
use flowrt_models::weights::TrainableVars;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn grad_norm(grads: &candle_core::backprop::GradStore, t: &Tensor) -> f64 {
    grads.get(t).map_or(0.0, |g| {
        g.abs()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap() as f64
    })
}

#[test]
fn every_policy_parameter_gets_a_gradient_and_dinov2_none() {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let cfg = policy::Config {
        horizon: 8,
        freeze_vit: true,
        ..policy::Config::tiny()
    };
    let vars = TrainableVars::new(2);
    let policy = FlowPolicy::new(&cfg, vars.var_builder(DType::F32, &dev)).unwrap();
    let px = cfg.vit.img_size;
    let obs = PolicyObs {
        agent: randn(&mut rng, (2, cfg.h_o, 3, px, px), &dev).unwrap(),
        hand: randn(&mut rng, (2, cfg.h_o, 3, px, px), &dev).unwrap(),
        proprio: randn(&mut rng, (2, cfg.h_o, cfg.proprio_dim), &dev).unwrap(),
        flow: candle_nn::ops::sigmoid(&randn(&mut rng, (2, cfg.flow.h_f, 16, 16), &dev).unwrap())
            .unwrap(),
    };
    let actions = randn(&mut rng, (2, cfg.horizon, cfg.action_dim), &dev).unwrap();
    let s = Scheduler::new(&scheduler::Config::ddpm()).unwrap();
    let loss = policy.loss(&obs, &actions, &s, &mut rng).unwrap();
    assert!(loss.to_scalar::<f32>().unwrap().is_finite());
    let grads = loss.backward().unwrap();
    let mut trainable = 0;
    for (name, var) in vars.vars() {
        let g = grad_norm(&grads, var.as_tensor());
        if name.starts_with("obs_encoder.dinov2.") || name.starts_with("normalizer.") {
            assert_eq!(g, 0.0, "{name} is frozen but got a gradient");
        } else {
            assert!(g > 0.0 && g.is_finite(), "{name} got gradient norm {g}");
            trainable += 1;
        }
    }
    // Every UNet up level has its transposed convolution.
    assert!(
        vars.vars()
            .iter()
            .any(|(n, _)| n == "model.up_modules.1.2.conv.weight")
    );
    assert!(trainable > 100, "{trainable} trainable tensors");
}

#[test]
fn a_few_adamw_steps_lower_the_flow_loss_on_a_fixed_batch() {
    use candle_nn::{AdamW, Optimizer, ParamsAdamW};
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let cfg = flow_predictor::Config {
        h_f: 4,
        depth: 1,
        ..flow_predictor::Config::tiny()
    };
    let vars = TrainableVars::new(6);
    let model = FlowPredictor::new(&cfg, vars.var_builder(DType::F32, &dev)).unwrap();
    let (h, w) = cfg.image_size;
    let frames = randn(&mut rng, (1, cfg.h_o, 3, h, w), &dev).unwrap();
    let instr = randn(&mut rng, (1, cfg.instr_dim), &dev).unwrap();
    let (mh, mw) = cfg.mask_size;
    let target = randn(&mut rng, (1, cfg.h_f, mh, mw), &dev)
        .unwrap()
        .gt(0.0)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap();
    let params = vars.vars().into_iter().map(|(_, v)| v).collect();
    let mut opt = AdamW::new(
        params,
        ParamsAdamW {
            lr: 1e-3,
            ..Default::default()
        },
    )
    .unwrap();
    let loss = || {
        flow_loss(&model.predict(&frames, &instr).unwrap(), &target, ALPHA)
            .unwrap()
            .total
    };
    let first = loss().to_scalar::<f32>().unwrap();
    for _ in 0..5 {
        opt.backward_step(&loss()).unwrap();
    }
    let last = loss().to_scalar::<f32>().unwrap();
    assert!(last < first, "loss went from {first} to {last}");
}

#[test]
fn every_predictor_parameter_gets_a_gradient() {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cfg = flow_predictor::Config {
        h_f: 4,
        ..flow_predictor::Config::tiny()
    };
    let vars = TrainableVars::new(4);
    let model = FlowPredictor::new(&cfg, vars.var_builder(DType::F32, &dev)).unwrap();
    let (h, w) = cfg.image_size;
    let frames = randn(&mut rng, (2, cfg.h_o, 3, h, w), &dev).unwrap();
    let instr = randn(&mut rng, (2, cfg.instr_dim), &dev).unwrap();
    let (mh, mw) = cfg.mask_size;
    let target = randn(&mut rng, (2, cfg.h_f, mh, mw), &dev)
        .unwrap()
        .gt(0.5)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap();
    let loss = flow_loss(&model.predict(&frames, &instr).unwrap(), &target, ALPHA).unwrap();
    let grads = loss.total.backward().unwrap();
    for (name, var) in vars.vars() {
        let g = grad_norm(&grads, var.as_tensor());
        assert!(g > 0.0 && g.is_finite(), "{name} got gradient norm {g}");
    }
}
