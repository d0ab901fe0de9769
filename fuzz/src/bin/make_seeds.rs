//! Writes the seed corpora into `fuzz/corpus/<target>/` (or the directory given as the only
//! argument): real RTDE packages made by the crate's own `encode`, client data payloads, dashboard
//! answers, the shipped configs, chunk inputs in `chunk_input`'s layout and small MCAP episodes
//! written by `EpisodeWriter`. Not a fuzz target: `cargo afl run --bin make_seeds` or the built
//! binary, run from anywhere.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use flowrt_episode::{Channel, EpisodeWriter, RawImage};
use flowrt_fuzz::chunk_input::{ACCEPTED_BEFORE, Input, RAW_ACTIONS, RAW_ANCHOR, RAW_Q};
use flowrt_runtime::rtde::{
    ControllerVersion, FieldType, MAX_PACKAGE_LEN, Message, Recipe, SAMPLE_FIELDS, Value, encode,
    output_type,
};
use flowrt_runtime::schedule::ScheduleConfig;

fn write(dir: &Path, target: &str, name: &str, bytes: &[u8]) {
    let d = dir.join(target);
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join(name), bytes).unwrap();
}

fn package(msg: &Message<'_>) -> Vec<u8> {
    let mut buf = vec![0u8; MAX_PACKAGE_LEN];
    let n = encode(msg, &mut buf).expect("a seed package encodes");
    buf.truncate(n);
    buf
}

fn sample_recipe() -> Recipe {
    Recipe::new(
        1,
        SAMPLE_FIELDS
            .iter()
            .map(|n| output_type(n).unwrap())
            .collect(),
    )
}

/// A whole data package of the client's recipe: a running robot at `x`.
fn sample_package(x: f64, robot_mode: i32, safety_mode: i32) -> Vec<u8> {
    let r = sample_recipe();
    let mut buf = vec![0u8; r.package_len()];
    r.encode(&mut buf, |i, ty| match (i, ty) {
        (0, _) => Value::Double(12.5),
        (3 | 6, _) => Value::Vector6d([x, -0.5, 0.3, 0.0, 3.14, 0.0]),
        (7, _) => Value::Int32(robot_mode),
        (8, _) => Value::Int32(safety_mode),
        (11, _) => Value::Uint32(1),
        (12, _) => Value::Double(1.0),
        (13, _) => Value::Int32(2),
        (14, _) => Value::Int32(41),
        (15, _) => Value::Double(0.04),
        (_, FieldType::Vector6d) => Value::Vector6d([0.1, -1.2, 1.5, -1.9, -1.6, 0.0]),
        (_, FieldType::Uint32) => Value::Uint32(0),
        (_, FieldType::Int32) => Value::Int32(0),
        (_, FieldType::Double) => Value::Double(0.0),
        (_, other) => panic!("no seed value for {other:?}"),
    })
    .unwrap();
    buf
}

fn rtde(dir: &Path) {
    let t = "rtde_framer";
    let types: Vec<&str> = SAMPLE_FIELDS
        .iter()
        .map(|n| output_type(n).unwrap().name())
        .collect();
    let types = types.join(",");
    let names = SAMPLE_FIELDS.join(",");
    let version = ControllerVersion {
        major: 5,
        minor: 11,
        bugfix: 0,
        build: 0,
    };
    // The controller's side of a session, read 7 bytes at a time.
    let mut controller = vec![6u8];
    for msg in [
        Message::ProtocolVersionReply { accepted: true },
        Message::ControllerVersion(version),
        Message::SetupOutputsReply {
            recipe_id: 1,
            types: &types,
        },
        Message::SetupInputsReply {
            recipe_id: 2,
            types: "INT32,INT32,DOUBLE,DOUBLE,DOUBLE,DOUBLE,DOUBLE,DOUBLE,DOUBLE",
        },
        Message::StartReply { accepted: true },
        Message::Text {
            message: "protective stop",
            source: "Controller",
            level: 2,
        },
    ] {
        controller.extend(package(&msg));
    }
    controller.extend(sample_package(0.1, 7, 1));
    controller.extend(sample_package(0.1005, 7, 1));
    write(dir, t, "controller_session", &controller);
    // The client's side, one read of 256 bytes.
    let mut client = vec![255u8];
    for msg in [
        Message::RequestProtocolVersion { version: 2 },
        Message::GetControllerVersion,
        Message::SetupOutputs {
            frequency_hz: 500.0,
            names: &names,
        },
        Message::SetupInputs {
            names: "input_int_register_24,input_double_register_24",
        },
        Message::Start,
        Message::Pause,
    ] {
        client.extend(package(&msg));
    }
    write(dir, t, "client_session", &client);
    // Single packages, whole (the first byte also starts the stream split into 1-byte reads).
    write(
        dir,
        t,
        "data",
        &[&[0u8][..], &sample_package(0.2, 7, 3)].concat(),
    );
    write(
        dir,
        t,
        "data_recipe2",
        &[
            &[15u8][..],
            &package(&Message::Data {
                recipe_id: 2,
                payload: &[1, 0, 0, 0, 7, 9],
            }),
        ]
        .concat(),
    );
    write(
        dir,
        t,
        "pause_reply",
        &[
            &[2u8][..],
            &package(&Message::PauseReply { accepted: false }),
        ]
        .concat(),
    );
    // A stream that breaks: a header announcing 2 bytes after a good package.
    write(
        dir,
        t,
        "broken",
        &[
            &[3u8][..],
            &package(&Message::Start)[..],
            &[0, 2, b'S', 0, 3],
        ]
        .concat(),
    );
}

fn recipe(dir: &Path) {
    let t = "rtde_recipe";
    let payload = |p: Vec<u8>| p[4..].to_vec();
    let r = sample_recipe();
    write(
        dir,
        t,
        "running",
        &[&[1u8][..], &payload(sample_package(0.1, 7, 1))].concat(),
    );
    write(
        dir,
        t,
        "protective_stop",
        &[&[1u8][..], &payload(sample_package(0.3, 7, 3))].concat(),
    );
    write(
        dir,
        t,
        "wrong_recipe",
        &[&[2u8][..], &payload(sample_package(0.1, 5, 1))].concat(),
    );
    write(dir, t, "short", &[1u8, 0, 0, 0, 0]);
    let types: Vec<&str> = r.types().iter().map(|t| t.name()).collect();
    write(
        dir,
        t,
        "setup_reply",
        format!("\x01{}", types.join(",")).as_bytes(),
    );
    let mut bad = types.clone();
    bad[3] = "NOT_FOUND";
    write(
        dir,
        t,
        "setup_reply_not_found",
        format!("\x01{}", bad.join(",")).as_bytes(),
    );
}

fn dashboard(dir: &Path) {
    let t = "dashboard_modes";
    for (name, text) in [
        ("robotmode", "Robotmode: RUNNING\n"),
        ("safetymode", "Safetymode: PROTECTIVE_STOP\n"),
        ("word", "POWER_OFF"),
        ("runtime", "PLAYING"),
        ("greeting", "Connected: Universal Robots Dashboard Server\n"),
    ] {
        write(dir, t, name, text.as_bytes());
    }
    write(
        dir,
        t,
        "codes",
        &[0, 0, 0, 7, 0, 0, 0, 3, 0xff, 0xff, 0xff, 0xff],
    );
}

fn config(dir: &Path) {
    let t = "config_reader";
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    for entry in std::fs::read_dir(&root).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let name = path.file_name().unwrap().to_str().unwrap().to_owned();
            write(dir, t, &name, &std::fs::read(&path).unwrap());
        }
    }
    // AFL skips empty seeds: a file with nothing but a comment.
    write(dir, t, "empty.toml", b"# every key at its default\n");
    write(
        dir,
        t,
        "cadence.toml",
        b"[cadence]\nh_e = 8\nmode = \"sync\"\n",
    );
    write(
        dir,
        t,
        "bad.toml",
        b"[cadence]\nh_e = 20\n[servo]\nrate_hz = 0\nbogus = 1\n",
    );
    write(
        dir,
        t,
        "ursim.toml",
        b"[robot]\nmodel = \"ur5\"\n[ursim]\ncontroller_version = [5, 15, 1, 7]\n",
    );
}

fn chunks(dir: &Path) {
    let t = "chunk_plan";
    let config = rt_config::Config::embedded();
    let cfg = ScheduleConfig::from_config(&config);
    let bytes = |i: &Input| i.to_bytes(cfg.max_step_m, cfg.max_step_rad, cfg.gripper_max_m);
    let step = [0.004, 0.0, -0.002, 0.0, 0.0, 0.01, 0.04];
    let base = Input {
        flags: 0,
        anchor: [0.0; 6],
        q_now: [0.0; 6],
        len: cfg.h_a as u32,
        dt_ns: cfg.action_dt_ns,
        t_obs: 40_000_000,
        contract: 1,
        chunk_id: 7,
        request_seq: 0,
        issued: 0,
        before: (0, 0, 0),
        now_offset_ns: 2_000_000,
        actions: vec![step; cfg.h_a],
    };
    write(dir, t, "accepted", &bytes(&base));
    write(
        dir,
        t,
        "answers_request",
        &bytes(&Input {
            flags: ACCEPTED_BEFORE,
            request_seq: 5,
            issued: 5,
            before: (4, 140_000_000, 6),
            ..base.clone_with(cfg.h_e)
        }),
    );
    let (p, r) = (
        config.world.home_tcp_m,
        config.world.home_rotation_vector_rad,
    );
    write(
        dir,
        t,
        "raw_anchor_and_actions",
        &bytes(&Input {
            flags: RAW_ANCHOR | RAW_ACTIONS,
            anchor: [p[0], p[1], p[2], r[0], r[1], r[2]],
            ..base.clone_with(cfg.h_a)
        }),
    );
    write(
        dir,
        t,
        "raw_joints",
        &bytes(&Input {
            flags: RAW_Q,
            q_now: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
            ..base.clone_with(cfg.h_a)
        }),
    );
    write(
        dir,
        t,
        "leaves_workspace",
        &bytes(&Input {
            actions: vec![[0.0, 0.0, -0.025, 0.0, 0.0, 0.0, 0.0]; cfg.h_a],
            ..base.clone_with(cfg.h_a)
        }),
    );
    write(
        dir,
        t,
        "too_old",
        &bytes(&Input {
            t_obs: cfg.max_obs_age_ns + 1,
            ..base.clone_with(cfg.h_a)
        }),
    );
}

/// `Input` has no `Clone` (it lives in the library for both sides); a copy with `len` actions.
trait CloneWith {
    fn clone_with(&self, len: usize) -> Self;
}

impl CloneWith for Input {
    fn clone_with(&self, len: usize) -> Self {
        Input {
            flags: self.flags,
            anchor: self.anchor,
            q_now: self.q_now,
            len: len as u32,
            dt_ns: self.dt_ns,
            t_obs: self.t_obs,
            contract: self.contract,
            chunk_id: self.chunk_id,
            request_seq: self.request_seq,
            issued: self.issued,
            before: self.before,
            now_offset_ns: self.now_offset_ns,
            actions: self.actions[..len.min(self.actions.len())].to_vec(),
        }
    }
}

fn episode(path: &Path, compression: rt_config::Compression, finish: bool) -> Vec<u8> {
    let mut w = EpisodeWriter::create(path, compression, 1).unwrap();
    let pixels = [0u8, 64, 128, 255];
    w.write_image(
        Channel::FramesAgent,
        RawImage {
            stamp_unix_ns: 0,
            frame_id: "agent",
            width: 2,
            height: 2,
            encoding: "mono8",
            step: 2,
            data: &pixels,
        },
        1_000,
        900,
    )
    .unwrap();
    let chunk = serde_json::json!({
        "chunk_id": 1, "obs_seq": 3, "t_obs_ns": 900, "dt_ns": 100_000_000, "request_seq": 1,
        "producer_start_ns": 950, "producer_end_ns": 990,
        "actions": [[0.004, 0.0, -0.002, 0.0, 0.0, 0.01, 0.04], [0.004, 0.0, -0.002, 0.0, 0.0, 0.01, 0.04]],
    });
    w.write_json(Channel::Actions, &chunk, 1_000, 990).unwrap();
    for k in 0..3u64 {
        let zeros = [0.0f64; 6];
        let state = serde_json::json!({
            "seq": k, "host_ns": 1_000 + k, "controller_time_s": 1.5, "tcp_pose": [0.1, -0.5, 0.3, 0.0, 3.14, 0.0],
            "tcp_speed": zeros, "q": zeros, "qd": zeros, "target_pose": [0.1, -0.5, 0.3, 0.0, 3.14, 0.0],
            "gripper_width_m": 0.04, "gripper_target_m": 0.04, "speed_scaling": 1.0, "robot_mode": 7,
            "safety_mode": 1, "runtime_state": 2, "safety_status_bits": 1, "chunk_id": 1,
            "action_index": if k == 0 { None } else { Some(k - 1) },
        });
        w.write_json(Channel::RobotState, &state, 1_000 + k, 1_000 + k)
            .unwrap();
    }
    let event = serde_json::json!({
        "seq": 1, "t_ns": 1_001, "kind": "Accepted", "reason": "None", "chunk_id": 1, "value": 0.0,
    });
    w.write_json(Channel::ServoEvents, &event, 1_001, 1_001)
        .unwrap();
    let request = serde_json::json!({
        "seq": 2, "request_ns": 1_002, "needed_by_ns": 2_000, "current_chunk_id": 1,
    });
    w.write_json(Channel::InferRequest, &request, 1_002, 1_002)
        .unwrap();
    if finish {
        let summary = BTreeMap::from([("h_e".to_owned(), "4".to_owned())]);
        w.finish(&summary).unwrap();
    } else {
        drop(w);
    }
    std::fs::read(path).unwrap()
}

fn mcap(dir: &Path) {
    let t = "mcap_reader";
    let tmp = std::env::temp_dir().join(format!("flowrt-make-seeds-{}.mcap", std::process::id()));
    for (name, compression) in [
        ("none.mcap", rt_config::Compression::None),
        ("lz4.mcap", rt_config::Compression::Lz4),
        ("zstd.mcap", rt_config::Compression::Zstd),
    ] {
        let bytes = episode(&tmp, compression, true);
        write(dir, t, name, &bytes);
        if name == "none.mcap" {
            // A recorder killed mid-write: no index, no summary, cut inside a record.
            write(dir, t, "truncated.mcap", &bytes[..bytes.len() * 2 / 3]);
            // A damaged middle: bytes overwritten inside the data section.
            let mut corrupt = bytes.clone();
            let at = corrupt.len() / 3;
            corrupt[at..at + 16].fill(0xff);
            write(dir, t, "corrupt.mcap", &corrupt);
        }
    }
    let _ = std::fs::remove_file(&tmp);
}

fn main() {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus"));
    rtde(&dir);
    recipe(&dir);
    dashboard(&dir);
    config(&dir);
    chunks(&dir);
    mcap(&dir);
    println!("seeds written to {}", dir.display());
}
