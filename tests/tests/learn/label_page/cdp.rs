//! A headless Chromium driven over the Chrome DevTools Protocol, with just enough of a
//! WebSocket client (RFC 6455: masked text frames out, text/ping/close in) written on std.
//! Input goes through `Input.dispatchMouseEvent`, so the page sees the same trusted mouse
//! events a person's clicks make; nothing here calls the page's handlers directly.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

/// The first Chromium on PATH (or `$FLOWRT_CHROMIUM`).
pub fn find() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("FLOWRT_CHROMIUM") {
        return Some(PathBuf::from(path));
    }
    let path = std::env::var_os("PATH")?;
    let names = [
        "chromium",
        "chromium-browser",
        "google-chrome",
        "google-chrome-stable",
    ];
    std::env::split_paths(&path)
        .flat_map(|dir| names.iter().map(move |n| dir.join(n)))
        .find(|p| p.is_file())
}

/// A running headless Chromium attached to the tab it opened; closed when dropped.
pub struct Chromium {
    page: WebSocket,
    next_id: u64,
    process: Group,
}

/// Chromium's process group (it leads it: renderers and the GPU process are in it too), killed
/// by its id when dropped, with the profile it ran in.
struct Group {
    child: Child,
    log: PathBuf,
    _profile: tempfile::TempDir,
}

impl Group {
    /// Fails the test if Chromium has exited, showing its log.
    fn check(&mut self, what: &str) {
        if let Ok(Some(status)) = self.child.try_wait() {
            panic!(
                "chromium exited ({status}) waiting for {what}:\n{}",
                self.log()
            );
        }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let group = self.child.id() as libc::pid_t;
        // SAFETY: kill(2) on the process group this test started (its leader's id).
        unsafe { libc::kill(-group, libc::SIGKILL) };
        let _ = self.child.wait();
    }
}

/// Calls `f` every 50 ms until it returns something, failing after `timeout` or when
/// Chromium exits.
fn poll<T>(
    group: &mut Group,
    what: &str,
    timeout: Duration,
    mut f: impl FnMut() -> Option<T>,
) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        group.check(what);
        assert!(
            start.elapsed() < timeout,
            "no {what} after {timeout:?}; chromium's log:\n{}",
            group.log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

impl Chromium {
    /// Starts `bin` headless on `url`, in a fresh profile, and attaches to that tab.
    pub fn launch(bin: &Path, url: &str) -> Self {
        let profile = tempfile::tempdir().unwrap();
        let log = profile.path().join("chromium.log");
        let child = Command::new(bin)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--remote-debugging-port=0",
                "--window-size=1280,1000",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg(url)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .process_group(0)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", bin.display()));
        let port_file = profile.path().join("DevToolsActivePort");
        let mut process = Group {
            child,
            log,
            _profile: profile,
        };
        // Chromium writes the port it picked into the profile once DevTools listens.
        let port: u16 = poll(
            &mut process,
            "DevToolsActivePort",
            Duration::from_secs(30),
            || {
                std::fs::read_to_string(&port_file)
                    .ok()
                    .and_then(|s| s.lines().next()?.trim().parse().ok())
            },
        );
        let ws = poll(
            &mut process,
            "the page's DevTools target",
            Duration::from_secs(30),
            || {
                let list: Value = serde_json::from_str(&http_get(port, "/json/list").ok()?).ok()?;
                list.as_array()?
                    .iter()
                    .find(|t| {
                        t["type"] == "page" && t["url"].as_str().is_some_and(|u| u.starts_with(url))
                    })
                    .and_then(|t| t["webSocketDebuggerUrl"].as_str().map(str::to_owned))
            },
        );
        Self {
            page: WebSocket::connect(&ws),
            next_id: 0,
            process,
        }
    }

    /// One DevTools command; its result.
    pub fn call(&mut self, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let message = json!({"id": id, "method": method, "params": params});
        self.page.send(&message.to_string());
        loop {
            let reply: Value = serde_json::from_str(&self.page.receive()).unwrap();
            // Events (no id) and replies to nothing we wait for are skipped.
            if reply["id"] == id {
                assert!(reply["error"].is_null(), "{method}: {}", reply["error"]);
                return reply["result"].clone();
            }
        }
    }

    /// The value of a JavaScript expression in the page (promises awaited).
    pub fn eval(&mut self, expression: &str) -> Value {
        let result = self.call(
            "Runtime.evaluate",
            json!({"expression": expression, "returnByValue": true, "awaitPromise": true}),
        );
        assert!(
            result["exceptionDetails"].is_null(),
            "{expression}: {}",
            result["exceptionDetails"]
        );
        result["result"]["value"].clone()
    }

    /// Waits until `expression` is true in the page.
    pub fn wait_for(&mut self, expression: &str, timeout: Duration) {
        let start = Instant::now();
        while self.eval(expression) != Value::Bool(true) {
            self.process.check(expression);
            assert!(
                start.elapsed() < timeout,
                "{expression} still false after {timeout:?}; the page says: {}",
                self.eval("document.getElementById('status').textContent")
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// A press and release of `button` (`left`, `right`) at viewport point (x, y), after a
    /// move there; `modifiers` as CDP counts them (8: shift).
    pub fn click(&mut self, (x, y): (f64, f64), button: &str, modifiers: u32) {
        let event = |kind: &str, buttons: u32| {
            json!({"type": kind, "x": x, "y": y, "button": button, "buttons": buttons,
                   "clickCount": 1, "modifiers": modifiers})
        };
        let held = if button == "right" { 2 } else { 1 };
        self.call(
            "Input.dispatchMouseEvent",
            json!({"type": "mouseMoved", "x": x, "y": y}),
        );
        self.call("Input.dispatchMouseEvent", event("mousePressed", held));
        self.call("Input.dispatchMouseEvent", event("mouseReleased", 0));
    }

    /// The viewport centre of the element with `id`.
    pub fn centre_of(&mut self, id: &str) -> (f64, f64) {
        let r = self.eval(&format!(
            "(() => {{ const r = document.getElementById({id:?}).getBoundingClientRect(); \
             return [r.left + r.width / 2, r.top + r.height / 2]; }})()"
        ));
        (r[0].as_f64().unwrap(), r[1].as_f64().unwrap())
    }
}

impl Drop for Chromium {
    fn drop(&mut self) {
        // Ask it to quit; the group's own drop then waits for it and kills what is left.
        self.next_id += 1;
        let close = json!({"id": self.next_id, "method": "Browser.close"});
        self.page.send_quietly(&close.to_string());
    }
}

/// `GET path` on 127.0.0.1:`port`: the body.
fn http_get(port: u16, path: &str) -> std::io::Result<String> {
    let mut stream = TcpStream::connect(("127.0.0.1", port))?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    write!(
        stream,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
    )?;
    let mut reader = BufReader::new(stream);
    let mut length = 0;
    loop {
        let mut line = String::new();
        reader.read_line(&mut line)?;
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some((name, value)) = line.split_once(':')
            && name.eq_ignore_ascii_case("content-length")
        {
            length = value.trim().parse().unwrap_or(0);
        }
    }
    let mut body = vec![0; length];
    reader.read_exact(&mut body)?;
    Ok(String::from_utf8_lossy(&body).into_owned())
}

/// A client WebSocket over plain TCP.
struct WebSocket {
    stream: BufReader<TcpStream>,
}

impl WebSocket {
    /// Opens `url` (`ws://127.0.0.1:PORT/PATH`).
    fn connect(url: &str) -> Self {
        let rest = url.strip_prefix("ws://").expect("a ws:// DevTools URL");
        let (host, path) = rest.split_at(rest.find('/').unwrap());
        let stream = TcpStream::connect(host).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(60)))
            .unwrap();
        let mut stream = BufReader::new(stream);
        // The key is fixed: its only job is to prove the server speaks WebSocket, and the
        // server is the one this test started.
        write!(
            stream.get_mut(),
            "GET {path} HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
        )
        .unwrap();
        let mut status = String::new();
        stream.read_line(&mut status).unwrap();
        assert!(status.contains(" 101 "), "no WebSocket upgrade: {status}");
        loop {
            let mut line = String::new();
            stream.read_line(&mut line).unwrap();
            if line.trim_end().is_empty() {
                break;
            }
        }
        Self { stream }
    }

    fn send(&mut self, text: &str) {
        self.write_frame(0x1, text.as_bytes())
            .expect("a DevTools command is sent");
    }

    fn send_quietly(&mut self, text: &str) {
        let _ = self.write_frame(0x1, text.as_bytes());
    }

    /// One frame with FIN set; client frames are masked (any key does).
    fn write_frame(&mut self, opcode: u8, payload: &[u8]) -> std::io::Result<()> {
        let key = [0x37, 0xfa, 0x21, 0x3d];
        let mut frame = vec![0x80 | opcode];
        match payload.len() {
            n if n < 126 => frame.push(0x80 | n as u8),
            n if n <= 0xffff => {
                frame.push(0x80 | 126);
                frame.extend_from_slice(&(n as u16).to_be_bytes());
            }
            n => {
                frame.push(0x80 | 127);
                frame.extend_from_slice(&(n as u64).to_be_bytes());
            }
        }
        frame.extend_from_slice(&key);
        frame.extend(payload.iter().enumerate().map(|(i, b)| b ^ key[i % 4]));
        self.stream.get_mut().write_all(&frame)
    }

    /// The next text message, fragments joined; pings answered.
    fn receive(&mut self) -> String {
        let mut message = Vec::new();
        loop {
            let stream = &mut self.stream;
            let mut head = [0u8; 2];
            stream.read_exact(&mut head).expect("a WebSocket frame");
            let (fin, opcode) = (head[0] & 0x80 != 0, head[0] & 0x0f);
            let len = match head[1] & 0x7f {
                126 => {
                    let mut b = [0u8; 2];
                    stream.read_exact(&mut b).unwrap();
                    u16::from_be_bytes(b) as usize
                }
                127 => {
                    let mut b = [0u8; 8];
                    stream.read_exact(&mut b).unwrap();
                    u64::from_be_bytes(b) as usize
                }
                n => n as usize,
            };
            let mut payload = vec![0; len];
            stream.read_exact(&mut payload).unwrap();
            match opcode {
                0x9 => self.write_frame(0xa, &payload).unwrap(),
                0x8 => panic!("chromium closed the DevTools connection"),
                0x0..=0x2 => {
                    message.extend_from_slice(&payload);
                    if fin {
                        return String::from_utf8(message).unwrap();
                    }
                }
                _ => {}
            }
        }
    }
}
