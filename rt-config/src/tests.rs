//! One test per rule: each feeds a file that breaks exactly that rule and checks the error names
//! the key (and the other key of a contradiction).

use std::path::Path;

use crate::{Config, ConfigErrors, Mode, PolicyBackend, RobotKind};

fn load(text: &str) -> Result<Config, ConfigErrors> {
    Config::from_toml_str(text, "test.toml")
}

fn errors(text: &str) -> ConfigErrors {
    load(text).expect_err("the file should be rejected")
}

#[test]
fn embedded_default_is_valid_and_simulated() {
    let cfg = Config::embedded();
    assert_eq!(cfg.robot.kind, RobotKind::Sim);
    assert_eq!(
        (
            cfg.cadence.h_o,
            cfg.cadence.h_f,
            cfg.cadence.h_a,
            cfg.cadence.h_e
        ),
        (3, 16, 16, 4)
    );
    assert_eq!(cfg.cadence.mode, Mode::Pipelined);
    assert!(!cfg.rt.servo.required);
    // The shipped task-1 pair, found next to the source tree whatever the working directory.
    for w in [&cfg.predictor.model.weights, &cfg.policy.model.weights] {
        let path = std::path::Path::new(w.as_str());
        assert!(path.is_absolute() && path.is_file(), "{w}");
        assert!(path.parent().unwrap().ends_with("weights/task1"), "{w}");
    }
}

#[test]
fn weights_named_by_a_file_given_by_a_relative_path_survive_a_copy_elsewhere() {
    // `flowrt up --config config/task3.toml` from the repository root: the services read a copy
    // of the effective configuration in a temporary directory. (Tests run in the crate's root.)
    let cfg = Config::from_file("../config/task3.toml").unwrap();
    let copy_dir = tempfile::tempdir().unwrap();
    let copy = copy_dir.path().join("flowrt.toml");
    std::fs::write(&copy, cfg.to_toml()).unwrap();
    let copied = Config::from_file(&copy).unwrap();
    for w in [
        &copied.predictor.model.weights,
        &copied.policy.model.weights,
    ] {
        let path = std::path::Path::new(w.as_str());
        assert!(path.is_absolute() && path.is_file(), "{w}");
        assert!(path.parent().unwrap().ends_with("weights/task3"), "{w}");
    }
}

#[test]
fn a_config_given_by_a_bare_file_name_resolves_against_the_working_directory() {
    // `cd config && flowrt up --config task3.toml`: the file's parent is the empty path.
    let cwd = std::env::current_dir().unwrap();
    assert_eq!(crate::absolute_dir_of(Path::new("task3.toml")), cwd);
    assert_eq!(
        crate::absolute_dir_of(Path::new("../config/task3.toml")),
        cwd.join("../config")
    );
}

#[test]
fn an_empty_file_gives_the_paper_defaults() {
    let cfg = load("").unwrap();
    assert_eq!(cfg, Config::default());
    assert_eq!(cfg.cadence.action_dt_ns(), 100_000_000);
    assert_eq!(cfg.servo.period_ns(), 2_000_000);
}

#[test]
fn the_effective_config_round_trips_through_toml() {
    let cfg = Config::embedded();
    assert_eq!(load(&cfg.to_toml()).unwrap(), cfg);
}

#[test]
fn h_e_above_h_a_names_both_keys() {
    let e = errors("[cadence]\nh_e = 20\n");
    let text = e.to_string();
    assert!(text.contains("test.toml"), "{text}");
    assert!(text.contains("cadence.h_e = 20"), "{text}");
    assert!(text.contains("cadence.h_a"), "{text}");
    assert_eq!(e.problems.len(), 1);
}

#[test]
fn h_a_must_be_a_multiple_of_4() {
    let e = errors("[cadence]\nh_a = 14\nh_e = 4\n");
    assert_eq!(e.problems[0].key, "cadence.h_a");
    assert!(e.problems[0].message.contains("multiple of 4"));
}

#[test]
fn misspelt_key_is_named_with_the_closest_valid_key() {
    let e = errors("[cadence]\nh_ee = 4\n");
    let text = e.to_string();
    assert!(text.contains("cadence.h_ee"), "{text}");
    assert!(text.contains("did you mean 'cadence.h_e'"), "{text}");
    let e = errors("[servo]\nrate_hz = 500\nlookahead_tim_s = 0.1\n");
    assert!(
        e.to_string()
            .contains("did you mean 'servo.lookahead_time_s'"),
        "{e}"
    );
}

#[test]
fn unknown_section_is_named() {
    let e = errors("[sevro]\nrate_hz = 500\n");
    assert!(e.to_string().contains("did you mean 'servo'"), "{e}");
}

#[test]
fn three_mistakes_give_three_errors() {
    let e = errors("[cadence]\nh_ee = 4\nmode = \"fast\"\n[servo]\nrate_hz = \"500\"\n");
    assert_eq!(e.problems.len(), 3, "{e}");
    let keys: Vec<&str> = e.problems.iter().map(|p| p.key.as_str()).collect();
    assert!(keys.contains(&"cadence.h_ee"));
    assert!(keys.contains(&"cadence.mode"));
    assert!(keys.contains(&"servo.rate_hz"));
}

#[test]
fn wrong_types_are_named_with_what_was_expected() {
    let e = errors("[servo]\nrate_hz = \"500\"\n");
    assert!(
        e.to_string().contains("expected an integer, found string"),
        "{e}"
    );
    let e = errors("[robot]\nhost = 5\n");
    assert!(e.to_string().contains("expected a string"), "{e}");
    let e = errors("[servo]\nworkspace_min_m = [0, 1]\n");
    assert!(e.to_string().contains("array of 3 numbers"), "{e}");
    let e = errors("cadence = 3\n");
    assert!(e.to_string().contains("expected a table"), "{e}");
}

#[test]
fn out_of_range_values_are_named_with_the_range() {
    let e = errors("[servo]\ngain = 50\n");
    assert_eq!(e.problems[0].key, "servo.gain");
    assert!(e.problems[0].message.contains("100..=2000"));
    let e = errors("[cadence]\nh_o = 0\n");
    assert_eq!(e.problems[0].key, "cadence.h_o");
}

#[test]
fn bad_choice_lists_the_valid_ones() {
    let e = errors("[robot]\nmodel = \"ur10\"\n");
    assert!(e.to_string().contains("\"ur5e\", \"ur5\""), "{e}");
}

#[test]
fn real_ur_needs_125_or_500_hz() {
    errors("[robot]\nkind = \"ur\"\n[servo]\nrate_hz = 250\n");
    load("[robot]\nkind = \"sim\"\n[servo]\nrate_hz = 250\nwatchdog_ms = 50\n").unwrap();
    load("[robot]\nkind = \"ur\"\n[servo]\nrate_hz = 125\n").unwrap();
}

#[test]
fn a_real_cb3_ur5_streams_only_125_hz() {
    let e = errors("[robot]\nkind = \"ur\"\nmodel = \"ur5\"\n[servo]\nrate_hz = 500\n");
    assert_eq!(e.problems[0].key, "servo.rate_hz");
    assert!(e.to_string().contains("robot.model"), "{e}");
}

#[test]
fn inverted_workspace_box_is_rejected() {
    let e = errors(
        "[servo]\nworkspace_min_m = [0.5, -0.9, 0.0]\nworkspace_max_m = [-0.5, -0.2, 0.6]\n",
    );
    assert!(e.to_string().contains("inverted"), "{e}");
    assert!(e.to_string().contains("servo.workspace_max_m"), "{e}");
}

#[test]
fn exec_latency_must_fit_in_the_executed_window() {
    let e = errors("[cadence]\nh_e = 4\naction_dt_ms = 50\nexec_latency_ms = 250\n");
    assert_eq!(e.problems[0].key, "cadence.exec_latency_ms");
    assert!(
        e.to_string()
            .contains("cadence.h_e * cadence.action_dt_ms (200 ms)"),
        "{e}"
    );
}

#[test]
fn servo_cpus_are_exclusive_when_required() {
    let text = "[rt.servo]\ncpus = [1]\nrequired = true\n[rt.policy]\ncpus = [0, 1]\n";
    let e = errors(text);
    assert_eq!(e.problems[0].key, "rt.policy.cpus");
    // Not required: sharing is allowed (a laptop).
    load(&text.replace("required = true", "required = false")).unwrap();
}

#[test]
fn gripper_range_must_not_be_inverted() {
    let e = errors("[servo]\ngripper_min_m = 0.09\ngripper_max_m = 0.05\n");
    assert_eq!(e.problems[0].key, "servo.gripper_min_m");
}

#[test]
fn watchdog_shorter_than_two_periods_is_rejected() {
    let e = errors("[servo]\nrate_hz = 125\nwatchdog_ms = 10\n");
    assert_eq!(e.problems[0].key, "servo.watchdog_ms");
}

#[test]
fn hardware_camera_needs_a_device() {
    let e = errors("[cameras.hand]\nbackend = \"v4l2\"\n");
    assert_eq!(e.problems[0].key, "cameras.hand.device");
    load("[cameras.hand]\nbackend = \"v4l2\"\ndevice = \"/dev/video2\"\n").unwrap();
}

#[test]
fn model_device_must_be_cpu_or_cuda() {
    let e = errors("[policy]\ndevice = \"gpu\"\n");
    assert_eq!(e.problems[0].key, "policy.device");
    load("[policy]\ndevice = \"cuda:0\"\n").unwrap();
}

#[test]
fn text_encoder_defaults_to_seeded_and_must_not_be_empty() {
    assert_eq!(load("").unwrap().predictor.text_encoder, "seeded");
    let e = errors("[predictor]\ntext_encoder = \"\"\n");
    assert_eq!(e.problems[0].key, "predictor.text_encoder");
}

#[test]
fn bus_namespace_must_be_a_plain_name() {
    let e = errors("[bus]\nnamespace = \"a/b\"\n");
    assert_eq!(e.problems[0].key, "bus.namespace");
}

#[test]
fn invalid_toml_is_reported_not_panicked() {
    let e = errors("[cadence\nh_e = 4\n");
    assert!(e.to_string().contains("not valid TOML"), "{e}");
}

#[test]
fn unreadable_file_names_the_path() {
    let e = Config::from_file("/nonexistent/flowrt.toml").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/flowrt.toml"), "{e}");
}

mod prop {
    use proptest::prelude::*;

    proptest! {
        // Whatever the text, loading returns a result: it never panics.
        #[test]
        fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
            let _ = super::load(&text);
        }

        #[test]
        fn arbitrary_cadence_values_never_panic(h_e in -5i64..100, h_a in -5i64..100, dt in -1.0f64..2000.0) {
            let _ = super::load(&format!("[cadence]\nh_e = {h_e}\nh_a = {h_a}\naction_dt_ms = {dt}\n"));
        }
    }
}

#[test]
fn ursim_defaults_follow_the_model() {
    let cfg = load("").unwrap();
    assert_eq!(
        cfg.ursim.controller_version_for(cfg.robot.model),
        [5, 11, 0, 0]
    );
    let cfg = load("[robot]\nmodel = \"ur5\"\n").unwrap();
    assert_eq!(
        cfg.ursim.controller_version_for(cfg.robot.model),
        [3, 15, 0, 0]
    );
    let cfg = load("[ursim]\ncontroller_version = [5, 15, 1, 7]\n").unwrap();
    assert_eq!(cfg.ursim.controller_version, Some([5, 15, 1, 7]));
    assert_eq!(load(&cfg.to_toml()).unwrap(), cfg);
}

#[test]
fn ursim_controller_version_needs_four_numbers() {
    let e = errors("[ursim]\ncontroller_version = [5, 11]\n");
    assert_eq!(e.problems[0].key, "ursim.controller_version");
    assert!(e.to_string().contains("four numbers"), "{e}");
}

#[test]
fn ursim_controller_version_must_match_the_model() {
    let e = errors("[robot]\nmodel = \"ur5\"\n[ursim]\ncontroller_version = [5, 11, 0, 0]\n");
    assert_eq!(e.problems[0].key, "ursim.controller_version");
    assert!(e.to_string().contains("robot.model"), "{e}");
    let e = errors("[ursim]\ncontroller_version = [3, 15, 0, 0]\n");
    assert_eq!(e.problems[0].key, "ursim.controller_version");
}

#[test]
fn ursim_inverted_workspace_box_is_rejected() {
    let e =
        errors("[ursim]\nworkspace_min_m = [0.0, 0.0, 0.0]\nworkspace_max_m = [1.0, -1.0, 1.0]\n");
    assert_eq!(e.problems[0].key, "ursim.workspace_min_m");
    assert!(e.to_string().contains("ursim.workspace_max_m"), "{e}");
}

#[test]
fn ursim_start_joints_must_be_within_a_turn() {
    let e = errors("[ursim]\nstart_q_rad = [0, 0, 0, 0, 0, 7]\n");
    assert_eq!(e.problems[0].key, "ursim.start_q_rad");
}

#[test]
fn cameras_at_different_rates_name_the_hand_fps() {
    let e = errors("[cameras.agent]\nfps = 30\n[cameras.hand]\nfps = 15\n");
    assert_eq!(e.problems[0].key, "cameras.hand.fps");
    assert!(e.problems[0].message.contains("cameras.agent.fps"));
}

#[test]
fn world_home_pose_defaults_to_pointing_down_and_must_be_three_numbers() {
    let cfg = load("").unwrap();
    assert_eq!(cfg.world.home_tcp_m, [0.0, -0.35, 0.30]);
    assert_eq!(
        cfg.world.home_rotation_vector_rad,
        [std::f64::consts::PI, 0.0, 0.0]
    );
    let e = errors("[world]\nhome_tcp_m = [0.0, -0.4]\n");
    assert_eq!(e.problems[0].key, "world.home_tcp_m");
    let e = errors("[world]\nhome_rotation_vector_rad = [9.0, 0.0, 0.0]\n");
    assert_eq!(e.problems[0].key, "world.home_rotation_vector_rad");
}

#[test]
fn policy_backend_defaults_to_rust_and_takes_external() {
    assert_eq!(load("").unwrap().policy.backend, PolicyBackend::Rust);
    let cfg = load("[policy]\nbackend = \"external\"\n").unwrap();
    assert_eq!(cfg.policy.backend, PolicyBackend::External);
    let e = errors("[policy]\nbackend = \"torch\"\n").to_string();
    assert!(
        e.contains("policy.backend") && e.contains("\"external\""),
        "{e}"
    );
}

#[test]
fn ddim_eta_defaults_to_stochastic_and_stays_within_0_and_1() {
    assert_eq!(load("").unwrap().policy.ddim_eta, 1.0);
    assert_eq!(
        load("[policy]\nddim_eta = 0.0\n").unwrap().policy.ddim_eta,
        0.0
    );
    let e = errors("[policy]\nddim_eta = 1.5\n");
    assert_eq!(e.problems[0].key, "policy.ddim_eta");
}

#[test]
fn relative_weights_paths_are_relative_to_the_file_that_names_them() {
    let dir = std::env::temp_dir().join(format!("rt-config-weights-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("task.toml");
    let text = "[predictor]\nweights = \"w/pi_f.safetensors\"\n[policy]\nweights = \"/abs/pi_g.safetensors\"\n";
    std::fs::write(&path, text).unwrap();
    let cfg = Config::from_file(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(
        cfg.predictor.model.weights,
        dir.join("w/pi_f.safetensors").display().to_string()
    );
    assert_eq!(cfg.policy.model.weights, "/abs/pi_g.safetensors");
    assert!(load("").unwrap().policy.model.random_weights());
}

#[test]
fn a_teleop_speed_the_servo_cannot_reach_is_refused_naming_both_keys() {
    let e = errors("[teleop]\nmax_lin_m_s = 0.3\n[servo]\nmax_lin_vel_m_s = 0.2\n").to_string();
    assert!(
        e.contains("teleop.max_lin_m_s") && e.contains("servo.max_lin_vel_m_s"),
        "{e}"
    );
    let e =
        errors("[teleop]\nh_e = 2\n[cadence]\naction_dt_ms = 10\nexec_latency_ms = 25\nh_e = 4\n")
            .to_string();
    assert!(e.contains("teleop.h_e * cadence.action_dt_ms"), "{e}");
}

#[test]
fn recorder_episodes_are_timed_unless_commanded() {
    assert_eq!(load("").unwrap().recorder.episodes, crate::Episodes::Timed);
    let cfg = load("[recorder]\nepisodes = \"commanded\"\n").unwrap();
    assert_eq!(cfg.recorder.episodes, crate::Episodes::Commanded);
    assert!(
        errors("[recorder]\nepisodes = \"manual\"\n")
            .to_string()
            .contains("recorder.episodes")
    );
}
