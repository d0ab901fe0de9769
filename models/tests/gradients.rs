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

/// AdamW at lr 1e-3 over every variable of `vars`.
fn adamw(vars: &TrainableVars) -> candle_nn::AdamW {
    use candle_nn::Optimizer;
    let params = vars.vars().into_iter().map(|(_, v)| v).collect();
    let lr = candle_nn::ParamsAdamW {
        lr: 1e-3,
        ..Default::default()
    };
    candle_nn::AdamW::new(params, lr).unwrap()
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
    use candle_nn::Optimizer;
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
    let mut opt = adamw(&vars);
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

/// The UNet learns ε-prediction on one fixed chunk: with candle's conv1d gradients (wrong, see
/// `flowrt_models::conv1d`) the loss stayed above 1.2 after 300 steps, worse than predicting 0.
#[test]
fn adamw_teaches_the_unet_to_predict_the_noise_of_one_chunk() {
    use candle_nn::Optimizer;
    use flowrt_models::unet1d::{ConditionalUnet1D, Config};
    use rand::Rng;
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let vars = TrainableVars::new(0);
    let net =
        ConditionalUnet1D::new(&Config::tiny(7, 16), vars.var_builder(DType::F32, &dev)).unwrap();
    let mut opt = adamw(&vars);
    let ddpm = Scheduler::new(&scheduler::Config::ddpm()).unwrap();
    let b = 16;
    let x0 = (randn(&mut rng, (1, 16, 7), &dev).unwrap() * 0.5)
        .unwrap()
        .clamp(-1f32, 1f32)
        .unwrap()
        .repeat((b, 1, 1))
        .unwrap();
    let cond = Tensor::zeros((b, 16), DType::F32, &dev).unwrap();
    let mut losses = Vec::new();
    for _ in 0..200 {
        let noise = randn(&mut rng, x0.shape(), &dev).unwrap();
        let t: Vec<usize> = (0..b).map(|_| rng.random_range(0..100)).collect();
        let noisy = ddpm.add_noise(&x0, &noise, &t).unwrap();
        let ts =
            Tensor::from_vec(t.iter().map(|&t| t as f32).collect::<Vec<_>>(), b, &dev).unwrap();
        let pred = net.forward(&noisy, &ts, &cond).unwrap();
        let loss = (pred - noise).unwrap().sqr().unwrap().mean_all().unwrap();
        losses.push(loss.to_scalar::<f32>().unwrap());
        opt.backward_step(&loss).unwrap();
    }
    let last: f32 = losses[180..].iter().sum::<f32>() / 20.0;
    assert!(last < 0.3, "ε-prediction loss {} -> {last}", losses[0]);
}
