//! Compiles the allocation-free Ruckig bridge (`src/motion/ruckig6.cpp`) against the headers of the
//! `ruckig` crate, whose own build already compiles and links Ruckig's library.

use std::path::PathBuf;
use std::process::Command;

const RUCKIG_VERSION: &str = "0.19.4";

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/motion/ruckig6.cpp");

    let include = ruckig_include_dir();
    cc::Build::new()
        .cpp(true)
        .std("c++17")
        .include(&include)
        .file("src/motion/ruckig6.cpp")
        .warnings(false)
        .compile("flowrt_ruckig6");
}

/// `include/` of the `ruckig` crate, found through `cargo metadata` (the crate sets no `links`, so no
/// `DEP_*` variable names it). Not `--offline`: that fails on target-specific dependencies that are not
/// downloaded.
fn ruckig_include_dir() -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"))
        .join("Cargo.toml");
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--manifest-path"])
        .arg(&manifest)
        .output()
        .expect("runtime/build.rs: could not run `cargo metadata`");
    assert!(
        out.status.success(),
        "runtime/build.rs: `cargo metadata` failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout)
        .expect("runtime/build.rs: `cargo metadata` printed no JSON");
    let manifest_path = meta["packages"]
        .as_array()
        .into_iter()
        .flatten()
        .find(|p| p["name"] == "ruckig" && p["version"] == RUCKIG_VERSION)
        .and_then(|p| p["manifest_path"].as_str())
        .unwrap_or_else(|| {
            panic!("runtime/build.rs: package ruckig {RUCKIG_VERSION} not in `cargo metadata`; keep runtime/Cargo.toml's ruckig at that version")
        });
    let dir = PathBuf::from(manifest_path)
        .parent()
        .expect("a manifest path has a parent")
        .join("include");
    println!("cargo:rerun-if-changed={}", dir.display());
    dir
}
