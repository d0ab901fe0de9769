//! flowrt-camera refuses devices it cannot use with a message naming the device.

use flowrt_tests::{command, unique_namespace};

/// Runs flowrt-camera on `config` and returns its exit status and stderr.
fn run(config: &str) -> (std::process::ExitStatus, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flowrt.toml");
    let namespace = unique_namespace("errors");
    std::fs::write(
        &path,
        format!("[bus]\nnamespace = \"{namespace}\"\n{config}"),
    )
    .unwrap();
    let out = command("flowrt-camera")
        .arg("--config")
        .arg(&path)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A default build has no V4L2 (it needs libclang); then the error must say how to get it.
/// .ci/run also runs these tests on a build with `--features flowrt-camera/v4l2`.
fn built_without_v4l2(stderr: &str) -> bool {
    stderr.contains("built without V4L2 support")
        && stderr.contains("--features flowrt-camera/v4l2")
}

#[test]
fn a_missing_device_fails_naming_it() {
    let (status, stderr) =
        run("[cameras.hand]\nbackend = \"v4l2\"\ndevice = \"/dev/video-flowrt-missing\"\n");
    assert!(!status.success());
    assert!(stderr.contains("cameras.hand"), "{stderr}");
    assert!(stderr.contains("/dev/video-flowrt-missing"), "{stderr}");
    assert!(
        stderr.contains("No such file") || built_without_v4l2(&stderr),
        "{stderr}"
    );
}

#[test]
fn a_file_that_is_no_video_device_fails_naming_it() {
    let file = tempfile::NamedTempFile::new().unwrap();
    let device = file.path().display().to_string();
    let (status, stderr) = run(&format!(
        "[cameras.agent]\nbackend = \"v4l2\"\ndevice = \"{device}\"\n"
    ));
    assert!(!status.success());
    assert!(stderr.contains("cameras.agent"), "{stderr}");
    assert!(stderr.contains(&device), "{stderr}");
    assert!(
        stderr.contains("VIDIOC_QUERYCAP") || built_without_v4l2(&stderr),
        "{stderr}"
    );
}

#[test]
fn a_missing_recording_fails_naming_it() {
    let (status, stderr) =
        run("[cameras.agent]\nbackend = \"replay\"\ndevice = \"/nonexistent/episode\"\n");
    assert!(!status.success());
    assert!(
        stderr.contains("/nonexistent/episode/index.tsv"),
        "{stderr}"
    );
}
