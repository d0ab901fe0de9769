//! Frame latency into Python next to Rust: publish -> frame readable by the subscriber.
//!
//! One publisher sends `--frames` camera-sized frames (`frames/agent`, `[u8]` + FrameHeader, as
//! flowrt-camera does) at `--hz`; two subscriber processes receive every frame at once: this
//! binary as a Rust subscriber (latency taken when the payload slice is in hand) and
//! `python/bench/frame_latency.py` on the iceoryx2 PyPI bindings (latency taken when the numpy
//! view of the shared memory is built). Both busy-poll and take CLOCK_MONOTONIC minus the
//! header's `publish_ns`, which the bus stamps just before the send.
//!
//! `cargo run --release -p flowrt-benches --bin python_frames -- --json python_frames.json`
//! (needs the venv: `python/venv.sh target/py-venv`).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use flowrt_benches::{Percentiles, latency_histogram};
use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{FrameHeader, PixelFormat, topic};
use flowrt_runtime::time::now_ns;
use serde::Serialize;

#[derive(Debug, Parser)]
#[command(about = "frame latency publish -> view: Python (numpy over iceoryx2) vs Rust")]
struct Args {
    /// Write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Frames to publish.
    #[arg(long, default_value_t = 1000)]
    frames: u64,
    /// Publishing rate.
    #[arg(long, default_value_t = 100.0)]
    hz: f64,
    /// Frame width and height in pixels (RGB).
    #[arg(long, num_args = 2, default_values_t = [640, 480])]
    size: Vec<u32>,
    /// The venv's interpreter with the flowrt package.
    #[arg(long, default_value = "target/py-venv/bin/python")]
    python: PathBuf,
    /// Internal: run as the Rust subscriber of this namespace.
    #[arg(long, hide = true)]
    receiver: Option<String>,
}

/// One subscriber's result.
#[derive(Debug, Serialize)]
struct Row {
    subscriber: &'static str,
    latency: Percentiles,
    lost: u64,
}

/// A subscriber process: ready once it printed `ready`, its result is its last stdout line.
struct Subscriber {
    name: &'static str,
    child: Child,
    lines: std::io::Lines<BufReader<ChildStdout>>,
}

impl Subscriber {
    fn spawn(name: &'static str, mut cmd: Command) -> Result<Self> {
        let mut child = cmd
            .stdout(Stdio::piped())
            .spawn()
            .with_context(|| format!("starting the {name} subscriber"))?;
        let stdout = child.stdout.take().context("piped stdout")?;
        let mut s = Self {
            name,
            child,
            lines: BufReader::new(stdout).lines(),
        };
        match s.lines.next() {
            Some(Ok(line)) if line == "ready" => Ok(s),
            other => bail!("the {name} subscriber did not start: {other:?}"),
        }
    }

    fn result(mut self) -> Result<Row> {
        let line = self
            .lines
            .next()
            .with_context(|| format!("the {} subscriber printed no result", self.name))??;
        self.child.wait()?;
        let v: serde_json::Value = serde_json::from_str(&line)?;
        let mut hist = latency_histogram();
        for ns in v["latencies_ns"].as_array().context("latencies_ns")? {
            hist.record(ns.as_u64().context("a latency in ns")?.max(1))?;
        }
        Ok(Row {
            subscriber: self.name,
            latency: Percentiles::of(&hist),
            lost: v["lost"].as_u64().unwrap_or(0),
        })
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    if let Some(namespace) = &args.receiver {
        return rust_subscriber(namespace, args.frames);
    }
    let [width, height] = [args.size[0], args.size[1]];
    let namespace = format!("pyframes{}", std::process::id());
    let bus = Bus::builder()
        .namespace(&namespace)
        .name("python-frames")
        .create()?;
    let len = (width * 3 * height) as usize;
    let publisher = bus
        .slice_publisher::<FrameHeader>(topic::FRAMES_AGENT)
        .max_len(len)
        .create()?;
    let frames = args.frames.to_string();
    let mut rust = Command::new(std::env::current_exe()?);
    rust.args(["--receiver", &namespace, "--frames", &frames]);
    let mut python = Command::new(&args.python);
    python.arg("python/bench/frame_latency.py").args([
        "--namespace",
        &namespace,
        "--frames",
        &frames,
    ]);
    let subscribers = [
        Subscriber::spawn("rust", rust)?,
        Subscriber::spawn("python", python)
            .context("is the venv there? python/venv.sh target/py-venv")?,
    ];
    let period = Duration::from_secs_f64(1.0 / args.hz);
    let start = Instant::now();
    for k in 0..args.frames {
        std::thread::sleep((start + period * k as u32).saturating_duration_since(Instant::now()));
        let mut loan = publisher.loan(len)?;
        loan.payload_mut().fill(k as u8);
        *loan.header_mut() = FrameHeader {
            format: PixelFormat::Rgb8.code(),
            width,
            height,
            stride_bytes: width * 3,
            capture_ns: now_ns(),
            ..FrameHeader::default()
        };
        loan.send()?;
    }
    let rows = subscribers
        .into_iter()
        .map(Subscriber::result)
        .collect::<Result<Vec<_>>>()?;
    println!(
        "{:<7} {:>8} {:>6} {:>10} {:>10} {:>10} {:>10}",
        "side", "frames", "lost", "p50_us", "p99_us", "p99.9_us", "max_us"
    );
    let us = |ns: u64| ns as f64 / 1e3;
    for r in &rows {
        let l = r.latency;
        println!(
            "{:<7} {:>8} {:>6} {:>10.1} {:>10.1} {:>10.1} {:>10.1}",
            r.subscriber,
            l.samples,
            r.lost,
            us(l.p50_ns),
            us(l.p99_ns),
            us(l.p999_ns),
            us(l.max_ns)
        );
    }
    if let Some(path) = &args.json {
        let json = serde_json::json!({
            "frame": {"width": width, "height": height, "bytes": len, "hz": args.hz},
            "results": rows,
        });
        std::fs::write(path, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// Busy-polls `frames/agent` until frame `frames` (or 2 s of silence); prints the latencies.
fn rust_subscriber(namespace: &str, frames: u64) -> Result<()> {
    let bus = Bus::builder()
        .namespace(namespace)
        .name("rust-frames")
        .create()?;
    let sub = bus
        .slice_subscriber::<FrameHeader>(topic::FRAMES_AGENT)
        .create()?;
    println!("ready");
    let (mut latencies, mut seen, mut last_seq) = (Vec::new(), 0u64, 0u64);
    let mut quiet_until = Instant::now() + Duration::from_secs(30);
    while last_seq < frames && Instant::now() < quiet_until {
        let Some(s) = sub.receive()? else { continue };
        std::hint::black_box(s.payload().len());
        latencies.push(now_ns().saturating_sub(s.header().publish_ns));
        (last_seq, seen) = (s.header().seq, seen + 1);
        quiet_until = Instant::now() + Duration::from_secs(2);
    }
    let out = serde_json::json!({"latencies_ns": latencies, "lost": last_seq - seen});
    println!("{out}");
    Ok(())
}
