//! `flowrt config check` as a user runs it: ok for the embedded default, every error with its key
//! path for a broken file, and a non-zero exit.

use std::io::Write;

use flowrt_tests::command;

fn check(text: &str) -> (bool, String, String) {
    let mut file = tempfile::NamedTempFile::new().unwrap();
    file.write_all(text.as_bytes()).unwrap();
    let out = command("flowrt")
        .args(["config", "check"])
        .arg(file.path())
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn the_embedded_default_file_checks_ok() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/flowrt.toml");
    let out = command("flowrt")
        .args(["config", "check", path])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "ok");
}

#[test]
fn h_e_20_fails_naming_h_e_and_h_a() {
    let (ok, _, err) = check("[cadence]\nh_e = 20\n");
    assert!(!ok);
    assert!(
        err.contains("cadence.h_e") && err.contains("cadence.h_a"),
        "{err}"
    );
}

#[test]
fn a_misspelt_key_is_named_with_a_suggestion() {
    let (ok, _, err) = check("[servo]\nrate_hz = 500\nlookahed_time_s = 0.1\n");
    assert!(!ok);
    assert!(
        err.contains("servo.lookahed_time_s")
            && err.contains("did you mean 'servo.lookahead_time_s'"),
        "{err}"
    );
}

#[test]
fn three_mistakes_list_three_errors() {
    let (ok, _, err) = check("[cadence]\nh_ee = 4\nmode = \"fast\"\n[robot]\nmodel = \"ur10\"\n");
    assert!(!ok);
    assert!(err.contains("3 configuration errors"), "{err}");
    assert_eq!(
        err.lines().filter(|l| l.starts_with("  ")).count(),
        3,
        "{err}"
    );
}

#[test]
fn up_refuses_a_bad_config_and_starts_nothing() {
    let mut file = tempfile::NamedTempFile::new().unwrap();
    file.write_all(b"[cadence]\nh_a = 14\n").unwrap();
    let out = command("flowrt")
        .arg("up")
        .arg("--config")
        .arg(file.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cadence.h_a"));
}

#[test]
fn a_real_robot_with_an_optional_real_time_servo_checks_ok_with_a_loud_warning() {
    let (ok, out, err) =
        check("[robot]\nkind = \"ur\"\nhost = \"192.0.2.1\"\n[rt.servo]\nrequired = false\n");
    assert!(ok, "{err}");
    assert_eq!(out.trim(), "ok");
    assert!(
        err.contains("warning: [rt.servo] required = false with a real robot")
            && err.contains("set [rt.servo] required = true"),
        "{err}"
    );
    // The simulator with the laptop setting, and a real robot with it required, are quiet.
    let (ok, _, err) = check("[rt.servo]\nrequired = false\n");
    assert!(ok && err.is_empty(), "{err}");
    let (ok, _, err) =
        check("[robot]\nkind = \"ur\"\nhost = \"192.0.2.1\"\n[rt.servo]\nrequired = true\n");
    assert!(ok && err.is_empty(), "{err}");
}
