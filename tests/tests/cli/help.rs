//! What `--help` tells a user: `flowrt` describes itself and gives an example per subcommand;
//! every service says what it is and takes the same `--config` and `--summary-json`.

use flowrt_tests::command;

fn help(binary: &str) -> String {
    let out = command(binary).arg("--help").output().unwrap();
    assert!(out.status.success(), "{binary} --help");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn flowrt_help_lists_every_subcommand_with_an_example() {
    let text = help("flowrt");
    assert!(
        text.contains("Universal Robots arm, in hard real time"),
        "{text}"
    );
    let examples = &text[text.find("Examples:").expect("an examples section")..];
    for sub in ["up", "config", "episode", "demos", "train", "eval"] {
        assert!(
            text.contains(&format!("\n  {sub} ")),
            "{sub} not listed:\n{text}"
        );
        assert!(
            examples.contains(&format!("flowrt {sub} ")),
            "no example of {sub}:\n{text}"
        );
    }
}

#[test]
fn every_service_describes_itself_and_shares_the_lifecycle_flags() {
    for (binary, says) in [
        ("flowrt-servo", "500 Hz servo"),
        ("flowrt-camera", "cameras"),
        ("flowrt-predictor", "object-flow predictor"),
        ("flowrt-policy", "diffusion policy"),
        ("flowrt-recorder", "recorder"),
        ("flowrt-ursim", "controller simulator"),
    ] {
        let text = help(binary);
        let first = text.lines().next().unwrap_or_default();
        assert!(first.contains(says), "{binary}: {first}");
        assert!(
            text.contains("--config <FILE>") && text.contains("--summary-json <FILE>"),
            "{binary}:\n{text}"
        );
    }
}
