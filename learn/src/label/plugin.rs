//! Segmenters and trackers in another process (RITM, SAM 2, Cutie, ... in Python): the plugin
//! protocol over the child's stdin and stdout, and [`PluginSegmenter`] / [`PluginTracker`]
//! speaking it.
//!
//! ```no_run
//! use flowrt_learn::label::{Click, Rgb, Segmenter, plugin::Plugin};
//! let command = ["python3".to_owned(), "python/examples/label_plugin.py".to_owned()];
//! let (mut segmenter, _tracker) = Plugin::spawn(&command, Default::default())?.split();
//! let data = vec![0u8; 64 * 48 * 3];
//! let frame = Rgb { width: 64, height: 48, data: &data };
//! let mask = segmenter.segment(frame, &[Click { x: 10.0, y: 9.0, positive: true }], None)?;
//! # Ok::<(), flowrt_learn::label::LabelError>(())
//! ```
//!
//! # Protocol (version 1)
//!
//! Every message, either way, is one line of JSON (the header, at most 64 KiB, ending in `\n`)
//! followed by exactly `header.bytes` raw bytes (0 when the key is absent). Frames are RGB8,
//! row-major, `width * height * 3` bytes; masks one byte per pixel, non-zero = object.
//! The plugin answers each request in order with `{"ok": true, ...}` or
//! `{"ok": false, "error": "what went wrong"}`; it may log anything to stderr.
//!
//! | request header | payload | answer header | payload |
//! | --- | --- | --- | --- |
//! | `{"op":"hello","protocol":1}` | none | `{"ok":true,"name":"sam2"}` | none |
//! | `{"op":"segment","width":W,"height":H,"clicks":[[x,y,1],[x,y,0]],"previous":true,"bytes":B}` | frame, then the previous mask if `previous` | `{"ok":true,"bytes":W*H}` | mask |
//! | `{"op":"propagate","width":W,"height":H,"frames":N,"seed":S,"bytes":B}` | N frames, then the seed mask | `{"ok":true,"bytes":N*W*H}` | N masks |
//!
//! Clicks are `[x, y, positive]` in pixels (x right, y down, positive 1 or 0). Closing stdin
//! asks the plugin to exit. `python/examples/label_plugin.py` implements it with numpy.
//!
//! A plugin that does not start, dies, writes something other than a header, or does not
//! answer within its timeout is a [`LabelError::PluginFailed`] naming it and, where it wrote
//! any, the last lines of its stderr; it is killed and started again on the next request.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde_json::{Value, json};

mod frame;

use super::{Click, LabelError, Mask, Rgb, Segmenter, Tracker, check_frame, check_propagate};
pub use frame::{FrameError, read_message, write_message};

/// The protocol version this side speaks.
pub const PROTOCOL: u32 = 1;
/// Lines of the plugin's stderr kept for error messages.
const STDERR_LINES: usize = 12;

/// How long to wait for the plugin's answers.
#[derive(Debug, Clone)]
pub struct Timeouts {
    /// For the `hello` answer: the plugin loads its model before it answers.
    pub start: Duration,
    /// For a `segment` answer.
    pub segment: Duration,
    /// For a `propagate` answer, per frame.
    pub per_frame: Duration,
}

impl Default for Timeouts {
    fn default() -> Self {
        Self {
            start: Duration::from_secs(120),
            segment: Duration::from_secs(60),
            per_frame: Duration::from_secs(5),
        }
    }
}

/// A running plugin process.
pub struct Plugin {
    command: Vec<String>,
    name: String,
    timeouts: Timeouts,
    running: Option<Running>,
}

struct Running {
    child: Child,
    stdin: ChildStdin,
    answers: Receiver<Result<(Value, Vec<u8>), FrameError>>,
    stderr: Arc<Mutex<Vec<String>>>,
}

impl Drop for Plugin {
    fn drop(&mut self) {
        self.stop();
    }
}

impl Plugin {
    /// Starts `command` (program and arguments) and waits for its `hello` answer.
    pub fn spawn(command: &[String], timeouts: Timeouts) -> Result<Self, LabelError> {
        let Some(program) = command.first() else {
            return Err(LabelError::Invalid(
                "an empty plugin command; give the program and its arguments".to_owned(),
            ));
        };
        let name = std::path::Path::new(program)
            .file_name()
            .map_or(program.clone(), |n| n.to_string_lossy().into_owned());
        let name = match command.get(1) {
            Some(script) if !script.starts_with('-') => format!("{name} {script}"),
            _ => name,
        };
        let mut plugin = Self {
            command: command.to_vec(),
            name,
            timeouts,
            running: None,
        };
        plugin.start()?;
        Ok(plugin)
    }

    /// A segmenter and a tracker sharing this one process (one model in memory).
    pub fn split(self) -> (PluginSegmenter, PluginTracker) {
        let shared = Arc::new(Mutex::new(self));
        (PluginSegmenter(shared.clone()), PluginTracker(shared))
    }

    fn failed(&self, detail: String) -> LabelError {
        let tail = self
            .running
            .as_ref()
            .and_then(|r| r.stderr.lock().ok().map(|l| l.join("\n")))
            .unwrap_or_default();
        let detail = if tail.is_empty() {
            detail
        } else {
            format!("{detail}; its stderr ended with:\n{tail}")
        };
        LabelError::PluginFailed {
            plugin: self.name.clone(),
            detail,
        }
    }

    fn start(&mut self) -> Result<(), LabelError> {
        let mut child = Command::new(&self.command[0])
            .args(&self.command[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| LabelError::PluginFailed {
                plugin: self.name.clone(),
                detail: format!("cannot start `{}`: {e}", self.command.join(" ")),
            })?;
        let (Some(stdin), Some(stdout), Some(stderr)) =
            (child.stdin.take(), child.stdout.take(), child.stderr.take())
        else {
            let _ = child.kill();
            return Err(self.failed("its pipes could not be opened".to_owned()));
        };
        let (tx, answers) = channel();
        std::thread::spawn(move || {
            let mut r = BufReader::new(stdout);
            loop {
                let m = read_message(&mut r);
                let stop = m.is_err();
                if tx.send(m).is_err() || stop {
                    break;
                }
            }
        });
        let lines = Arc::new(Mutex::new(Vec::new()));
        let keep = lines.clone();
        let name = self.name.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                tracing::info!("plugin {name}: {line}");
                if let Ok(mut l) = keep.lock() {
                    l.push(line);
                    let excess = l.len().saturating_sub(STDERR_LINES);
                    l.drain(..excess);
                }
            }
        });
        self.running = Some(Running {
            child,
            stdin,
            answers,
            stderr: lines,
        });
        let hello = json!({"op": "hello", "protocol": PROTOCOL});
        let (header, _) = self.request(&hello, &[], self.timeouts.start)?;
        if let Some(n) = header.get("name").and_then(Value::as_str) {
            self.name = format!("{n} ({})", self.name);
        }
        Ok(())
    }

    /// Kills the process, if running.
    fn stop(&mut self) {
        if let Some(mut r) = self.running.take() {
            let _ = r.child.kill();
            let _ = r.child.wait();
        }
    }

    /// Sends one request and waits up to `timeout` for its answer; an `ok: false` answer is a
    /// [`LabelError::Plugin`], anything else going wrong stops the process.
    fn request(
        &mut self,
        header: &Value,
        payload: &[&[u8]],
        timeout: Duration,
    ) -> Result<(Value, Vec<u8>), LabelError> {
        if self.running.is_none() {
            self.start()?;
        }
        let op = header["op"].as_str().unwrap_or("?").to_owned();
        let result = self.exchange(header, payload, timeout);
        let (answer, bytes) = match result {
            Ok(a) => a,
            Err(detail) => {
                let e = self.failed(format!("`{op}`: {detail}"));
                self.stop();
                return Err(e);
            }
        };
        match answer.get("ok").and_then(Value::as_bool) {
            Some(true) => Ok((answer, bytes)),
            Some(false) => Err(LabelError::Plugin {
                plugin: self.name.clone(),
                message: answer.get("error").map_or("(no message)".to_owned(), |m| {
                    m.as_str().map_or(m.to_string(), str::to_owned)
                }),
            }),
            None => {
                let e = self.failed(format!("`{op}`: answered {answer} without `ok`"));
                self.stop();
                Err(e)
            }
        }
    }

    fn exchange(
        &mut self,
        header: &Value,
        payload: &[&[u8]],
        timeout: Duration,
    ) -> Result<(Value, Vec<u8>), String> {
        let Some(r) = self.running.as_mut() else {
            return Err("not running".to_owned());
        };
        // A plugin that stops reading blocks this write: the writer gets its own thread, so the
        // timeout below still holds, and killing the plugin ends the write.
        let mut stdin = r.stdin.try_clone_for_write().map_err(|e| e.to_string())?;
        let mut buf = Vec::new();
        write_message(&mut buf, header, payload).map_err(|e| e.to_string())?;
        std::thread::spawn(move || {
            let _ = stdin.write_all(&buf).and_then(|()| stdin.flush());
        });
        match r.answers.recv_timeout(timeout) {
            Ok(Ok(answer)) => Ok(answer),
            Ok(Err(FrameError::Closed)) | Err(RecvTimeoutError::Disconnected) => {
                // Give a dying process a moment to be reaped, for its exit status.
                std::thread::sleep(Duration::from_millis(100));
                let status = r.child.try_wait().ok().flatten();
                Err(match status {
                    Some(s) => format!("the plugin exited ({s}) instead of answering"),
                    None => "the plugin closed its stdout instead of answering".to_owned(),
                })
            }
            Ok(Err(e)) => Err(format!("the plugin {e}")),
            Err(RecvTimeoutError::Timeout) => Err(format!(
                "no answer within {:.1} s; killed it (raise the timeout for slow models)",
                timeout.as_secs_f64()
            )),
        }
    }
}

/// Duplicates a pipe end so a writer thread can own it.
trait CloneForWrite: Sized {
    fn try_clone_for_write(&self) -> std::io::Result<std::fs::File>;
}

impl CloneForWrite for ChildStdin {
    fn try_clone_for_write(&self) -> std::io::Result<std::fs::File> {
        let fd = std::os::fd::AsFd::as_fd(self).try_clone_to_owned()?;
        Ok(std::fs::File::from(fd))
    }
}

/// Checks an answer's payload length and turns it into masks of `width x height`.
fn masks_of(
    plugin: &Plugin,
    bytes: Vec<u8>,
    (width, height): (usize, usize),
    count: usize,
) -> Result<Vec<Mask>, LabelError> {
    if bytes.len() != width * height * count {
        return Err(LabelError::PluginFailed {
            plugin: plugin.name.clone(),
            detail: format!(
                "answered {} mask bytes, expected {count} mask(s) of {width}x{height} = {}",
                bytes.len(),
                width * height * count
            ),
        });
    }
    Ok(bytes
        .chunks(width * height)
        .map(|m| Mask {
            width,
            height,
            data: m.iter().map(|&v| u8::from(v != 0)).collect(),
        })
        .collect())
}

fn lock(p: &Mutex<Plugin>) -> Result<std::sync::MutexGuard<'_, Plugin>, LabelError> {
    p.lock()
        .map_err(|_| LabelError::Invalid("the plugin's lock was poisoned by a panic".to_owned()))
}

/// A [`Segmenter`] in a plugin process.
pub struct PluginSegmenter(Arc<Mutex<Plugin>>);

/// A [`Tracker`] in a plugin process.
pub struct PluginTracker(Arc<Mutex<Plugin>>);

impl Segmenter for PluginSegmenter {
    fn segment(
        &mut self,
        frame: Rgb<'_>,
        clicks: &[Click],
        previous: Option<&Mask>,
    ) -> Result<Mask, LabelError> {
        check_frame(frame, "the frame to segment")?;
        let (w, h) = (frame.width, frame.height);
        if let Some(p) = previous
            && (p.width, p.height, p.data.len()) != (w, h, w * h)
        {
            return Err(LabelError::Invalid(format!(
                "the previous mask is {}x{} but the frame is {w}x{h}",
                p.width, p.height
            )));
        }
        let clicks: Vec<Value> = clicks
            .iter()
            .map(|c| json!([c.x, c.y, u8::from(c.positive)]))
            .collect();
        let header = json!({
            "op": "segment", "width": w, "height": h, "clicks": clicks,
            "previous": previous.is_some(),
        });
        let mut payload = vec![frame.data];
        if let Some(p) = previous {
            payload.push(&p.data);
        }
        let mut plugin = lock(&self.0)?;
        let timeout = plugin.timeouts.segment;
        let (_, bytes) = plugin.request(&header, &payload, timeout)?;
        let mut masks = masks_of(&plugin, bytes, (w, h), 1)?;
        Ok(masks.remove(0))
    }
}

impl Tracker for PluginTracker {
    fn propagate(
        &mut self,
        frames: &[Rgb<'_>],
        seed: usize,
        mask: &Mask,
    ) -> Result<Vec<Mask>, LabelError> {
        let (w, h) = check_propagate(frames, seed, mask)?;
        let header = json!({
            "op": "propagate", "width": w, "height": h, "frames": frames.len(), "seed": seed,
        });
        let mut payload: Vec<&[u8]> = frames.iter().map(|f| f.data).collect();
        payload.push(&mask.data);
        let mut plugin = lock(&self.0)?;
        let timeout = plugin.timeouts.per_frame * frames.len().max(1) as u32;
        let (_, bytes) = plugin.request(&header, &payload, timeout)?;
        masks_of(&plugin, bytes, (w, h), frames.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plugin_that_is_not_there_or_says_nothing_is_an_error_not_a_hang() {
        let missing = ["/nonexistent/plugin".to_owned()];
        let e = Plugin::spawn(&missing, Timeouts::default())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("cannot start `/nonexistent/plugin`"), "{e}");
        // `sleep` reads nothing and writes nothing: the hello times out.
        let quiet = Timeouts {
            start: Duration::from_millis(300),
            ..Timeouts::default()
        };
        let t = std::time::Instant::now();
        let e = Plugin::spawn(&["sleep".to_owned(), "30".to_owned()], quiet.clone());
        let e = e.err().unwrap().to_string();
        assert!(
            e.contains("no answer within 0.3 s") && e.contains("sleep 30"),
            "{e}"
        );
        assert!(t.elapsed() < Duration::from_secs(5));
        // `echo` answers garbage and exits.
        let e = Plugin::spawn(&["echo".to_owned(), "ready".to_owned()], quiet);
        let e = e.err().unwrap().to_string();
        assert!(e.contains("\"ready\", which is not a JSON header"), "{e}");
    }
}
