//! The workspace's dependency rule, as `cargo tree` shows it: a crate depends only on what its
//! process links. The 500 Hz servo and the controller simulator link no model, physics, image or
//! recording code; the runtime no candle; the models no IPC.

use std::process::Command;

/// The crates `cargo tree -e normal -p PACKAGE` lists (names only, each once).
fn tree(package: &str) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "tree",
            "--offline",
            "-e",
            "normal",
            "--prefix",
            "none",
            "-p",
            package,
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut names: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect();
    names.sort();
    names.dedup();
    names
}

fn assert_free_of(package: &str, forbidden: &[&str]) {
    let names = tree(package);
    assert!(names.iter().any(|n| n == package), "{package}: {names:?}");
    for f in forbidden {
        assert!(
            !names.iter().any(|n| n == f),
            "{package} depends on {f}; the rule of docs/architecture.md forbids it"
        );
    }
}

/// What only the model, learning, simulation and recording processes may link.
const HEAVY: [&str; 8] = [
    "candle-core",
    "candle-nn",
    "tokenizers",
    "rapier2d",
    "mcap",
    "indicatif",
    "flowrt-models",
    "flowrt-world",
];

#[test]
fn the_servo_links_no_model_physics_or_recording_code() {
    assert_free_of("flowrt-servo", &HEAVY);
}

#[test]
fn the_controller_simulator_links_no_model_physics_or_recording_code() {
    assert_free_of("flowrt-ursim", &HEAVY);
}

#[test]
fn the_runtime_links_no_candle_and_the_models_no_ipc() {
    assert_free_of("flowrt-runtime", &HEAVY);
    assert_free_of("flowrt-models", &["iceoryx2", "flowrt-runtime"]);
}

#[test]
fn the_recorder_and_the_camera_link_no_models() {
    for package in [
        "flowrt-recorder",
        "flowrt-live",
        "flowrt-camera",
        "flowrt-episode",
    ] {
        assert_free_of(
            package,
            &["candle-core", "tokenizers", "flowrt-models", "flowrt-learn"],
        );
    }
}

#[test]
fn only_the_live_view_links_a_network_server() {
    // The recorder shares flowrt-live's tap, not its WebSocket server and async runtime.
    for package in ["flowrt-recorder", "flowrt-episode", "flowrt-servo"] {
        assert_free_of(package, &["tokio", "tungstenite", "tokio-tungstenite"]);
    }
}

#[test]
fn no_service_links_the_offline_toolchain() {
    for package in [
        "flowrt-servo",
        "flowrt-camera",
        "flowrt-predictor",
        "flowrt-policy",
        "flowrt-recorder",
        "flowrt-live",
        "flowrt-ursim",
    ] {
        assert_free_of(
            package,
            &["flowrt-learn", "flowrt-up", "indicatif", "flowrt"],
        );
    }
}

#[test]
fn the_pose_is_a_leaf_and_the_world_links_no_ipc() {
    assert_free_of(
        "flowrt-geometry",
        &["rt-config", "flowrt-runtime", "iceoryx2", "rapier2d"],
    );
    assert_free_of("flowrt-world", &["iceoryx2", "flowrt-runtime"]);
}
