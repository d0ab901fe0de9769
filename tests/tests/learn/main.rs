//! The offline toolchain as a user runs it: robot and human demos, training (library and CLI)
//! and closed-loop evaluation through the real services.

mod demos_human;
mod demos_robot;
mod eval_rollout;
mod eval_success;
mod label_measure;
mod label_page;
mod label_plugin;
mod lerobot;
mod record_human;
mod teleop;
mod train_cli;
mod train_models;

/// `flowrt train MODEL` for one step on the demos in `data` (none held out), which must succeed.
fn train_one_step(model: &str, extra: &[&str], data: &std::path::Path, out: &std::path::Path) {
    let trained = flowrt_tests::command("flowrt")
        .args([
            "train",
            model,
            "--steps",
            "1",
            "--held-out",
            "0",
            "--checkpoint-every",
            "0",
        ])
        .args(extra)
        .arg("--data")
        .arg(data)
        .arg("--out")
        .arg(out)
        .output()
        .expect("flowrt runs");
    assert!(
        trained.status.success(),
        "{}",
        String::from_utf8_lossy(&trained.stderr)
    );
}
