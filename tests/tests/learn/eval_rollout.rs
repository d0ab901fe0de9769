//! `flowrt eval` as a user runs it: one short episode through the real services (flowrt-ursim,
//! flowrt-servo, the synthetic camera, flowrt-predictor, flowrt-policy, flowrt-recorder) with
//! random weights. The box never reaches its goal, so the time limit must end the episode and the
//! report must say so; the episode's jerkiness must be the one `flowrt episode metrics` reads
//! from the kept recording.

use flowrt_learn::eval::EvalReport;
use flowrt_tests::command;

const TIME_LIMIT_S: f64 = 4.0;

#[test]
fn the_time_limit_ends_an_unsuccessful_episode_and_the_report_names_its_measures() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("report.json");
    let recordings = dir.path().join("rec");
    let out = command("flowrt")
        .args(["eval", "--policy", "random", "--predictor", "random"])
        .args(["--task", "1", "--scenarios", "seen", "--episodes", "1"])
        .args(["--time-limit", &TIME_LIMIT_S.to_string(), "--json"])
        .arg(&json)
        .arg("--recordings")
        .arg(&recordings)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "flowrt eval failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("task 1 seen: success 0/1"), "{stdout}");

    let report: EvalReport =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!((report.task, report.scenario.as_str()), (1, "seen"));
    assert_eq!(report.time_limit_s, TIME_LIMIT_S);
    assert_eq!(report.episodes.len(), 1);
    let e = &report.episodes[0];
    assert!(!e.success && e.timed_out, "{e:?}");
    assert!(
        e.duration_s >= TIME_LIMIT_S,
        "ended before its limit: {e:?}"
    );
    // The world was read: the box starts on a marker, well away from the left goal.
    let start = e.start_distance_m.expect("sim/world gave a distance");
    assert!(start > 0.05, "{e:?}");
    // The servo asked for and received chunks from the policy, and executed their actions.
    assert!(
        e.count("Accepted") + e.count("Rejected") > 0,
        "no chunk reached the servo: {e:?}"
    );
    assert_eq!(
        (report.totals.episodes, report.totals.successes),
        (1, 0),
        "{:?}",
        report.totals
    );
    assert_eq!(report.totals.late, e.count("Late"));
    assert_eq!(report.totals.starved, e.count("Starved"));

    // The kept recording gives `flowrt episode metrics` the same jerkiness.
    let recording = e.recording.as_deref().expect("--recordings keeps the file");
    let metrics = command("flowrt")
        .args(["episode", "metrics", recording])
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&metrics.stdout);
    let expected = match e.jerkiness {
        Some(j) => format!(
            "jerkiness: {j:.6e} over {} executed actions",
            e.executed_actions
        ),
        None => format!("jerkiness: n/a ({} executed actions", e.executed_actions),
    };
    assert!(printed.contains(&expected), "{printed} vs {expected}");

    // `--table` reads the report back into its cell; the cells nothing measured say n/a.
    let table = dir.path().join("table.toml");
    let listing = format!(
        "episodes = 1\n[[report]]\nmethod = \"of\"\nfile = \"{}\"\n",
        json.display()
    );
    std::fs::write(&table, listing).unwrap();
    let out = command("flowrt")
        .args(["eval", "--table"])
        .arg(&table)
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{printed}");
    assert!(
        printed.contains("| OF (robot demos) | 0/1 (0%), J ")
            && printed.contains("| BC-0 | n/a | n/a |"),
        "{printed}"
    );
}

#[test]
fn a_missing_weights_file_is_named_before_anything_starts() {
    let out = command("flowrt")
        .args(["eval", "--policy", "/nonexistent/policy.safetensors"])
        .args(["--task", "1", "--episodes", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("policy weights /nonexistent/policy.safetensors: no such file"),
        "{stderr}"
    );
}
