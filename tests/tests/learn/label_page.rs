//! `flowrt label` as a person uses it: the real binary serves a synthetic human demo, a real
//! headless Chromium clicks the box (left) and the table (right, shift-left) on the first frame,
//! scrubs to a later frame and clicks the box there (a second keyframe, marked under the
//! slider), presses Propagate and Save with mouse events ([`cdp`]), and the masks it saved are
//! frame-sized, on the box in every frame, and load through `flowrt_learn::load` (what
//! `flowrt train predictor` reads).
//!
//! Without Chromium the browser test prints a skip line and passes, unless
//! `FLOWRT_REQUIRE_BROWSER=1` (CI), where a missing browser fails it.

mod cdp;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use flowrt_episode::Recording;
use flowrt_learn::dataset::{read_meta, task_mask};
use flowrt_learn::demos::{DemosOptions, run};
use flowrt_learn::human_masks::read_mask;
use flowrt_learn::{Embodiment, LoadOptions, load, task_labels};
use flowrt_tests::{KillOnDrop, command};
use foxglove::Decode;

/// Agent camera of the synthetic demo: small, so the test's frames encode fast.
const W: usize = 320;
const H: usize = 240;

/// One human flick demo of task 3 at W x H, made in this process.
fn synthetic_demo(dir: &Path) -> PathBuf {
    let config = dir.join("small.toml");
    std::fs::write(
        &config,
        format!("[cameras.agent]\nwidth = {W}\nheight = {H}\n"),
    )
    .unwrap();
    let out = dir.join("demos");
    run(&DemosOptions {
        task: 3,
        count: 1,
        embodiment: Embodiment::Human,
        behavior: Some("flick".into()),
        out: out.clone(),
        seed: 7,
        scenario: rt_config::Scenario::Seen,
        time_limit: Duration::from_secs(30),
        config: Some(config),
    })
    .unwrap();
    std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("an episode")
}

/// The box's ground-truth mask in every frame (0 or 1 per pixel), from the recorded labels.
fn truth(episode: &Path) -> Vec<Vec<u8>> {
    let ids = task_labels(read_meta(episode).unwrap().world_task().unwrap());
    let rec = Recording::open(episode).unwrap();
    let mut labels: Vec<(u64, Vec<u8>)> = rec
        .messages()
        .unwrap()
        .filter(|m| m.channel.topic == "/world/masks")
        .map(|m| {
            let image = foxglove::messages::RawImage::decode(&m.data[..]).unwrap();
            (m.publish_time, image.data.to_vec())
        })
        .collect();
    labels.sort_by_key(|l| l.0);
    labels
        .iter()
        .map(|(_, l)| {
            task_mask(l, W, H, ids, (H, W))
                .iter()
                .map(|&v| v as u8)
                .collect()
        })
        .collect()
}

/// The centre of mass of a mask, pixels.
fn centre(mask: &[u8]) -> (f64, f64) {
    let (mut x, mut y, mut n) = (0.0, 0.0, 0.0);
    for (i, _) in mask.iter().enumerate().filter(|(_, v)| **v != 0) {
        x += (i % W) as f64;
        y += (i / W) as f64;
        n += 1.0;
    }
    assert!(n > 0.0, "the box is not in the seed frame");
    (x / n, y / n)
}

fn iou(a: &[u8], b: &[u8]) -> f64 {
    let inter = a
        .iter()
        .zip(b)
        .filter(|(x, y)| **x != 0 && **y != 0)
        .count();
    let union = a
        .iter()
        .zip(b)
        .filter(|(x, y)| **x != 0 || **y != 0)
        .count();
    inter as f64 / union.max(1) as f64
}

/// `flowrt label --port 0 EPISODE`, and the URL it printed.
fn serve(episode: &Path) -> (KillOnDrop, String) {
    let mut child = command("flowrt")
        .args(["label", "--port", "0"])
        .arg(episode)
        .stdout(Stdio::piped())
        .spawn()
        .expect("flowrt runs");
    let stdout = child.stdout.take().unwrap();
    let server = KillOnDrop(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let line = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("flowrt label prints its URL");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://127.0.0.1:"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .to_owned();
    (server, url)
}

#[test]
fn a_browser_labels_a_demo_by_clicks_and_the_loader_reads_the_masks() {
    let Some(chromium) = cdp::find() else {
        assert!(
            std::env::var("FLOWRT_REQUIRE_BROWSER").as_deref() != Ok("1"),
            "FLOWRT_REQUIRE_BROWSER=1 but there is no chromium on PATH (apt-get install chromium)"
        );
        println!("skipped: no chromium (apt-get install chromium)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let episode = synthetic_demo(dir.path());
    let truth = truth(&episode);
    let (_server, url) = serve(&episode);
    let mut browser = cdp::Chromium::launch(&chromium, &url);
    let long = Duration::from_secs(60);
    // Before the page has loaded there is no body yet.
    browser.wait_for("document.body?.dataset.ready === '1'", long);

    // Frame pixels to viewport points, through the canvas's on-screen box.
    let rect = browser.eval(
        "(() => { const c = document.getElementById('view'); const r = c.getBoundingClientRect(); \
         return [r.left, r.top, r.width / c.width, r.height / c.height]; })()",
    );
    let r: Vec<f64> = (0..4).map(|i| rect[i].as_f64().unwrap()).collect();
    let at = |(x, y): (f64, f64)| (r[0] + (x + 0.5) * r[2], r[1] + (y + 0.5) * r[3]);
    let (bx, by) = centre(&truth[0]);
    browser.click(at((bx, by)), "left", 0);
    browser.wait_for(
        "document.body.dataset.clicks === '1' && document.body.dataset.busy === '0'",
        long,
    );
    // The table, well away from the box.
    let background = (
        if bx < W as f64 / 2.0 {
            W as f64 - 20.0
        } else {
            20.0
        },
        H as f64 - 20.0,
    );
    browser.click(at(background), "right", 0);
    browser.wait_for(
        "document.body.dataset.clicks === '2' && document.body.dataset.busy === '0'",
        long,
    );
    // A shift-click is negative too (for a one-button mouse).
    browser.click(at((W as f64 - background.0, background.1)), "left", 8);
    browser.wait_for(
        "document.body.dataset.clicks === '3' && document.body.dataset.busy === '0'",
        long,
    );
    let state = browser.eval("fetch('/api/ep/0/state').then(r => r.json())");
    let signs: Vec<bool> = state["keyframes"][0]["clicks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["positive"].as_bool().unwrap())
        .collect();
    assert_eq!(
        signs,
        [true, false, false],
        "left is positive, right and shift-left negative: {state}"
    );
    // The overlay of the latest mask is drawn over the first frame.
    let shown = format!("document.body.dataset.shown === '0:{}'", state["revision"]);
    browser.wait_for(&shown, long);

    // Scrub by clicking the slider, then click the box there: a second keyframe, with a mark.
    let slider = browser.eval(
        "(() => { const r = document.getElementById('scrub').getBoundingClientRect(); \
         return [r.left + 0.6 * r.width, r.top + r.height / 2]; })()",
    );
    let (sx, sy) = (slider[0].as_f64().unwrap(), slider[1].as_f64().unwrap());
    browser.click((sx, sy), "left", 0);
    let later = browser.eval("Number(document.getElementById('scrub').value)");
    let later = later.as_u64().unwrap() as usize;
    assert!(later > 0, "the slider moved off the first frame");
    browser.click(at(centre(&truth[later])), "left", 0);
    browser.wait_for(
        &format!(
            "document.body.dataset.keyframes === '0,{later}' && document.body.dataset.busy === '0'"
        ),
        long,
    );
    let marks =
        browser.eval("[...document.querySelectorAll('#marks .mark')].map(m => m.dataset.frame)");
    assert_eq!(
        marks,
        serde_json::json!(["0", later.to_string()]),
        "one mark per keyframe"
    );

    let propagate = browser.centre_of("propagate");
    browser.click(propagate, "left", 0);
    browser.wait_for(
        "document.body.dataset.propagated === '1' && document.body.dataset.busy === '0'",
        long,
    );
    let save = browser.centre_of("save");
    browser.click(save, "left", 0);
    browser.wait_for(
        "document.body.dataset.done === '1' && document.body.dataset.busy === '0'",
        long,
    );
    let status = browser.eval("document.getElementById('status').textContent");
    assert!(status.as_str().unwrap().contains("saved"), "{status}");
    // Everything the page loaded came from the server.
    let local = browser.eval(
        "performance.getEntriesByType('resource').every(e => e.name.startsWith(location.origin))",
    );
    assert_eq!(local, true);

    let masks = episode.with_extension("masks");
    let pngs = std::fs::read_dir(&masks)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert_eq!(pngs, truth.len(), "one mask per agent frame");
    let mut ious = Vec::new();
    for (t, gt) in truth.iter().enumerate() {
        let path = masks.join(format!("{t:06}.png"));
        let decoder = png::Decoder::new(BufReader::new(std::fs::File::open(&path).unwrap()));
        let info = decoder.read_info().unwrap().info().clone();
        assert_eq!((info.width, info.height), (W as u32, H as u32), "{path:?}");
        assert_eq!(
            (info.color_type, info.bit_depth),
            (png::ColorType::Grayscale, png::BitDepth::Eight)
        );
        let (mask, _, _) = read_mask(&path).unwrap();
        let on_box = mask
            .iter()
            .zip(gt)
            .filter(|(m, g)| **m != 0 && **g != 0)
            .count();
        let box_px = gt.iter().filter(|g| **g != 0).count();
        assert!(
            on_box * 2 > box_px,
            "frame {t}: the mask covers {on_box} of the box's {box_px} pixels"
        );
        ious.push(iou(&mask, gt));
    }
    let mean = ious.iter().sum::<f64>() / ious.len() as f64;
    let min = ious.iter().copied().fold(1.0, f64::min);
    println!(
        "label page: IoU with the box: seed {:.3}, mean {mean:.3}, min {min:.3} over {} frames",
        ious[0],
        ious.len()
    );
    assert!(
        ious[0] > 0.8 && mean > 0.6,
        "IoU with the box: seed {}, mean {mean}",
        ious[0]
    );
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(masks.join("label.json")).unwrap()).unwrap();
    let keyframes: Vec<(u64, usize)> = (record["keyframes"].as_array().unwrap().iter())
        .map(|k| {
            let clicks = k["clicks"].as_array().unwrap().len();
            (k["frame"].as_u64().unwrap(), clicks)
        })
        .collect();
    assert_eq!(keyframes, [(0, 3), (later as u64, 1)], "{record}");
    assert_eq!(record["frames"].as_u64(), Some(truth.len() as u64));
    assert!(record["seconds"].as_f64().unwrap() > 0.0, "{record}");

    // The dataset loader takes the saved masks in place of the recorded labels.
    let episodes = load(&[episode], &LoadOptions::tiny()).unwrap();
    let steps = &episodes[0].steps;
    assert!(!steps.is_empty());
    for (i, step) in steps.iter().enumerate() {
        assert!(
            step.masks[0].iter().any(|&v| v > 0.5),
            "step {i}: an empty mask"
        );
    }
}

#[test]
fn an_episode_without_agent_frames_stops_the_start_with_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let good = synthetic_demo(dir.path());
    let empty = dir.path().join("no-frames.mcap");
    flowrt_episode::EpisodeWriter::create(&empty, rt_config::Compression::None, 64)
        .unwrap()
        .finish(&Default::default())
        .unwrap();
    let out = command("flowrt")
        .args(["label", "--port", "0"])
        .arg(&good)
        .arg(&empty)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("no-frames.mcap") && stderr.contains("/frames/agent"),
        "{stderr}"
    );
    assert!(
        !String::from_utf8_lossy(&out.stdout).contains("http://"),
        "nothing is served"
    );
    assert!(!good.with_extension("masks").exists());
}
