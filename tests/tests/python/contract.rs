//! The Python twins of the message contract match the Rust types: `flowrt-contract` prints the
//! Rust layout and `python -m flowrt.layout` compares sizes, offsets, type names, enum codes and
//! topic settings.

use flowrt_tests::{command, python};

#[test]
fn python_contract_matches_rust_layout() {
    let layout = command("flowrt-contract")
        .output()
        .expect("flowrt-contract runs");
    assert!(layout.status.success(), "flowrt-contract failed");
    let dir = tempfile::tempdir().expect("a temp dir");
    let path = dir.path().join("contract.json");
    std::fs::write(&path, &layout.stdout).expect("writing the Rust layout");
    let out = std::process::Command::new(python::python())
        .args(["-m", "flowrt.layout"])
        .arg(&path)
        .output()
        .expect("python -m flowrt.layout runs");
    assert!(
        out.status.success(),
        "the Python contract differs from Rust:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
