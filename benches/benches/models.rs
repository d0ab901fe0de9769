//! CPU inference costs of flowrt-models for the `tiny` and `paper` presets: one flow-predictor
//! forward, one UNet call, a full DDIM policy sample (encoders + 10 denoising steps), and the tiny
//! predictor + policy pair that the default demo runs every h_e·action_dt.
//! Criterion writes its estimates as JSON under target/criterion/.

use candle_core::{DType, Device, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};
use flowrt_models::flow_predictor::{self, FlowPredictor};
use flowrt_models::policy::{self, FlowPolicy, PolicyObs};
use flowrt_models::scheduler::{self, Scheduler};
use flowrt_models::unet1d::ConditionalUnet1D;
use flowrt_models::weights::seeded;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const DDIM_STEPS: usize = 10;

struct Preset {
    name: &'static str,
    predictor: flow_predictor::Config,
    policy: policy::Config,
    /// Camera frame side fed to DINOv2 (a multiple of its patch).
    image_px: usize,
    samples: usize,
}

fn presets() -> [Preset; 2] {
    [
        Preset {
            name: "tiny",
            predictor: flow_predictor::Config::tiny(),
            policy: policy::Config::tiny(),
            image_px: 56,
            samples: 50,
        },
        Preset {
            name: "paper",
            predictor: flow_predictor::Config::paper(),
            policy: policy::Config::paper(),
            image_px: 224,
            samples: 10,
        },
    ]
}

fn zeros(shape: &[usize]) -> Tensor {
    Tensor::zeros(shape, DType::F32, &Device::Cpu).expect("allocate bench input")
}

fn predictor_inputs(cfg: &flow_predictor::Config) -> (Tensor, Tensor) {
    let (h, w) = cfg.image_size;
    (zeros(&[1, cfg.h_o, 3, h, w]), zeros(&[1, cfg.instr_dim]))
}

fn policy_obs(cfg: &policy::Config, px: usize, mask: (usize, usize)) -> PolicyObs {
    PolicyObs {
        agent: zeros(&[1, cfg.h_o, 3, px, px]),
        hand: zeros(&[1, cfg.h_o, 3, px, px]),
        proprio: zeros(&[1, cfg.h_o, cfg.proprio_dim]),
        flow: zeros(&[1, cfg.flow.h_f, mask.0, mask.1]),
    }
}

fn bench_models(c: &mut Criterion) {
    let dev = Device::Cpu;
    let ddim = Scheduler::new(&scheduler::Config::ddim(DDIM_STEPS)).expect("DDIM config");
    for p in presets() {
        let mut group = c.benchmark_group(format!("models/{}", p.name));
        group.sample_size(p.samples);

        let predictor =
            FlowPredictor::new(&p.predictor, seeded(0, DType::F32, &dev)).expect("predictor");
        let (frames, instr) = predictor_inputs(&p.predictor);
        group.bench_function("predictor_forward", |b| {
            b.iter(|| black_box(predictor.predict(&frames, &instr).expect("predict")))
        });

        let unet =
            ConditionalUnet1D::new(&p.policy.unet, seeded(1, DType::F32, &dev)).expect("unet");
        let sample = zeros(&[1, p.policy.horizon, p.policy.action_dim]);
        let t = Tensor::full(50f32, 1, &dev).expect("timestep");
        let cond = zeros(&[1, p.policy.global_cond_dim()]);
        group.bench_function("unet_call", |b| {
            b.iter(|| black_box(unet.forward(&sample, &t, &cond).expect("unet forward")))
        });

        let policy = FlowPolicy::new(&p.policy, seeded(2, DType::F32, &dev)).expect("policy");
        let obs = policy_obs(&p.policy, p.image_px, p.predictor.mask_size);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        group.bench_function("policy_ddim10_sample", |b| {
            b.iter(|| black_box(policy.sample(&obs, &ddim, &mut rng).expect("sample")))
        });

        if p.name == "tiny" {
            group.bench_function("predictor_then_policy", |b| {
                b.iter(|| {
                    let logits = predictor.predict(&frames, &instr).expect("predict");
                    let obs = PolicyObs {
                        flow: candle_nn::ops::sigmoid(&logits).expect("sigmoid"),
                        ..obs.clone()
                    };
                    black_box(policy.sample(&obs, &ddim, &mut rng).expect("sample"))
                })
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_models);
criterion_main!(benches);
