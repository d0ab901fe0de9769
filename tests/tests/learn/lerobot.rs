//! `flowrt export lerobot` and `flowrt import lerobot` as a user runs them, on robot demos the
//! test records: the export is checked against LeRobot v3.0 as written (info.json keys, the
//! parquet schemas read back with a parquet reader, the videos decoded with the frame count and
//! fps the metadata says; with `FLOWRT_LEROBOT_PYTHON` also by pyarrow, PyAV and lerobot's own
//! `LeRobotDataset`), then imported back: states and actions as exported within float precision,
//! frames within the codec's loss (PSNR), and the loader reads as many steps as the original.

use std::path::{Path, PathBuf};
use std::process::Output;

use flowrt_episode::{Channel, Recording};
use flowrt_learn::lerobot::info::Info;
use flowrt_learn::lerobot::parquet::Table;
use flowrt_learn::{LoadOptions, load};
use flowrt_tests::command;
use foxglove::Decode;

fn run(args: &[&str]) -> Output {
    command("flowrt")
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("flowrt runs")
}

fn ok(o: Output, what: &str) -> serde_json::Value {
    assert!(
        o.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null)
}

/// The agent (or hand) frames of an episode, by capture time, as packed RGB.
fn frames(path: &Path, channel: Channel) -> Vec<(u64, u32, u32, Vec<u8>)> {
    let rec = Recording::open(path).unwrap();
    let mut out: Vec<_> = rec
        .messages()
        .unwrap()
        .filter(|m| m.channel.topic == channel.topic())
        .map(|m| {
            let img = foxglove::messages::RawImage::decode(&m.data[..]).unwrap();
            let (w, h, step) = (img.width, img.height, img.step as usize);
            let mut rgb = Vec::with_capacity((w * h * 3) as usize);
            for y in 0..h as usize {
                rgb.extend_from_slice(&img.data[y * step..y * step + w as usize * 3]);
            }
            (m.publish_time, w, h, rgb)
        })
        .collect();
    out.sort_by_key(|f| f.0);
    out
}

/// Squared error and values compared, for a pooled PSNR.
fn sse(a: &[u8], b: &[u8]) -> (f64, u64) {
    assert_eq!(a.len(), b.len());
    let e = a
        .iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum();
    (e, a.len() as u64)
}

fn psnr(sse: f64, n: u64) -> f64 {
    10.0 * (255.0f64 * 255.0 / (sse / n as f64).max(1e-12)).log10()
}

/// `a - b` with angles (elements 3..6) wrapped to (-pi, pi].
fn diff(a: &[f64], b: &[f64], k: usize) -> f64 {
    let d = a[k] - b[k];
    if (3..6).contains(&k) {
        (d + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
    } else {
        d
    }
}

fn python_check(root: &Path) {
    let Ok(python) = std::env::var("FLOWRT_LEROBOT_PYTHON") else {
        assert!(
            std::env::var("FLOWRT_REQUIRE_LEROBOT").as_deref() != Ok("1"),
            "FLOWRT_REQUIRE_LEROBOT=1 but FLOWRT_LEROBOT_PYTHON names no interpreter (a venv with lerobot==0.4.4)"
        );
        eprintln!(
            "skipped the pyarrow/PyAV/lerobot checks: set FLOWRT_LEROBOT_PYTHON to a python with lerobot==0.4.4"
        );
        return;
    };
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../python/tests/check_lerobot.py");
    let o = std::process::Command::new(&python)
        .arg(&script)
        .arg(root)
        .env("HF_HUB_OFFLINE", "1")
        .output()
        .unwrap_or_else(|e| panic!("{python} does not run: {e}"));
    let out = String::from_utf8_lossy(&o.stdout);
    eprintln!("check_lerobot.py: {out}");
    assert!(
        o.status.success(),
        "check_lerobot.py failed:\n{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(report["ok"], true);
    assert!(
        report["lerobot"].is_string(),
        "lerobot did not load it: {report}"
    );
}

#[test]
fn robot_demos_round_trip_through_a_lerobot_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let demos = dir.path().join("demos");
    let demos_s = demos.to_str().unwrap();
    ok(
        run(&[
            "demos",
            "--task",
            "1",
            "--count",
            "2",
            "--seed",
            "3",
            "--embodiment",
            "robot",
            "--time-limit",
            "30",
            "--out",
            demos_s,
        ]),
        "flowrt demos (robot)",
    );
    // A human demo beside them is skipped with a message.
    ok(
        run(&[
            "demos",
            "--task",
            "1",
            "--count",
            "1",
            "--embodiment",
            "human",
            "--behavior",
            "slide",
            "--out",
            demos_s,
        ]),
        "flowrt demos (human)",
    );

    let ds = dir.path().join("lerobot");
    let ds_s = ds.to_str().unwrap();
    let report = ok(
        run(&[
            "export",
            "lerobot",
            demos_s,
            "--out",
            ds_s,
            "--with-flow",
            "--repo-id",
            "flowrt/test",
        ]),
        "flowrt export lerobot",
    );
    eprintln!("export: {report}");
    assert_eq!(report["episodes"], 2);
    assert_eq!(report["skipped"].as_array().unwrap().len(), 1);
    assert_eq!(report["fps"], 10);

    // info.json as the format has it.
    let info = Info::read(&ds).unwrap();
    assert_eq!(info.codebase_version, "v3.0");
    assert_eq!((info.total_episodes, info.total_tasks), (2, 1));
    let keys: Vec<&str> = info.features.0.iter().map(|(k, _)| k.as_str()).collect();
    for k in [
        "observation.state",
        "action",
        "observation.images.agent",
        "observation.images.hand",
        "observation.images.object_mask",
        "timestamp",
        "frame_index",
        "episode_index",
        "index",
        "task_index",
    ] {
        assert!(keys.contains(&k), "{k} not in {keys:?}");
    }
    let block = info.flowrt.clone().unwrap();
    assert_eq!(
        (
            block.action_convention.kind.as_str(),
            block.action_convention.frame.as_str()
        ),
        ("delta", "base")
    );
    // The data file read back with the parquet crate: HF's schema, one row per frame.
    let data = Table::read(&ds.join("data/chunk-000/file-000.parquet")).unwrap();
    assert_eq!(data.rows() as u64, info.total_frames);
    let state_type = data
        .schema
        .field_with_name("observation.state")
        .unwrap()
        .data_type()
        .to_string();
    assert!(
        state_type.starts_with("FixedSizeList(7 x Float32"),
        "{state_type}"
    );
    assert!(data.metadata.iter().any(|(k, _)| k == "huggingface"));
    let episodes = Table::read(&ds.join("meta/episodes/chunk-000/file-000.parquet")).unwrap();
    assert_eq!(
        episodes.ints("length").unwrap().iter().sum::<i64>() as u64,
        info.total_frames
    );
    // Each video: decodable, as many frames as the dataset, at its fps.
    for key in [
        "observation.images.agent",
        "observation.images.hand",
        "observation.images.object_mask",
    ] {
        let path = ds.join(format!("videos/{key}/chunk-000/file-000.mp4"));
        let mut r = flowrt_learn::video::Mp4Reader::open(&path).unwrap();
        assert_eq!(r.info().frames, info.total_frames, "{key}");
        assert!((r.info().fps - 10.0).abs() < 1e-6, "{key}: {:?}", r.info());
        let mut n = 0u64;
        while let Some((t, f)) = r.next_frame().unwrap() {
            assert!(
                (t - n as f64 / 10.0).abs() < 1e-4,
                "{key} frame {n} at {t} s"
            );
            assert_eq!((f.width, f.height), (640, 480));
            n += 1;
        }
        assert_eq!(n, info.total_frames, "{key}");
    }
    python_check(&ds);

    // A map naming a feature the dataset lacks: the error lists what it has.
    let bad_map = dir.path().join("bad.toml");
    std::fs::write(&bad_map, "agent = \"observation.images.front\"\n").unwrap();
    let o = run(&[
        "import",
        "lerobot",
        ds_s,
        "--out",
        dir.path().join("x").to_str().unwrap(),
        "--map",
        bad_map.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("observation.images.front")
            && err.contains("observation.images.agent: video [480, 640, 3]")
            && err.contains("observation.state: float32 [7]")
            && err.contains("--map"),
        "{err}"
    );

    // Import, then the imported copy against the original.
    let back = dir.path().join("imported");
    let report = ok(
        run(&["import", "lerobot", ds_s, "--out", back.to_str().unwrap()]),
        "flowrt import lerobot",
    );
    eprintln!("import: {report}");
    let imported: Vec<PathBuf> = report["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| PathBuf::from(e["path"].as_str().unwrap()))
        .collect();
    assert_eq!(imported.len(), 2);

    // Frames: the imported frame k against the recorded frame nearest the export's grid time.
    let period = 100_000_000u64;
    let (mut total, mut n) = (0.0, 0u64);
    let mut worst = f64::INFINITY;
    for (e, path) in imported.iter().enumerate() {
        let original = demos.join(&block.episodes[e].source);
        let start = block.episodes[e].start_unix_ns;
        for channel in [Channel::FramesAgent, Channel::FramesHand] {
            let orig = frames(&original, channel);
            let got = frames(path, channel);
            let t_orig: Vec<u64> = orig.iter().map(|f| f.0).collect();
            for (k, f) in got.iter().enumerate() {
                let j =
                    flowrt_learn::lerobot::resample::nearest(&t_orig, start + k as u64 * period)
                        .unwrap();
                let (s, m) = sse(&orig[j].3, &f.3);
                worst = worst.min(psnr(s, m));
                total += s;
                n += m;
            }
        }
    }
    let pooled = psnr(total, n);
    eprintln!("round-trip PSNR: {pooled:.2} dB pooled over both views, worst frame {worst:.2} dB");
    assert!(pooled > 30.0, "PSNR {pooled:.2} dB");

    // flowrt train learns from the imported copy (one step: it loads, labels and trains).
    super::train_one_step(
        "policy",
        &["--flow", "ground-truth"],
        &back,
        &dir.path().join("w/policy.safetensors"),
    );

    // States and actions: the imported episodes exported again give the same columns.
    let ds2 = dir.path().join("lerobot2");
    ok(
        run(&[
            "export",
            "lerobot",
            back.to_str().unwrap(),
            "--out",
            ds2.to_str().unwrap(),
        ]),
        "flowrt export lerobot (of the imported copy)",
    );
    let data2 = Table::read(&ds2.join("data/chunk-000/file-000.parquet")).unwrap();
    assert_eq!(data2.rows(), data.rows());
    let mut worst_err = 0.0f64;
    for key in ["observation.state", "action"] {
        let (a, b) = (data.vectors(key).unwrap(), data2.vectors(key).unwrap());
        for (x, y) in a.iter().zip(&b) {
            for k in 0..7 {
                worst_err = worst_err.max(diff(x, y, k).abs());
            }
        }
    }
    eprintln!("round-trip state/action: largest difference {worst_err:.2e}");
    assert!(worst_err < 1e-5, "{worst_err}");

    // The loader: as many steps as the export has frames (the original's steps within one or
    // two of the resampling), every step labelled with the dataset's action first.
    let original = load(
        &[demos.clone()],
        &LoadOptions {
            embodiment: Some(flowrt_learn::Embodiment::Robot),
            ..LoadOptions::tiny()
        },
    )
    .unwrap();
    let copy = load(&[back.clone()], &LoadOptions::tiny()).unwrap();
    assert_eq!(copy.len(), 2);
    let actions = data.vectors("action").unwrap();
    let mut row = 0;
    for (o, c) in original.iter().zip(&copy) {
        let labelled = c.steps.iter().filter(|s| s.chunk.is_some()).count();
        let planned = o.steps.iter().filter(|s| s.chunk.is_some()).count();
        eprintln!(
            "{}: {} steps ({} with chunks), imported {} steps ({} labelled)",
            o.meta.path.display(),
            o.steps.len(),
            planned,
            c.steps.len(),
            labelled
        );
        assert!(o.steps.len().abs_diff(c.steps.len()) <= 2);
        assert_eq!(c.meta.labels, flowrt_learn::Labels::Executed);
        assert!(
            labelled + 1 >= c.steps.len(),
            "{labelled} of {}",
            c.steps.len()
        );
        for s in &c.steps {
            if let Some(chunk) = &s.chunk {
                let want = &actions[row];
                for k in 0..7 {
                    assert!(
                        (f64::from(chunk[0][k]) - want[k]).abs() < 1e-5,
                        "step {row}: label {:?} vs action {want:?}",
                        chunk[0]
                    );
                }
            }
            row += 1;
        }
    }
}
