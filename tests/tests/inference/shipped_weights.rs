//! The shipped weights as the deployments that name them load them: the embedded default (task 1)
//! and config/task3.toml build their predictor and policy from `weights/` and sample once (the
//! services' warm-up), and the files stay within issue 10's 20 MB. A checkpoint of another
//! architecture (the flow CNN's projection changed shape once) fails here, not in `flowrt up`.

use std::path::Path;

use flowrt_policy::model::PolicyModel;
use flowrt_predictor::model::FlowModel;

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

#[test]
fn both_deployments_load_their_shipped_weights_and_sample() {
    let task3 = rt_config::Config::from_file(repo().join("config/task3.toml")).unwrap();
    for (name, cfg) in [
        ("embedded", rt_config::Config::embedded()),
        ("task3", task3),
    ] {
        assert!(!cfg.policy.model.random_weights(), "{name}");
        assert!(!cfg.predictor.model.random_weights(), "{name}");
        if let Err(e) = FlowModel::configure(&cfg) {
            panic!("{name}: the predictor: {e}");
        }
        if let Err(e) = PolicyModel::configure(&cfg) {
            panic!("{name}: the policy: {e}");
        }
    }
}

#[test]
fn the_shipped_weights_stay_under_20_mb() {
    let mut total = 0;
    for task in ["task1", "task3"] {
        for file in ["predictor.safetensors", "policy.safetensors"] {
            total += std::fs::metadata(repo().join("weights").join(task).join(file))
                .unwrap()
                .len();
        }
    }
    assert!(total < 20_000_000, "{total} bytes");
}
