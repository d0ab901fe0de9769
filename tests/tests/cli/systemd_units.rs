//! The systemd units in deploy/systemd pass `systemd-analyze verify` without a single warning and
//! carry what a control-PC deployment relies on: Type=notify with a watchdog, restart on failure,
//! the dedicated user, the shared config path, and the start order servo -> camera -> predictor ->
//! policy. The service binaries are stood in by stubs (they are tested by their own tests); what
//! is verified here is the units themselves. Every service is sandboxed: `systemd-analyze
//! security` scores each one's exposure at most 3.0 (of 10).

use std::path::{Path, PathBuf};
use std::process::Command;

fn units_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/systemd")
}

fn unit(name: &str) -> String {
    std::fs::read_to_string(units_dir().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The services flowrt.target starts.
const CORE: [&str; 5] = ["servo", "camera", "predictor", "policy", "recorder"];

/// Every service with a unit: the core and the live view, which `systemctl enable flowrt-live`
/// adds to the target.
const SERVICES: [&str; 6] = ["servo", "camera", "predictor", "policy", "recorder", "live"];

#[test]
fn units_pass_systemd_analyze_verify_without_warnings() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = tmp.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    let mut files = Vec::new();
    for entry in std::fs::read_dir(units_dir()).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&path).unwrap();
        if let Some(stem) = name.strip_suffix(".service") {
            let stub = bin.join(stem);
            std::fs::write(&stub, "#!/bin/sh\n").unwrap();
            let executable = std::os::unix::fs::PermissionsExt::from_mode(0o755);
            std::fs::set_permissions(&stub, executable).unwrap();
        }
        let out = tmp.path().join(&name);
        std::fs::write(
            &out,
            text.replace("/usr/local/bin/", &format!("{}/", bin.display())),
        )
        .unwrap();
        files.push(out);
    }
    assert_eq!(
        files.len(),
        SERVICES.len() + 1,
        "one unit per service plus flowrt.target"
    );
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .args(&files)
        .output()
        .expect("systemd-analyze is needed (Debian package systemd); .ci/run installs it");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.trim().is_empty(), "warnings: {stderr}");
}

#[test]
fn every_service_is_notify_watchdogged_restarted_and_unprivileged() {
    for s in SERVICES {
        let text = unit(&format!("flowrt-{s}.service"));
        for line in [
            "Type=notify",
            "Restart=on-failure",
            "User=flowrt",
            "PartOf=flowrt.target",
            "WantedBy=flowrt.target",
        ] {
            assert!(
                text.lines().any(|l| l == line),
                "flowrt-{s}.service lacks {line}"
            );
        }
        assert!(
            text.contains("WatchdogSec="),
            "flowrt-{s}.service has no watchdog"
        );
        assert!(
            text.contains(&format!(
                "ExecStart=/usr/local/bin/flowrt-{s} --config /etc/flowrt/flowrt.toml"
            )),
            "flowrt-{s}.service does not read /etc/flowrt/flowrt.toml"
        );
    }
    let servo = unit("flowrt-servo.service");
    assert!(
        servo.contains("LimitRTPRIO=")
            && servo.contains("LimitMEMLOCK=infinity")
            && servo.contains("CPUAffinity=")
    );
}

#[test]
fn services_start_in_dependency_order() {
    for (service, after) in [
        ("camera", "servo"),
        ("predictor", "camera"),
        ("policy", "predictor"),
    ] {
        let text = unit(&format!("flowrt-{service}.service"));
        assert!(
            text.contains(&format!("After=flowrt-{after}.service")),
            "{service} must start after {after}"
        );
    }
    let target = unit("flowrt.target");
    for s in CORE {
        assert!(
            target.contains(&format!("flowrt-{s}.service")),
            "flowrt.target does not pull in {s}"
        );
    }
}

/// The most `systemd-analyze security` may score a unit's exposure (0.0 safest, 10.0 unsandboxed;
/// an unhardened unit scores 9.2). docs/install.md lists each unit's score.
const MAX_EXPOSURE: f64 = 3.0;

/// The number in `systemd-analyze security`'s "Overall exposure level for UNIT: N.N LABEL".
fn overall_exposure(stdout: &str, unit: &str) -> Option<f64> {
    let prefix = format!("Overall exposure level for {unit}: ");
    let line = stdout.lines().find(|l| l.contains(&prefix))?;
    let rest = &line[line.find(&prefix)? + prefix.len()..];
    rest.split_whitespace().next()?.parse().ok()
}

#[test]
fn every_unit_scores_an_exposure_of_at_most_3() {
    let mut scores = Vec::new();
    for s in SERVICES {
        let name = format!("flowrt-{s}.service");
        // --offline reads the file alone (no running systemd, the binary need not exist);
        // --threshold (tenths) makes the exit status fail above MAX_EXPOSURE as well.
        let out = Command::new("systemd-analyze")
            .args([
                "security",
                "--offline=yes",
                &format!("--threshold={}", (MAX_EXPOSURE * 10.0).round()),
                "--no-pager",
            ])
            .arg(units_dir().join(&name))
            .env("SYSTEMD_COLORS", "0")
            .output()
            .expect("systemd-analyze is needed (Debian package systemd); .ci/run installs it");
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let score = overall_exposure(&stdout, &name).unwrap_or_else(|| {
            panic!("{name}: no \"Overall exposure level\" in\n{stdout}\n{stderr}")
        });
        println!("{name}: exposure {score:.1}");
        scores.push((name, score, out.status, stdout.into_owned()));
    }
    for (name, score, status, stdout) in &scores {
        assert!(
            *score <= MAX_EXPOSURE && status.success(),
            "{name} scores an exposure of {score:.1} (at most {MAX_EXPOSURE:.1} allowed; \
             systemd-analyze: {status}): its sandbox lost a setting\n{stdout}"
        );
    }
}

#[test]
fn the_sandboxes_keep_what_iceoryx2_shares() {
    // One flowrt user for all services, one /tmp/iceoryx2 and one /dev/shm: PrivateTmp= or
    // RemoveIPC= would score better and cut the services off from each other.
    for s in SERVICES {
        let text = unit(&format!("flowrt-{s}.service"));
        for line in [
            "PrivateTmp=no",
            "RemoveIPC=no",
            "ReadWritePaths=/dev/shm -/tmp/iceoryx2",
        ] {
            assert!(
                text.lines().any(|l| l == line),
                "flowrt-{s}.service lacks {line}"
            );
        }
    }
}
