//! The label plugin protocol end to end: flowrt's `PluginSegmenter` and `PluginTracker` against
//! `python/examples/label_plugin.py` in the test venv, and plugins that fail in each way a real
//! one can (its own error, dying, garbage) coming back as errors naming the plugin.

use std::time::Duration;

use flowrt_learn::label::plugin::{Plugin, Timeouts};
use flowrt_learn::label::{Click, LabelError, Mask, Rgb, Segmenter, Tracker, iou};
use flowrt_tests::python::{python, workspace};

const W: usize = 64;
const H: usize = 48;

/// A grey frame with a red 16x12 box whose top left corner is at (x, y).
fn frame(x: usize, y: usize) -> Vec<u8> {
    (0..W * H)
        .flat_map(|i| {
            let inside = (x..x + 16).contains(&(i % W)) && (y..y + 12).contains(&(i / W));
            if inside { [210, 40, 30] } else { [90, 100, 95] }
        })
        .collect()
}

fn box_mask(x: usize, y: usize) -> Mask {
    let data = frame(x, y)
        .chunks(3)
        .map(|p| u8::from(p[0] == 210))
        .collect();
    Mask {
        width: W,
        height: H,
        data,
    }
}

fn rgb(data: &[u8]) -> Rgb<'_> {
    Rgb {
        width: W,
        height: H,
        data,
    }
}

fn example() -> Plugin {
    let script = workspace().join("python/examples/label_plugin.py");
    let command = [python().display().to_string(), script.display().to_string()];
    Plugin::spawn(&command, Timeouts::default()).expect("the example plugin starts")
}

#[test]
fn the_example_plugin_segments_corrects_and_propagates() {
    let (mut segmenter, mut tracker) = example().split();
    let data = frame(20, 10);
    let click = |x, y, positive| Click { x, y, positive };
    let mask = segmenter
        .segment(rgb(&data), &[click(25.0, 15.0, true)], None)
        .unwrap();
    assert_eq!(mask, box_mask(20, 10));
    // A negative click on the box, with the mask as the previous one, takes it out.
    let none = segmenter
        .segment(rgb(&data), &[click(30.0, 18.0, false)], Some(&mask))
        .unwrap();
    assert!(none.data.iter().all(|&v| v == 0));

    // The box moves 3 pixels right and 1 down per frame; seeded in the middle, both ways.
    let frames: Vec<Vec<u8>> = (0..6).map(|t| frame(8 + 3 * t, 10 + t)).collect();
    let views: Vec<Rgb> = frames.iter().map(|f| rgb(f)).collect();
    let masks = tracker.propagate(&views, 3, &box_mask(17, 13)).unwrap();
    assert_eq!(masks.len(), 6);
    for (t, m) in masks.iter().enumerate() {
        let score = iou(m, &box_mask(8 + 3 * t, 10 + t)).unwrap();
        assert!(score > 0.99, "frame {t}: IoU {score}");
    }
}

/// A plugin that answers `hello` and then runs `then` (Python, with `sys` and `line` in scope)
/// on the next request line.
fn scripted(then: &str) -> Result<Plugin, LabelError> {
    let source = format!(
        "import sys, json\n\
         sys.stdin.buffer.readline()\n\
         sys.stdout.write(json.dumps({{'ok': True, 'name': 'scripted'}}) + '\\n'); sys.stdout.flush()\n\
         line = sys.stdin.buffer.readline()\n\
         {then}\n"
    );
    let command = ["python3".to_owned(), "-c".to_owned(), source];
    let timeouts = Timeouts {
        start: Duration::from_secs(20),
        segment: Duration::from_secs(2),
        per_frame: Duration::from_secs(1),
    };
    Plugin::spawn(&command, timeouts)
}

fn segment_with(plugin: Plugin) -> String {
    let (mut segmenter, _) = plugin.split();
    let data = frame(0, 0);
    let click = Click {
        x: 1.0,
        y: 1.0,
        positive: true,
    };
    let t = std::time::Instant::now();
    let e = segmenter
        .segment(rgb(&data), &[click], None)
        .unwrap_err()
        .to_string();
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "took {:?}",
        t.elapsed()
    );
    e
}

#[test]
fn a_plugins_error_death_garbage_or_silence_is_an_error_naming_it() {
    let own = "sys.stdout.write(json.dumps({'ok': False, 'error': 'CUDA out of memory'}) + '\\n'); sys.stdout.flush(); sys.stdin.read()";
    let e = segment_with(scripted(own).unwrap());
    assert!(
        e.contains("label plugin scripted") && e.contains("CUDA out of memory"),
        "{e}"
    );

    let dies = "sys.stderr.write('Traceback: model file missing\\n'); sys.exit(3)";
    let e = segment_with(scripted(dies).unwrap());
    assert!(
        e.contains("failed") && e.contains("exited") && e.contains("model file missing"),
        "{e}"
    );

    let garbage = "print('Loading checkpoint 42%'); sys.stdout.flush(); sys.stdin.read()";
    let e = segment_with(scripted(garbage).unwrap());
    assert!(
        e.contains("\"Loading checkpoint 42%\", which is not a JSON header"),
        "{e}"
    );

    let short = "sys.stdout.write(json.dumps({'ok': True, 'bytes': 5}) + '\\nabcde'); sys.stdout.flush(); sys.stdin.read()";
    let e = segment_with(scripted(short).unwrap());
    assert!(
        e.contains("answered 5 mask bytes, expected 1 mask(s) of 64x48"),
        "{e}"
    );

    let silent = "import time; time.sleep(60)";
    let e = segment_with(scripted(silent).unwrap());
    assert!(e.contains("no answer within 2.0 s"), "{e}");
}
