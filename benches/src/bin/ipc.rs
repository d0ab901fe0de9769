//! IPC benchmark: one-way latency of a payload through flowrt's iceoryx2 bus against a Unix
//! domain socket, between two processes, for 64 B to 4 MiB.
//!
//! Latency runs from "payload complete in the sender's memory" (the sender takes t0 after writing
//! the last byte) to "payload readable by the receiver" (the receiver takes t1 when it can read
//! every byte: the sample is in its hands for iceoryx2, `read_exact` has returned for the socket).
//! Both take CLOCK_MONOTONIC, one clock for the host. The receiver answers each ping with a small
//! pong carrying t1 - t0, and the sender waits for it before the next ping (ping-pong), so every
//! sample is measured on an idle link. Both sides busy-poll.
//!
//! `cargo run --release -p flowrt-benches --bin ipc -- --json ipc.json`

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use flowrt_benches::{Percentiles, latency_histogram};
use flowrt_runtime::bus::Bus;
use flowrt_runtime::msg::{FrameHeader, Topic};
use flowrt_runtime::time::now_ns;
use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;

const SIZES: [usize; 4] = [64, 64 << 10, 1 << 20, 4 << 20];
const WARMUP: u64 = 500;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
enum Transport {
    Iceoryx2,
    Uds,
}

#[derive(Debug, Parser)]
#[command(about = "one-way payload latency: iceoryx2 (flowrt's bus) vs a Unix domain socket")]
struct Args {
    /// Write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Measured samples per row (after warm-up).
    #[arg(long, default_value_t = 10_000)]
    samples: u64,
    /// Internal: run as the receiving process.
    #[arg(long, hide = true)]
    receiver: Option<Transport>,
    /// Internal: payload size of the receiving process.
    #[arg(long, hide = true, default_value_t = 0)]
    size: usize,
    /// Internal: bus namespace or socket path of the receiving process.
    #[arg(long, hide = true, default_value = "")]
    endpoint: String,
}

/// The receiver's answer to one ping.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("flowrt_bench::Pong")]
#[repr(C)]
struct Pong {
    seq: u64,
    latency_ns: u64,
}

fn topic(name: &'static str) -> Topic {
    Topic {
        name,
        max_publishers: 1,
        max_subscribers: 1,
        buffer: 2,
        history: 0,
        max_borrowed: 1,
        notify: false,
    }
}
const PING: &str = "bench/ping";
const PONG: &str = "bench/pong";

#[derive(Debug, Serialize)]
struct Row {
    transport: Transport,
    payload_bytes: usize,
    #[serde(flatten)]
    latency: Percentiles,
}

fn main() -> Result<()> {
    let args = Args::parse();
    if let Some(transport) = args.receiver {
        return match transport {
            Transport::Iceoryx2 => iceoryx2_receiver(&args.endpoint, args.size),
            Transport::Uds => uds_receiver(&args.endpoint, args.size),
        };
    }
    let mut rows = Vec::new();
    println!(
        "{:<9} {:>10} {:>8} {:>10} {:>10} {:>10} {:>10}",
        "transport", "bytes", "samples", "p50_us", "p99_us", "p99.9_us", "max_us"
    );
    for transport in [Transport::Iceoryx2, Transport::Uds] {
        for size in SIZES {
            let latency = match transport {
                Transport::Iceoryx2 => iceoryx2_sender(size, args.samples)?,
                Transport::Uds => uds_sender(size, args.samples)?,
            };
            let us = |ns: u64| ns as f64 / 1e3;
            println!(
                "{:<9} {:>10} {:>8} {:>10.2} {:>10.2} {:>10.2} {:>10.2}",
                format!("{transport:?}").to_lowercase(),
                size,
                latency.samples,
                us(latency.p50_ns),
                us(latency.p99_ns),
                us(latency.p999_ns),
                us(latency.max_ns)
            );
            rows.push(Row {
                transport,
                payload_bytes: size,
                latency,
            });
        }
    }
    if let Some(path) = &args.json {
        let json = serde_json::json!({ "results": rows });
        std::fs::write(path, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// Starts this binary as the receiver of one row; killed on drop.
struct Receiver(Child);

impl Receiver {
    fn spawn(transport: Transport, size: usize, endpoint: &str) -> Result<Self> {
        let name = match transport {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Uds => "uds",
        };
        let child = Command::new(std::env::current_exe()?)
            .args([
                "--receiver",
                name,
                "--size",
                &size.to_string(),
                "--endpoint",
                endpoint,
            ])
            .spawn()
            .context("spawning the receiver process")?;
        Ok(Self(child))
    }
}

impl Drop for Receiver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Writes every byte of `buf` (so the payload is really complete in memory) with a value of `seq`.
fn fill(buf: &mut [u8], seq: u64) {
    buf.fill(seq as u8);
}

fn iceoryx2_sender(size: usize, samples: u64) -> Result<Percentiles> {
    let namespace = format!("ipcbench{}_{size}", std::process::id());
    let bus = Bus::builder()
        .namespace(&namespace)
        .name("ipc-sender")
        .create()?;
    let ping = bus
        .slice_publisher::<FrameHeader>(topic(PING))
        .max_len(size)
        .create()?;
    let pong = bus.subscriber::<Pong>(topic(PONG)).create()?;
    let _rx = Receiver::spawn(Transport::Iceoryx2, size, &namespace)?;
    let mut hist = latency_histogram();
    let mut seq = 0;
    while hist.len() < samples {
        seq += 1;
        let mut loan = ping.loan(size)?;
        fill(loan.payload_mut(), seq);
        // The header is part of the payload: write it, then take t0 (as the camera does).
        *loan.header_mut() = FrameHeader {
            width: seq as u32,
            ..Default::default()
        };
        loan.header_mut().capture_ns = now_ns(); // t0: payload and header complete in memory
        loan.send()?;
        // Wait for this ping's pong; before the receiver is connected pings are lost, so resend.
        let deadline = Instant::now() + Duration::from_millis(200);
        let answer = loop {
            if let Some(p) = pong.receive()? {
                if p.seq == seq {
                    break Some(*p);
                }
            } else if Instant::now() > deadline {
                break None;
            }
            std::hint::spin_loop();
        };
        match answer {
            Some(p) if seq > WARMUP => hist.record(p.latency_ns.max(1))?,
            Some(_) => {}
            None if seq > WARMUP * 20 => bail!("the iceoryx2 receiver stopped answering"),
            None => {}
        }
    }
    Ok(Percentiles::of(&hist))
}

fn iceoryx2_receiver(namespace: &str, size: usize) -> Result<()> {
    let bus = Bus::builder()
        .namespace(namespace)
        .name("ipc-receiver")
        .create()?;
    let ping = bus.slice_subscriber::<FrameHeader>(topic(PING)).create()?;
    let pong = bus.publisher::<Pong>(topic(PONG)).create()?;
    loop {
        if let Some(sample) = ping.receive()? {
            let t1 = now_ns(); // every byte of the sample is readable in place
            let h = *sample.header();
            if sample.payload().len() != size {
                bail!("got {} bytes, expected {size}", sample.payload().len());
            }
            pong.send(Pong {
                seq: u64::from(h.width),
                latency_ns: t1 - h.capture_ns,
            })?;
        }
        std::hint::spin_loop();
    }
}

fn uds_sender(size: usize, samples: u64) -> Result<Percentiles> {
    let path = std::env::temp_dir().join(format!("flowrt-ipc-{}-{size}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener =
        UnixListener::bind(&path).with_context(|| format!("binding {}", path.display()))?;
    let _rx = Receiver::spawn(Transport::Uds, size, &path.to_string_lossy())?;
    let (mut stream, _) = listener.accept()?;
    let _ = std::fs::remove_file(&path);
    let mut buf = vec![0u8; size];
    let mut answer = [0u8; 8];
    let mut hist = latency_histogram();
    for seq in 1..=samples + WARMUP {
        fill(&mut buf, seq);
        buf[..8].copy_from_slice(&now_ns().to_ne_bytes()); // t0: complete in the sender's buffer
        stream.write_all(&buf)?;
        stream.read_exact(&mut answer)?;
        if seq > WARMUP {
            hist.record(u64::from_ne_bytes(answer).max(1))?;
        }
    }
    Ok(Percentiles::of(&hist))
}

fn uds_receiver(path: &str, size: usize) -> Result<()> {
    let mut stream = UnixStream::connect(path).with_context(|| format!("connecting to {path}"))?;
    let mut buf = vec![0u8; size];
    loop {
        if stream.read_exact(&mut buf).is_err() {
            return Ok(()); // the sender is done
        }
        let t1 = now_ns(); // read_exact returned: every byte is in our buffer
        let t0 = u64::from_ne_bytes(buf[..8].try_into()?);
        stream.write_all(&(t1 - t0).to_ne_bytes())?;
    }
}
