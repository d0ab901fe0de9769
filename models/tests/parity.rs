//! Parity of the candle models with the PyTorch reference (models/reference/reference.py):
//! fixtures hold the reference's weights, inputs and outputs; the tolerance is 1e-4 relative.

mod common;

use candle_core::{DType, Device, Tensor};
use common::{fixture_path, load, rel_err};
use flowrt_models::dinov2::{self, DinoV2};
use flowrt_models::losses::{ALPHA, dice, flow_loss, focal};
use flowrt_models::scheduler::{Config, Sampler, Scheduler};
use flowrt_models::unet1d::{self, ConditionalUnet1D};
use flowrt_models::weights::Checkpoint;

const TOL: f64 = 1e-4;

fn check(what: &str, ours: &Tensor, theirs: &Tensor) {
    let err = rel_err(ours, theirs);
    println!("{what}: max relative error {err:.2e}");
    assert!(err < TOL, "{what}: relative error {err:.2e} over {TOL:.0e}");
}

#[test]
fn unet_matches_the_reference_and_its_state_dict_loads_by_name() {
    let cfg = unet1d::Config {
        down_dims: vec![8, 16, 32],
        diffusion_step_embed_dim: 32,
        ..unet1d::Config::paper(7, 24)
    };
    let ckpt = Checkpoint::load(fixture_path("unet_weights.safetensors"), &Device::Cpu).unwrap();
    let unet = ckpt
        .build(DType::F32, |vb| ConditionalUnet1D::new(&cfg, vb))
        .unwrap();
    assert_eq!(
        ckpt.unused(),
        Vec::<String>::new(),
        "reference tensors the model did not load"
    );
    let io = load("unet_io.safetensors");
    let out = unet
        .forward(&io["sample"], &io["timesteps"], &io["global_cond"])
        .unwrap();
    check("unet", &out, &io["out"]);
}

#[test]
fn schedules_and_step_sequences_match_diffusers() {
    let f = load("scheduler.safetensors");
    let s = Scheduler::new(&Config::ddpm()).unwrap();
    let ac = Tensor::new(s.alphas_cumprod(), &Device::Cpu).unwrap();
    // diffusers keeps its schedule in f32: compare at f32 precision.
    check("alphas_cumprod", &ac, &f["alphas_cumprod"]);
    check(
        "betas",
        &Tensor::new(s.betas(), &Device::Cpu).unwrap(),
        &f["betas"],
    );

    let t: Vec<usize> = f["add_noise.t"]
        .to_vec1::<f32>()
        .unwrap()
        .iter()
        .map(|t| *t as usize)
        .collect();
    let noised = s
        .add_noise(&f["add_noise.x0"], &f["add_noise.noise"], &t)
        .unwrap();
    check("add_noise", &noised, &f["add_noise.out"]);

    let ddim = |steps, set_alpha_to_one| Config {
        sampler: Sampler::Ddim {
            eta: 0.0,
            set_alpha_to_one,
        },
        ..Config::ddim(steps)
    };
    let cases = [
        ("ddpm100", Config::ddpm()),
        (
            "ddpm10",
            Config {
                num_inference_steps: 10,
                ..Config::ddpm()
            },
        ),
        ("ddim10", ddim(10, true)),
        ("ddim8_alpha0", ddim(8, false)),
    ];
    for (name, cfg) in cases {
        let s = Scheduler::new(&cfg).unwrap();
        let expect_t: Vec<usize> = f[&format!("{name}.timesteps")]
            .to_vec1::<f32>()
            .unwrap()
            .iter()
            .map(|t| *t as usize)
            .collect();
        assert_eq!(s.timesteps(), expect_t.as_slice(), "{name} timesteps");
        let (eps, noise, samples) = (
            &f[&format!("{name}.eps")],
            &f[&format!("{name}.noise")],
            &f[&format!("{name}.samples")],
        );
        let mut x = f[&format!("{name}.x_T")].clone();
        let mut worst = 0f64;
        for (i, &t) in s.timesteps().iter().enumerate() {
            x = s
                .step_with_noise(&eps.get(i).unwrap(), t, &x, &noise.get(i).unwrap())
                .unwrap();
            worst = worst.max(rel_err(&x, &samples.get(i).unwrap()));
        }
        println!("{name}: worst step relative error {worst:.2e}");
        assert!(worst < TOL, "{name}: relative error {worst:.2e}");
    }
}

#[test]
fn vit_s14_block_matches_dinov2_with_bicubic_position_interpolation() {
    let cfg = dinov2::Config {
        img_size: 112,
        depth: 1,
        ..dinov2::Config::vit_s14()
    };
    let ckpt = Checkpoint::load(fixture_path("vit_weights.safetensors"), &Device::Cpu).unwrap();
    let vit = ckpt.build(DType::F32, |vb| DinoV2::new(&cfg, vb)).unwrap();
    assert_eq!(ckpt.unused(), Vec::<String>::new());
    let io = load("vit_io.safetensors");
    check(
        "vit (6x7 grid from 8x8)",
        &vit.forward(&io["image"]).unwrap(),
        &io["cls"],
    );
    check(
        "vit (native grid)",
        &vit.forward(&io["image_native"]).unwrap(),
        &io["cls_native"],
    );
}

#[test]
fn losses_match_the_reference() {
    let f = load("losses.safetensors");
    let (logits, target) = (&f["logits"], &f["target"]);
    check("focal", &focal(logits, target).unwrap(), &f["focal"]);
    let prob = candle_nn::ops::sigmoid(logits).unwrap();
    check("dice", &dice(&prob, target).unwrap(), &f["dice"]);
    let l = flow_loss(logits, target, ALPHA).unwrap();
    check("L_ff", &l.frame.reshape(1).unwrap(), &f["frame"]);
    check("L_fc", &l.combined.reshape(1).unwrap(), &f["combined"]);
    check("L_flow", &l.total.reshape(1).unwrap(), &f["total"]);
}

#[test]
fn policy_checkpoint_of_the_reference_loads_by_name_and_samples_the_same_actions() {
    use flowrt_models::policy::{self, FlowPolicy, PolicyObs};
    use flowrt_models::{flow_cnn, scheduler};
    use rand::SeedableRng;

    // models/reference/reference.py's small policy.
    let vit = dinov2::Config {
        img_size: 56,
        patch_size: 14,
        dim: 32,
        depth: 1,
        heads: 2,
        mlp_ratio: 2,
        layer_norm_eps: 1e-6,
    };
    let flow = flow_cnn::Config {
        h_f: 4,
        channels: vec![8, 16],
        n_groups: 4,
        out_dim: 16,
    };
    let mut cfg = policy::Config {
        h_o: 2,
        horizon: 8,
        proprio_hidden: 16,
        vit,
        flow,
        ..policy::Config::tiny()
    };
    cfg.unet = unet1d::Config {
        down_dims: vec![16, 32],
        diffusion_step_embed_dim: 16,
        ..unet1d::Config::paper(7, cfg.global_cond_dim())
    };
    let ckpt = Checkpoint::load(fixture_path("policy_weights.safetensors"), &Device::Cpu).unwrap();
    let policy = ckpt
        .build(DType::F32, |vb| FlowPolicy::new(&cfg, vb))
        .unwrap();
    assert_eq!(ckpt.unused(), Vec::<String>::new());

    let io = load("policy_io.safetensors");
    let obs = PolicyObs {
        agent: io["agent"].clone(),
        hand: io["hand"].clone(),
        proprio: io["proprio"].clone(),
        flow: io["flow"].clone(),
    };
    let s = Scheduler::new(&scheduler::Config::ddim(5)).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let actions = policy.sample_from(&obs, &s, &io["x_T"], &mut rng).unwrap();
    check("policy DDIM sample", &actions, &io["actions"]);
}

#[test]
fn flow_predictor_matches_the_reference() {
    use flowrt_models::flow_predictor::{self, FlowPredictor};
    let cfg = flow_predictor::Config {
        image_size: (32, 40),
        patch_size: 8,
        dim: 32,
        depth: 2,
        heads: 2,
        mlp_ratio: 2,
        h_o: 2,
        h_f: 3,
        mask_size: (8, 10),
        instr_dim: 12,
    };
    let ckpt =
        Checkpoint::load(fixture_path("predictor_weights.safetensors"), &Device::Cpu).unwrap();
    let model = ckpt
        .build(DType::F32, |vb| FlowPredictor::new(&cfg, vb))
        .unwrap();
    assert_eq!(ckpt.unused(), Vec::<String>::new());
    let io = load("predictor_io.safetensors");
    check(
        "flow predictor",
        &model.predict(&io["frames"], &io["instr"]).unwrap(),
        &io["logits"],
    );
}
