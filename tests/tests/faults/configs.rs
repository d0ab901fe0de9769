//! Fault injection on the deployment file and the weights: every validation rule of rt-config
//! (one case each) and every kind of bad weights file, through the real binaries.
//!
//! Expected: a clear error naming the key (or the file and tensor) and the fix, a non-zero exit,
//! and no partial start. "No partial start" is checked by running the real `flowrt` from a
//! folder whose service binaries are stubs that only note that they were started: a bad file
//! must leave no note and no iceoryx2 service of its namespace (a valid file, the control case,
//! leaves both). Measured: nothing (these faults have no reaction time).

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Output;

use flowrt_tests::fault::{Reaction, nodes};
use flowrt_tests::{bin, command, unique_namespace};

/// The services `flowrt up` may start; each is a stub in [`Launcher`]'s folder.
const SERVICES: [&str; 6] = [
    "flowrt-ursim",
    "flowrt-servo",
    "flowrt-camera",
    "flowrt-predictor",
    "flowrt-policy",
    "flowrt-recorder",
];

/// The real `flowrt` (hard-linked, so it finds its services next to itself) beside stub services
/// that append their name to `started` and fail.
struct Launcher {
    dir: tempfile::TempDir,
}

impl Launcher {
    fn new() -> Launcher {
        // Inside target/, so the hard link stays on one file system.
        let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).expect("a temp dir");
        std::fs::hard_link(bin("flowrt"), dir.path().join("flowrt")).expect("linking flowrt");
        for name in SERVICES {
            let path = dir.path().join(name);
            let script =
                format!("#!/bin/sh\necho {name} >> \"$(dirname \"$0\")/started\"\nexit 3\n");
            std::fs::write(&path, script).expect("writing a stub");
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))
                .expect("making the stub executable");
        }
        Launcher { dir }
    }

    /// `flowrt up --config FILE`, then which stubs it started.
    fn up(&self, config: &Path) -> (Output, Vec<String>) {
        let started = self.dir.path().join("started");
        let _ = std::fs::remove_file(&started);
        let out = std::process::Command::new(self.dir.path().join("flowrt"))
            .args(["up", "--seconds", "5", "--config"])
            .arg(config)
            .output()
            .expect("flowrt runs");
        let names = std::fs::read_to_string(&started).unwrap_or_default();
        (out, names.lines().map(str::to_owned).collect())
    }
}

/// A deployment file of its own: `text` on top of a unique bus namespace (unless it sets one).
struct Deployment {
    dir: tempfile::TempDir,
    path: PathBuf,
    namespace: String,
}

impl Deployment {
    fn new(test: &str, text: &str) -> Deployment {
        let dir = tempfile::tempdir().expect("a temp dir");
        let path = dir.path().join("flowrt.toml");
        let namespace = unique_namespace(test);
        let mut toml = text.to_owned();
        if !text.contains("[bus]") {
            toml += &format!("\n[bus]\nnamespace = \"{namespace}\"\n");
        }
        // A started deployment would record here.
        if !text.contains("[recorder]") {
            toml += &format!(
                "\n[recorder]\ndirectory = \"{}\"\n",
                dir.path().join("rec").display()
            );
        }
        std::fs::write(&path, toml).expect("writing the deployment");
        Deployment {
            dir,
            path,
            namespace,
        }
    }
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `flowrt up` on `d` fails naming every `needle`, starts no service, creates no bus and
/// writes no recording.
fn assert_refused_whole(launcher: &Launcher, d: &Deployment, needles: &[&str]) {
    let (out, started) = launcher.up(&d.path);
    let err = stderr(&out);
    assert!(!out.status.success(), "flowrt up accepted it:\n{err}");
    for n in needles {
        assert!(
            err.contains(n),
            "flowrt up's error does not name {n:?}:\n{err}"
        );
    }
    assert!(
        started.is_empty(),
        "flowrt up started {started:?} first:\n{err}"
    );
    assert!(!err.contains("flowrt up: starting"), "{err}");
    assert_eq!(nodes(&d.namespace).services, 0, "a bus was created");
    assert!(
        !d.dir.path().join("rec").exists(),
        "a recording was started"
    );
}

/// Each rule of rt-config: (deployment text, the key path and a phrase of the message).
const RULES: &[(&str, &str, &str)] = &[
    // Reading: syntax, types, ranges, choices, unknown keys.
    ("[cadence\nh_e = 4\n", "", "not valid TOML"),
    (
        "[cadence]\nh_o = 9\n",
        "cadence.h_o",
        "must be an integer in 1..=8",
    ),
    (
        "[servo]\nrate_hz = \"x\"\n",
        "servo.rate_hz",
        "expected an integer",
    ),
    (
        "[servo]\ngain = 50.0\n",
        "servo.gain",
        "must be a number in 100..=2000",
    ),
    ("[servo]\ngain = true\n", "servo.gain", "expected a number"),
    (
        "[servo]\nworkspace_min_m = [0.0, 1.0]\n",
        "servo.workspace_min_m",
        "expected an array of 3 numbers",
    ),
    (
        "[ursim]\ncontroller_version = [5, \"x\", 0, 0]\n",
        "ursim.controller_version",
        "expected an array of integers",
    ),
    (
        "[recorder]\nenabled = \"yes\"\n",
        "recorder.enabled",
        "expected true or false",
    ),
    ("[robot]\nhost = \"\"\n", "robot.host", "must not be empty"),
    ("[robot]\nhost = 5\n", "robot.host", "expected a string"),
    (
        "[cadence]\nmode = \"fast\"\n",
        "cadence.mode",
        "must be one of \"pipelined\", \"sync\"",
    ),
    ("[cadence]\nmode = 3\n", "cadence.mode", "expected one of"),
    ("cadence = 3\n", "cadence", "expected a table"),
    (
        "[cadence]\nh_ee = 4\n",
        "cadence.h_ee",
        "did you mean 'cadence.h_e'",
    ),
    ("[cadence]\nzzz = 4\n", "cadence.zzz", "known keys here"),
    ("[cadense]\nh_e = 4\n", "cadense", "unknown key"),
    // Rules of one section.
    (
        "[policy]\ndevice = \"gpu\"\n",
        "policy.device",
        "must be \"cpu\" or \"cuda:N\"",
    ),
    (
        "[bus]\nnamespace = \"a/b\"\n",
        "bus.namespace",
        "may hold only",
    ),
    (
        "[ursim]\ncontroller_version = [5, 11]\n",
        "ursim.controller_version",
        "expected four numbers",
    ),
    // Contradictions between keys (rt-config/src/validate.rs, in its order).
    (
        "[cadence]\nh_e = 20\n",
        "cadence.h_e",
        "must be <= cadence.h_a",
    ),
    (
        "[cadence]\nh_a = 14\n",
        "cadence.h_a",
        "must be a multiple of 4",
    ),
    (
        "[cadence]\nexec_latency_ms = 400.0\n",
        "cadence.exec_latency_ms",
        "must be shorter than",
    ),
    (
        "[robot]\nkind = \"ur\"\nhost = \"192.0.2.1\"\n[servo]\nrate_hz = 250\n",
        "servo.rate_hz",
        "streams RTDE at [125, 500] Hz",
    ),
    (
        "[servo]\nworkspace_min_m = [0.5, -0.9, 0.0]\nworkspace_max_m = [0.4, -0.2, 0.6]\n",
        "servo.workspace_min_m",
        "inverted or empty along x",
    ),
    (
        "[servo]\ntool_axis = [0.0, 0.0, 0.0]\n",
        "servo.tool_axis",
        "must be a unit vector",
    ),
    (
        "[ursim]\nworkspace_min_m = [-1.0, -1.0, 1.5]\n",
        "ursim.workspace_min_m",
        "inverted or empty along z",
    ),
    (
        "[robot]\nmodel = \"ur5\"\n[ursim]\ncontroller_version = [5, 11, 0, 0]\n",
        "ursim.controller_version",
        "use a major version below 5",
    ),
    (
        "[servo]\ngripper_min_m = 0.1\ngripper_max_m = 0.05\n",
        "servo.gripper_min_m",
        "must be <= servo.gripper_max_m",
    ),
    (
        "[servo]\nrate_hz = 125\nwatchdog_ms = 10.0\n",
        "servo.watchdog_ms",
        "at least two servo periods",
    ),
    (
        "[rt.servo]\ncpus = [1]\nrequired = true\n[rt.camera]\ncpus = [1]\n",
        "rt.camera.cpus",
        "give the servo its own CPUs",
    ),
    (
        "[cameras.agent]\nbackend = \"v4l2\"\n",
        "cameras.agent.device",
        "needs a device",
    ),
    (
        "[cameras.hand]\nfps = 15\n",
        "cameras.hand.fps",
        "must equal cameras.agent.fps",
    ),
];

#[test]
fn every_config_rule_fails_check_and_up_with_its_key_and_starts_nothing() {
    let launcher = Launcher::new();
    for (i, (text, key, phrase)) in RULES.iter().enumerate() {
        let d = Deployment::new(&format!("rule{i}"), text);
        let check = command("flowrt")
            .args(["config", "check"])
            .arg(&d.path)
            .output()
            .expect("flowrt config check runs");
        let err = stderr(&check);
        assert!(!check.status.success(), "config check accepted {text:?}");
        let file = d.path.display().to_string();
        for n in [file.as_str(), key, phrase] {
            assert!(
                err.contains(n),
                "config check of {text:?} does not say {n:?}:\n{err}"
            );
        }
        assert_refused_whole(&launcher, &d, &[key, phrase]);
    }
    Reaction::new(
        "bad config (each rt-config rule)",
        "faults/configs.rs: every_config_rule_fails_check_and_up_with_its_key_and_starts_nothing",
    )
    .expected("the key and the fix named, exit 1, no service started, no bus, no recording")
    .detail(format!("{} rules; refused before start", RULES.len()))
    .append();
}

#[test]
fn an_unreadable_config_file_is_named_and_nothing_starts() {
    let launcher = Launcher::new();
    let d = Deployment::new("unreadable", "");
    std::fs::remove_file(&d.path).unwrap();
    let file = d.path.display().to_string();
    assert_refused_whole(
        &launcher,
        &d,
        &[&file, "cannot read the configuration file"],
    );
}

#[test]
fn the_control_case_a_valid_file_does_start_services() {
    let launcher = Launcher::new();
    let d = Deployment::new("control", "");
    let (out, started) = launcher.up(&d.path);
    assert!(!out.status.success(), "the stub simulator cannot come up");
    assert_eq!(
        started.first().map(String::as_str),
        Some("flowrt-ursim"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn every_service_binary_refuses_a_bad_config_naming_the_key() {
    let d = Deployment::new("binaries", "[cadence]\nh_a = 14\n");
    for name in SERVICES {
        let out = command(name)
            .arg("--config")
            .arg(&d.path)
            .output()
            .unwrap_or_else(|e| panic!("{name} runs: {e}"));
        let err = stderr(&out);
        assert!(!out.status.success(), "{name} accepted h_a = 14");
        assert!(
            err.contains("cadence.h_a") && err.contains("multiple of 4"),
            "{name}:\n{err}"
        );
        assert!(!err.contains("panicked"), "{name} panicked:\n{err}");
    }
    assert_eq!(nodes(&d.namespace).services, 0, "a service opened the bus");
}

/// A safetensors file of F32 zeros with these tensors (name, shape).
fn safetensors(path: &Path, tensors: &[(&str, &[usize])]) {
    let mut header = serde_json::Map::new();
    let mut offset = 0usize;
    for (name, shape) in tensors {
        let bytes = 4 * shape.iter().product::<usize>();
        header.insert(
            (*name).to_owned(),
            serde_json::json!({"dtype": "F32", "shape": shape, "data_offsets": [offset, offset + bytes]}),
        );
        offset += bytes;
    }
    let mut json = serde_json::Value::Object(header).to_string().into_bytes();
    json.resize(json.len().div_ceil(8) * 8, b' ');
    let mut file = (json.len() as u64).to_le_bytes().to_vec();
    file.extend_from_slice(&json);
    file.resize(file.len() + offset, 0);
    std::fs::write(path, file).expect("writing a safetensors file");
}

/// The tensor a `has no tensor `NAME`` error names.
fn missing_tensor(err: &str) -> String {
    err.split("has no tensor `")
        .nth(1)
        .and_then(|s| s.split('`').next())
        .unwrap_or_else(|| panic!("no missing tensor named in:\n{err}"))
        .to_owned()
}

/// `section.weights = weights`: `flowrt up` refuses it whole and the service itself (its real
/// binary) exits non-zero with the same diagnosis, without a panic. Returns the service's error.
fn bad_weights(launcher: &Launcher, section: &str, weights: &Path, needles: &[&str]) -> String {
    let text = format!("[{section}]\nweights = \"{}\"\n", weights.display());
    let d = Deployment::new(section, &text);
    let file = weights.display().to_string();
    let mut all = vec![format!("{section}.weights"), file];
    all.extend(needles.iter().map(|n| (*n).to_owned()));
    let all: Vec<&str> = all.iter().map(String::as_str).collect();
    assert_refused_whole(launcher, &d, &all);
    let out = command(&format!("flowrt-{section}"))
        .arg("--config")
        .arg(&d.path)
        .output()
        .expect("the service runs");
    let err = stderr(&out);
    assert!(
        !out.status.success(),
        "flowrt-{section} started on {weights:?}"
    );
    for n in &all {
        assert!(
            err.contains(n),
            "flowrt-{section} does not say {n:?}:\n{err}"
        );
    }
    assert!(
        !err.contains("panicked"),
        "flowrt-{section} panicked:\n{err}"
    );
    err
}

#[test]
fn unreadable_and_mismatched_weights_are_named_with_file_and_tensor_and_nothing_starts() {
    let launcher = Launcher::new();
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.safetensors");
    bad_weights(&launcher, "predictor", &missing, &["No such file"]);
    bad_weights(
        &launcher,
        "predictor",
        dir.path(),
        &["cannot read weights file"],
    );
    let text = dir.path().join("not-safetensors.safetensors");
    std::fs::write(&text, "these are not weights\n").unwrap();
    bad_weights(&launcher, "predictor", &text, &["cannot read weights file"]);

    for section in ["predictor", "policy"] {
        let other = dir.path().join(format!("{section}-other.safetensors"));
        safetensors(&other, &[("some.other.model", &[2, 2])]);
        let err = bad_weights(&launcher, section, &other, &["has no tensor"]);
        let name = missing_tensor(&err);
        let shaped = dir.path().join(format!("{section}-shape.safetensors"));
        safetensors(&shaped, &[(&name, &[1])]);
        let needle = format!("tensor `{name}` in");
        bad_weights(
            &launcher,
            section,
            &shaped,
            &[&needle, "has shape [1] but the model expects"],
        );
    }
    Reaction::new(
        "unreadable or mismatched weights file",
        "faults/configs.rs: unreadable_and_mismatched_weights_are_named_with_file_and_tensor_and_nothing_starts",
    )
    .expected("file and tensor named, exit 1, flowrt up starts no service")
    .detail("refused before start")
    .append();
}
