//! The server over real HTTP: frames, clicks, keyframes, propagation and saving with the
//! built-in segmenter and tracker (and stand-ins that show which keyframe fed which frame), and
//! the requests it must refuse.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};

use super::*;
use crate::human_masks::read_mask;
use crate::label::frames::tests::write_episode;
use crate::label::queue::Queue;
use crate::label::save::masks_dir;
use crate::label::segment::ClickSegmenter;
use crate::label::session::Named;
use crate::label::track::FlowTracker;
use crate::label::{Mask, iou};

const W: usize = 64;
const H: usize = 48;
const FRAMES: usize = 6;
const RED: [u8; 3] = [220, 30, 30];

/// Whether pixel (x, y) of frame `t` is on the red square, which moves 3 px right a frame.
fn on_square(t: usize, x: usize, y: usize) -> bool {
    (16 + 3 * t..32 + 3 * t).contains(&x) && (16..30).contains(&y)
}

fn frame(t: usize) -> Vec<u8> {
    (0..W * H)
        .flat_map(|i| {
            let (x, y) = (i % W, i / W);
            if on_square(t, x, y) {
                RED
            } else {
                [100 + ((x / 4 + y / 4) % 2 * 40) as u8, 110, 100]
            }
        })
        .collect()
}

fn truth(t: usize) -> Mask {
    Mask {
        width: W,
        height: H,
        data: (0..W * H)
            .map(|i| u8::from(on_square(t, i % W, i / W)))
            .collect(),
    }
}

fn episode(dir: &Path) -> PathBuf {
    let path = dir.join("square.mcap");
    let frames: Vec<_> = (0..FRAMES)
        .map(|t| (W as u32, H as u32, 3 * W as u32, frame(t)))
        .collect();
    let stamps: Vec<u64> = (0..FRAMES as u64).map(|t| 1_000 + t * 33_000_000).collect();
    write_episode(&path, &frames, &stamps, &BTreeMap::new());
    path
}

/// The labelling of `episode` with the built-in segmenter and tracker.
fn labelling(episode: &Path) -> Labelling {
    Labelling::new(
        Queue::open(&[episode.to_owned()]).unwrap(),
        Named {
            name: "click".into(),
            inner: Box::new(ClickSegmenter::default()),
        },
        Named {
            name: "flow".into(),
            inner: Box::new(FlowTracker::default()),
        },
    )
}

/// A server on a free port over `episode`, serving from a thread the test leaves running.
fn start(episode: &Path) -> u16 {
    let server = Server::bind("127.0.0.1:0".parse().unwrap(), labelling(episode)).unwrap();
    let port = server.port;
    std::thread::spawn(move || server.run());
    port
}

/// Sends one request with `headers`; the status and body.
fn send(port: u16, method: &str, path: &str, headers: &str, body: &str) -> (u16, Vec<u8>) {
    let mut stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
    write!(
        stream,
        "{method} {path} HTTP/1.1\r\n{headers}Content-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut reply = Vec::new();
    stream.read_to_end(&mut reply).unwrap();
    let split = reply.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    let head = String::from_utf8_lossy(&reply[..split]).into_owned();
    let status = head.split(' ').nth(1).unwrap().parse().unwrap();
    (status, reply[split + 4..].to_vec())
}

fn get(port: u16, path: &str) -> (u16, Vec<u8>) {
    send(
        port,
        "GET",
        path,
        &format!("Host: 127.0.0.1:{port}\r\n"),
        "",
    )
}

fn post(port: u16, path: &str, body: &str) -> (u16, serde_json::Value) {
    let headers = format!("Host: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n");
    let (status, body) = send(port, "POST", path, &headers, body);
    let value = serde_json::from_slice(&body)
        .unwrap_or_else(|_| serde_json::Value::String(String::from_utf8_lossy(&body).into()));
    (status, value)
}

fn click(port: u16, frame: usize, x: f64, y: f64, positive: bool) -> (u16, serde_json::Value) {
    let body = serde_json::json!({"frame": frame, "x": x, "y": y, "positive": positive});
    post(port, "/api/ep/0/click", &body.to_string())
}

fn decode_png(bytes: &[u8]) -> (png::OutputInfo, Vec<u8>) {
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    (info, buf)
}

#[test]
fn frames_are_served_as_pngs_of_the_recorded_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let port = start(&episode(dir.path()));
    let (status, body) = get(port, "/api/ep/0/frame/4");
    assert_eq!(status, 200);
    let (info, pixels) = decode_png(&body);
    assert_eq!((info.width, info.height), (W as u32, H as u32));
    assert_eq!(pixels, frame(4));
    let (status, body) = get(port, "/api/queue");
    assert_eq!(status, 200);
    let queue: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(queue["episodes"][0]["name"], "square.mcap");
    assert_eq!(queue["episodes"][0]["frames"], FRAMES);
}

#[test]
fn bad_indices_are_400s_with_a_message_and_the_server_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let port = start(&episode(dir.path()));
    for (path, says) in [
        (
            "/api/ep/0/frame/6",
            "frame 6 is out of range: square.mcap has 6 frames (0..=5)",
        ),
        ("/api/ep/0/frame/99999999999999999999", "is not a number"),
        ("/api/ep/0/mask/-1", "is not a number"),
        ("/api/ep/3/state", "episode 3 is out of range"),
    ] {
        let (status, body) = get(port, path);
        let body = String::from_utf8_lossy(&body);
        assert_eq!(status, 400, "{path}: {body}");
        assert!(body.contains(says), "{path}: {body}");
    }
    let (status, body) = click(port, 9, 1.0, 1.0, true);
    assert_eq!(status, 400, "{body}");
    let (status, body) = click(port, 0, W as f64, 1.0, true);
    assert_eq!(status, 400, "{body}");
    let (status, body) = post(port, "/api/ep/0/click", "{\"frame\": 0}");
    assert_eq!(status, 400, "{body}");
    assert_eq!(get(port, "/api/ep/0/frame/5").0, 200);
}

#[test]
fn clicks_propagation_and_save_write_the_masks_the_loader_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = episode(dir.path());
    let port = start(&path);
    assert_eq!(get(port, "/api/ep/0/mask/0").0, 404);
    let (status, body) = post(port, "/api/ep/0/save", "{}");
    assert_eq!(status, 400, "{body}");
    assert!(body.as_str().unwrap().contains("propagate"), "{body}");

    let (status, state) = click(port, 0, 24.0, 22.0, true);
    assert_eq!(status, 200, "{state}");
    assert_eq!(state["keyframes"][0]["frame"], 0);
    let (status, state) = click(port, 0, 4.0, 4.0, false);
    assert_eq!(status, 200, "{state}");
    assert_eq!(state["keyframes"][0]["clicks"].as_array().unwrap().len(), 2);
    assert!(state["timing"].as_bool().unwrap());
    let (status, overlay) = get(port, "/api/ep/0/mask/0");
    assert_eq!(status, 200);
    let (info, rgba) = decode_png(&overlay);
    assert_eq!(info.color_type, png::ColorType::Rgba);
    let shown: Vec<u8> = rgba.chunks(4).map(|p| u8::from(p[3] != 0)).collect();
    let shown = Mask {
        width: W,
        height: H,
        data: shown,
    };
    assert!(iou(&shown, &truth(0)).unwrap() > 0.9);

    let (status, state) = post(port, "/api/ep/0/propagate", "{}");
    assert_eq!(status, 200, "{state}");
    assert!(state["propagated"].as_bool().unwrap());
    assert_eq!(get(port, "/api/ep/0/mask/5").0, 200);
    let (status, state) = post(port, "/api/ep/0/save", "{}");
    assert_eq!(status, 200, "{state}");
    assert!(state["done"].as_bool().unwrap() && !state["timing"].as_bool().unwrap());

    let dir = masks_dir(&path);
    for t in 0..FRAMES {
        let (data, w, h) = read_mask(&dir.join(format!("{t:06}.png"))).unwrap();
        let saved = Mask {
            width: w,
            height: h,
            data,
        };
        let overlap = iou(&saved, &truth(t)).unwrap();
        assert!(overlap > 0.8, "frame {t}: IoU {overlap}");
    }
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("label.json")).unwrap()).unwrap();
    assert_eq!(record["keyframes"].as_array().unwrap().len(), 1);
    assert_eq!(record["keyframes"][0]["frame"], 0);
    assert_eq!(
        record["keyframes"][0]["clicks"].as_array().unwrap().len(),
        2
    );
    assert_eq!(
        (record["segmenter"].as_str(), record["tracker"].as_str()),
        (Some("click"), Some("flow"))
    );
    assert!(record["seconds"].as_f64().unwrap() > 0.0);
}

/// The frames of the keyframes in `state`.
fn keyframes(state: &serde_json::Value) -> Vec<u64> {
    (state["keyframes"].as_array().unwrap().iter())
        .map(|k| k["frame"].as_u64().unwrap())
        .collect()
}

fn undo(port: u16, frame: usize) -> serde_json::Value {
    let (status, state) = post(port, "/api/ep/0/undo", &format!("{{\"frame\": {frame}}}"));
    assert_eq!(status, 200, "{state}");
    state
}

#[test]
fn a_keyframe_on_a_later_frame_propagates_both_ways_and_undo_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let port = start(&episode(dir.path()));
    let (_, state) = click(port, 3, 30.0, 22.0, true);
    assert_eq!(keyframes(&state), [3]);
    let (_, before) = get(port, "/api/ep/0/mask/3");
    let (_, state) = click(port, 3, 2.0, 40.0, false);
    assert_eq!(state["keyframes"][0]["clicks"].as_array().unwrap().len(), 2);
    let state = undo(port, 3);
    assert_eq!(state["keyframes"][0]["clicks"].as_array().unwrap().len(), 1);
    assert_eq!(get(port, "/api/ep/0/mask/3").1, before);

    let (status, state) = post(port, "/api/ep/0/propagate", "{}");
    assert_eq!(status, 200, "{state}");
    let (_, first) = get(port, "/api/ep/0/mask/0");
    let (_, rgba) = decode_png(&first);
    let shown = Mask {
        width: W,
        height: H,
        data: rgba.chunks(4).map(|p| u8::from(p[3] != 0)).collect(),
    };
    assert!(
        iou(&shown, &truth(0)).unwrap() > 0.8,
        "backwards to frame 0"
    );
    // Clear acts on the frame it names: frame 0 has no clicks, frame 3 is cleared.
    let (_, state) = post(port, "/api/ep/0/clear", r#"{"frame": 0}"#);
    assert_eq!(keyframes(&state), [3], "{state}");
    let (_, state) = post(port, "/api/ep/0/clear", r#"{"frame": 3}"#);
    assert!(keyframes(&state).is_empty() && !state["propagated"].as_bool().unwrap());
    let (status, body) = post(port, "/api/ep/0/undo", "{}");
    assert_eq!(status, 400, "{body}");
    let (status, body) = post(port, "/api/ep/0/clear", r#"{"frame": 6}"#);
    assert_eq!(status, 400, "{body}");
}

/// A segmenter that puts a 5x5 square on each positive click, so a mask tells its clicks.
struct Dots;

impl crate::label::Segmenter for Dots {
    fn segment(
        &mut self,
        frame: crate::label::Rgb<'_>,
        clicks: &[crate::label::Click],
        _: Option<&Mask>,
    ) -> Result<Mask, crate::label::LabelError> {
        let (w, h) = (frame.width, frame.height);
        let near = |i: usize, c: &crate::label::Click| {
            (i % w).abs_diff(c.x as usize) <= 2 && (i / w).abs_diff(c.y as usize) <= 2
        };
        let data = (0..w * h)
            .map(|i| u8::from(clicks.iter().any(|c| c.positive && near(i, c))))
            .collect();
        Ok(Mask {
            width: w,
            height: h,
            data,
        })
    }
}

/// A tracker that gives every frame the seed's mask, so a mask tells the keyframe it came
/// from; it notes each call's frame count and seed.
struct Copies(std::sync::Arc<std::sync::Mutex<Vec<(usize, usize)>>>);

impl crate::label::Tracker for Copies {
    fn propagate(
        &mut self,
        frames: &[crate::label::Rgb<'_>],
        seed: usize,
        mask: &Mask,
    ) -> Result<Vec<Mask>, crate::label::LabelError> {
        self.0.lock().unwrap().push((frames.len(), seed));
        Ok(vec![mask.clone(); frames.len()])
    }
}

#[test]
fn each_frame_takes_the_mask_of_the_keyframe_before_it_and_label_json_lists_them() {
    let dir = tempfile::tempdir().unwrap();
    let path = episode(dir.path());
    let calls = std::sync::Arc::default();
    let labelling = Labelling::new(
        Queue::open(std::slice::from_ref(&path)).unwrap(),
        Named {
            name: "dots".into(),
            inner: Box::new(Dots),
        },
        Named {
            name: "copies".into(),
            inner: Box::new(Copies(std::sync::Arc::clone(&calls))),
        },
    );
    let server = Server::bind("127.0.0.1:0".parse().unwrap(), labelling).unwrap();
    let port = server.port;
    std::thread::spawn(move || server.run());

    // Keyframes on frames 1 and 4, with a click taken back on 4.
    click(port, 1, 10.0, 10.0, true);
    click(port, 4, 50.0, 30.0, true);
    let (_, state) = click(port, 4, 40.0, 30.0, true);
    assert_eq!(keyframes(&state), [1, 4]);
    undo(port, 4);
    // A third keyframe, gone with its only click.
    let (_, state) = click(port, 5, 30.0, 40.0, true);
    assert_eq!(keyframes(&state), [1, 4, 5]);
    let state = undo(port, 5);
    assert_eq!(keyframes(&state), [1, 4]);
    assert_eq!(state["message"], "frame 6/6 is no longer a keyframe");

    let (status, state) = post(port, "/api/ep/0/propagate", "{}");
    assert_eq!(status, 200, "{state}");
    // One call per keyframe over its frames: 0..=3 from frame 1 (seed at 1 of them), 4..=5
    // from 4 (seed at 0).
    assert_eq!(*calls.lock().unwrap(), [(4, 1), (2, 0)]);
    let (status, state) = post(port, "/api/ep/0/save", "{}");
    assert_eq!(status, 200, "{state}");

    let dir = masks_dir(&path);
    let on = |mask: &[u8], (x, y): (usize, usize)| mask[y * W + x] != 0;
    for t in 0..FRAMES {
        let (mask, _, _) = read_mask(&dir.join(format!("{t:06}.png"))).unwrap();
        let got = (
            on(&mask, (10, 10)),
            on(&mask, (50, 30)),
            on(&mask, (40, 30)),
        );
        let want = if t <= 3 {
            (true, false, false)
        } else {
            (false, true, false)
        };
        assert_eq!(got, want, "frame {t}");
    }
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("label.json")).unwrap()).unwrap();
    assert_eq!(keyframes(&record), [1, 4]);
    let clicks = &record["keyframes"][1]["clicks"];
    assert_eq!(clicks.as_array().unwrap().len(), 1, "{record}");
    assert_eq!(
        (clicks[0]["x"].as_f64(), clicks[0]["y"].as_f64()),
        (Some(50.0), Some(30.0))
    );
}

#[test]
fn only_this_origin_on_127_0_0_1_is_served() {
    let dir = tempfile::tempdir().unwrap();
    let path = episode(dir.path());
    for addr in ["0.0.0.0:0", "192.168.1.2:0", "[::1]:0"] {
        let err = Server::bind(addr.parse().unwrap(), labelling(&path))
            .err()
            .unwrap();
        assert!(err.to_string().contains("127.0.0.1 only"), "{addr}: {err}");
    }
    let port = start(&path);
    let (status, body) = send(port, "GET", "/", "Host: evil.example:80\r\n", "");
    assert_eq!(status, 403, "{}", String::from_utf8_lossy(&body));
    let host = format!("Host: 127.0.0.1:{port}\r\n");
    let form = format!("{host}Content-Type: text/plain\r\n");
    assert_eq!(send(port, "POST", "/api/ep/0/clear", &form, "{}").0, 400);
    let cross = format!("{host}Content-Type: application/json\r\nOrigin: http://evil.example\r\n");
    assert_eq!(send(port, "POST", "/api/ep/0/clear", &cross, "{}").0, 403);
    // The page itself loads nothing from elsewhere.
    let (status, page) = send(port, "GET", "/", &format!("Host: localhost:{port}\r\n"), "");
    let page = String::from_utf8(page).unwrap();
    assert_eq!(status, 200);
    assert!(page.starts_with("<!doctype html>"));
    assert!(!page.contains("http://") && !page.contains("https://") && !page.contains("//cdn"));
}

/// A segmenter and tracker whose answers do not fit the episode (a broken plugin).
struct Misfit;

impl crate::label::Segmenter for Misfit {
    fn segment(
        &mut self,
        _: crate::label::Rgb<'_>,
        _: &[crate::label::Click],
        _: Option<&Mask>,
    ) -> Result<Mask, crate::label::LabelError> {
        Ok(Mask {
            width: 2,
            height: 2,
            data: vec![1; 4],
        })
    }
}

#[test]
fn a_segmenter_answer_that_does_not_fit_is_a_500_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = episode(dir.path());
    let labelling = Labelling::new(
        Queue::open(&[path]).unwrap(),
        Named {
            name: "misfit".into(),
            inner: Box::new(Misfit),
        },
        Named {
            name: "flow".into(),
            inner: Box::new(FlowTracker::default()),
        },
    );
    let server = Server::bind("127.0.0.1:0".parse().unwrap(), labelling).unwrap();
    let port = server.port;
    std::thread::spawn(move || server.run());
    let (status, body) = click(port, 2, 20.0, 20.0, true);
    assert_eq!(status, 500);
    assert!(
        body.as_str()
            .unwrap()
            .contains("misfit returned a 2x2 mask"),
        "{body}"
    );
    // Nothing was kept of the failed click: not the click, nor its frame as a keyframe, nor
    // the time.
    let state = undo(port, 2);
    assert_eq!(state["message"], "nothing to undo on frame 3/6");
    assert!(
        keyframes(&state).is_empty() && state["timing"] == false,
        "{state}"
    );
}
