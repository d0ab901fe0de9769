//! Where a deployment's service binaries are: next to the running `flowrt`, as `cargo build`
//! leaves them and as an install puts them. Under `cargo run` they are built first (`cargo build
//! -p` each, in the same profile), so a fresh clone's `cargo run --release -p flowrt -- up` works
//! and an edited service never runs stale.

use std::path::{Path, PathBuf};
use std::process::Command;

use rt_config::{Backend, Config};

use super::plan::Plan;
use super::supervisor::own_dir;

/// The directory holding the plan's binaries, built first when `cargo run` started this one.
pub fn service_binaries(cfg: &Config, plan: &Plan) -> anyhow::Result<PathBuf> {
    let dir = own_dir()?;
    if let Some(cargo) = launched_by_cargo() {
        build(&cargo, cfg, plan, &dir)?;
    }
    Ok(dir)
}

/// Cargo and the `flowrt` package's manifest, when `cargo run` started this process.
struct Cargo {
    program: PathBuf,
    manifest: PathBuf,
}

fn launched_by_cargo() -> Option<Cargo> {
    // `cargo run` sets these for the program it runs; a test of another package sees its own name.
    let package = std::env::var_os("CARGO_PKG_NAME")?;
    if package != "flowrt" {
        return None;
    }
    Some(Cargo {
        program: std::env::var_os("CARGO")?.into(),
        manifest: Path::new(&std::env::var_os("CARGO_MANIFEST_DIR")?).join("Cargo.toml"),
    })
}

/// The `cargo build` that makes the plan's binaries in `dir` (`target/<profile>`).
fn build_command(cargo: &Cargo, cfg: &Config, plan: &Plan, dir: &Path) -> Command {
    let mut cmd = Command::new(&cargo.program);
    cmd.arg("build").arg("--manifest-path").arg(&cargo.manifest);
    match dir.file_name().and_then(|n| n.to_str()) {
        Some("release") => {
            cmd.arg("--release");
        }
        Some("debug") | None => {}
        Some(profile) => {
            cmd.args(["--profile", profile]);
        }
    }
    if let Some(target) = dir.parent() {
        cmd.arg("--target-dir").arg(target);
    }
    // With `flowrt` itself, so the services build with the features `cargo run -p flowrt` used
    // and nothing it built is built again.
    cmd.args(["-p", "flowrt"]);
    for service in &plan.services {
        cmd.args(["-p", service.binary]);
    }
    // A deployment with a UVC camera needs the camera built with V4L2; without it the camera
    // keeps the build it has (rebuilding it plain would drop a V4L2 build).
    let cams = &cfg.cameras;
    if [&cams.agent, &cams.hand]
        .iter()
        .any(|c| c.backend == Backend::V4l2)
    {
        cmd.args(["--features", "flowrt-camera/v4l2"]);
    }
    cmd
}

fn build(cargo: &Cargo, cfg: &Config, plan: &Plan, dir: &Path) -> anyhow::Result<()> {
    let mut cmd = build_command(cargo, cfg, plan, dir);
    eprintln!("flowrt up: building the services of this deployment (cargo build)");
    let status = cmd
        .status()
        .map_err(|e| anyhow::anyhow!("cannot run {}: {e}", cargo.program.display()))?;
    anyhow::ensure!(
        status.success(),
        "building the service binaries failed ({status}); see cargo's messages above"
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(cmd: &Command) -> Vec<String> {
        cmd.get_args()
            .map(|a| a.to_string_lossy().into_owned())
            .collect()
    }

    fn cargo() -> Cargo {
        Cargo {
            program: "cargo".into(),
            manifest: "/src/flowrt/flowrt/Cargo.toml".into(),
        }
    }

    #[test]
    fn the_services_are_built_in_the_profile_and_target_dir_flowrt_runs_from() {
        let cfg = Config::embedded();
        let plan = Plan::for_config(&cfg);
        let cmd = build_command(
            &cargo(),
            &cfg,
            &plan,
            Path::new("/src/flowrt/target/release"),
        );
        let given = args(&cmd);
        assert_eq!(
            given[..4],
            [
                "build",
                "--manifest-path",
                "/src/flowrt/flowrt/Cargo.toml",
                "--release"
            ]
        );
        assert!(
            given
                .windows(2)
                .any(|w| w == ["--target-dir", "/src/flowrt/target"]),
            "{given:?}"
        );
        for service in &plan.services {
            assert!(
                given.windows(2).any(|w| w == ["-p", service.binary]),
                "{given:?}"
            );
        }
        assert!(!given.contains(&"--features".to_owned()), "{given:?}");
        let debug = build_command(&cargo(), &cfg, &plan, Path::new("/t/debug"));
        assert!(!args(&debug).contains(&"--release".to_owned()));
    }

    #[test]
    fn a_uvc_camera_is_built_with_v4l2() {
        let cfg = Config::from_toml_str(
            "[cameras.agent]\nbackend = \"v4l2\"\ndevice = \"/dev/video0\"\n",
            "t.toml",
        )
        .unwrap();
        let plan = Plan::for_config(&cfg);
        let given = args(&build_command(
            &cargo(),
            &cfg,
            &plan,
            Path::new("/t/release"),
        ));
        assert!(
            given
                .windows(2)
                .any(|w| w == ["--features", "flowrt-camera/v4l2"]),
            "{given:?}"
        );
    }
}
