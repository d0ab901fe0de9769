//! `flowrt demos --embodiment human`: the real binary records hand/picker demonstrations that the
//! dataset loader reads as frames and task masks without actions, and an external tracker's PNG
//! masks next to an episode replace its recorded labels.

use std::path::{Path, PathBuf};

use flowrt_episode::Recording;
use flowrt_learn::{Embodiment, Episode, LoadOptions, load};
use flowrt_tests::command;

/// Runs `flowrt demos --embodiment human` with `args`, returning (success, stdout, stderr).
fn demos(args: &[&str]) -> (bool, String, String) {
    let out = command("flowrt")
        .args(["demos", "--embodiment", "human"])
        .args(args)
        .output()
        .expect("flowrt runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Records one episode of `task` by `behavior` into a fresh directory.
fn one_episode(task: &str, behavior: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let (ok, stdout, stderr) = demos(&["--task", task, "--behavior", behavior, "--out", out]);
    assert!(ok, "flowrt demos failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("1/1 human episodes succeeded"), "{stdout}");
    let path = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("an episode file");
    (dir, path)
}

/// The column of a mask's centre of mass, as a fraction of its width.
fn centre_x(mask: &[f32], width: usize) -> f32 {
    let (mut sum, mut n) = (0.0, 0.0);
    for (i, v) in mask.iter().enumerate() {
        sum += v * (i % width) as f32;
        n += v;
    }
    assert!(n > 0.0, "an empty task mask");
    sum / n / width as f32
}

fn load_one(path: &Path) -> Episode {
    let mut episodes = load(&[path.to_owned()], &LoadOptions::tiny()).unwrap();
    assert_eq!(episodes.len(), 1);
    episodes.remove(0)
}

#[test]
fn a_human_episode_loads_as_frames_and_masks_of_a_box_moving_to_its_goal() {
    let (_dir, path) = one_episode("3", "flick");
    let episode = load_one(&path);
    let meta = &episode.meta;
    assert_eq!(meta.embodiment, Embodiment::Human);
    assert_eq!((meta.task, meta.behavior.as_str()), (3, "flick"));
    assert!(meta.success);
    let steps = &episode.steps;
    assert!(steps.len() >= 8, "{} steps", steps.len());
    let (agent_len, mask_len) = (3 * 96 * 96, 48 * 48);
    for step in steps {
        assert_eq!(step.agent.len(), agent_len);
        assert!(step.hand.is_none() && step.proprio.is_none() && step.chunk.is_none());
        assert_eq!(step.masks.len(), 1);
        assert_eq!(step.masks[0].len(), mask_len);
    }
    // Task 3's goal is the blue point on the image's right: the box's mask travels there.
    let first = centre_x(&steps[0].masks[0], 48);
    let last = centre_x(&steps[steps.len() - 1].masks[0], 48);
    assert!(
        last > first + 0.15,
        "the mask moved from x = {first} to {last}"
    );
}

#[test]
fn mixed_behaviours_cycle_and_unknown_ones_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let args = ["--task", "1", "--count", "4", "--seed", "10", "--out", out];
    let (ok, stdout, stderr) = demos(&[&args[..], &["--behavior", "mixed"]].concat());
    assert!(ok, "{stdout}\n{stderr}");
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "human-fast-push-00013.mcap",
            "human-flick-00011.mcap",
            "human-grasp-carry-00010.mcap",
            "human-slide-00012.mcap"
        ]
    );
    let info = Recording::open(&dir.path().join(&names[2]))
        .unwrap()
        .info()
        .unwrap();
    assert_eq!(info.summary["manipulator"], "hand");
    assert_eq!(
        info.messages.get("/frames/hand"),
        None,
        "human demos have no wrist view"
    );

    let (ok, _, stderr) = demos(&[&args[..], &["--behavior", "push"]].concat());
    assert!(
        !ok && stderr.contains("\"push\"") && stderr.contains("grasp-carry"),
        "{stderr}"
    );
    let (ok, _, stderr) = demos(&["--task", "5", "--behavior", "flick", "--out", out]);
    assert!(
        !ok && stderr.contains("task 5") && stderr.contains("1..=4"),
        "{stderr}"
    );
}

/// Writes a grey PNG mask, non-zero inside the rectangle of columns `x` and rows `y`.
fn write_mask(path: &Path, (w, h): (u32, u32), x: std::ops::Range<u32>, y: std::ops::Range<u32>) {
    let mut data = vec![0u8; (w * h) as usize];
    for row in y {
        for col in x.clone() {
            data[(row * w + col) as usize] = 255;
        }
    }
    let file = std::fs::File::create(path).unwrap();
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .unwrap()
        .write_image_data(&data)
        .unwrap();
}

#[test]
fn an_external_trackers_masks_replace_the_recorded_labels() {
    let (_dir, path) = one_episode("1", "fast-push");
    let info = Recording::open(&path).unwrap().info().unwrap();
    let frames = info.messages["/frames/agent"];
    // The tracker's masks: a band from the left edge, wider in each frame than in the last.
    let masks = path.with_extension("masks");
    std::fs::create_dir(&masks).unwrap();
    for i in 0..frames as u32 {
        write_mask(
            &masks.join(format!("{i:06}.png")),
            (320, 240),
            0..8 + 4 * i,
            0..240,
        );
    }
    let episode = load_one(&path);
    let mut widths = Vec::new();
    for step in &episode.steps {
        let m = &step.masks[0];
        let columns = m[..48].iter().filter(|&&v| v == 1.0).count();
        let band = (0..48 * 48).all(|i| (m[i] == 1.0) == (i % 48 < columns));
        assert!(band, "a step's mask is not the tracker's band");
        widths.push(columns);
    }
    // Each step's mask is its own frame's: the band widens from step to step.
    assert!(
        widths.windows(2).all(|w| w[0] < w[1]),
        "band widths {widths:?}"
    );

    // The first frame is always a step; without its mask the episode does not load.
    std::fs::remove_file(masks.join("000000.png")).unwrap();
    let Err(err) = load(&[path.clone()], &LoadOptions::tiny()) else {
        panic!("the episode loaded without the mask of its first frame");
    };
    assert!(err.to_string().contains("000000.png"), "{err}");
}
