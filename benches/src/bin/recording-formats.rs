//! Recording formats: what a 30 Hz run of both 640x480 cameras costs to record raw, as JPEG and
//! as H.264 — the recorder's real encoding path ([`flowrt_episode::encode::Encoder`] into an
//! lz4 MCAP episode, the 500 Hz robot state and `/tf` included) on synthetic-world frames, with
//! the tool sweeping over the table. Reports the encoder's CPU time per frame (thread CPU time,
//! p50/p99/max, ms) and the record rate (bytes/s of the episode file, and of the camera messages
//! alone).
//!
//! Synthetic frames are flat-shaded polygons, which compress far better than a real camera's
//! noisy ones; the `noisy` scene adds per-pixel noise (uniform, ±`--noise` levels) as a stand-in
//! for sensor noise. Raw sizes do not depend on the scene.
//!
//! `cargo run --release -p flowrt-benches --bin recording-formats -- --out docs/recording-formats.json`

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use flowrt_episode::encode::{Encoder, Settings, channels};
use flowrt_episode::{Channel, EpisodeWriter};
use flowrt_runtime::msg::{FrameHeader, RobotState};
use flowrt_world::{TcpPose, World, WorldConfig};
use rand::{Rng, SeedableRng};
use rt_config::CameraEncoding;
use serde::Serialize;

#[derive(Parser, Debug)]
#[command(about = "record rate and encoder CPU cost of raw, JPEG and H.264 cameras")]
struct Cli {
    /// Seconds of 30 Hz frames per run.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Noise amplitude of the noisy scene, grey levels.
    #[arg(long, default_value_t = 6)]
    noise: u8,
    /// Write the result here as JSON.
    #[arg(long)]
    out: Option<PathBuf>,
}

const FPS: f64 = 30.0;
const STATE_HZ: u64 = 500;

#[derive(Serialize)]
struct Percentiles {
    p50: f64,
    p99: f64,
    max: f64,
}

fn percentiles(mut v: Vec<f64>) -> Percentiles {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Percentiles {
        p50: at(0.5),
        p99: at(0.99),
        max: *v.last().unwrap_or(&0.0),
    }
}

#[derive(Serialize)]
struct Run {
    encoding: &'static str,
    scene: &'static str,
    frames_per_camera: usize,
    /// Thread CPU time of one `Encoder::frame` call (one camera frame), ms.
    encode_cpu_ms_per_frame: Percentiles,
    /// Mean encoded message per camera frame, bytes.
    bytes_per_frame: f64,
    /// Both cameras' messages, bytes/s.
    camera_bytes_per_s: f64,
    /// Share of one core the camera encoding takes (CPU s per s of recording).
    encode_cpu_share: f64,
    /// Share of one core the MCAP writer takes for everything (lz4 chunks included), CPU s per s.
    writer_cpu_share: f64,
    /// The whole episode file (lz4 chunks, robot state, /tf), bytes/s.
    file_bytes_per_s: f64,
    /// `file_bytes_per_s` in MB/s (10^6).
    file_mb_per_s: f64,
}

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn run(encoding: CameraEncoding, scene: &'static str, cli: &Cli) -> Result<Run> {
    let settings = Settings {
        agent: encoding,
        hand: encoding,
        frame_every: 1,
        camera_fps: FPS,
        ..Settings::default()
    };
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("episode.mcap");
    let mut writer = EpisodeWriter::create_with(
        &path,
        rt_config::Compression::Lz4,
        4096,
        &channels(&settings),
    )?;
    let mut encoder = Encoder::new(&settings)?;
    let mut world = World::new(&WorldConfig {
        task: 2,
        ..WorldConfig::default()
    })?;
    let (w, h) = (world.agent_size().width_px, world.agent_size().height_px);
    let mut views = [
        vec![0u8; world.agent_rgb_len()],
        vec![0u8; world.hand_rgb_len()],
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let b = world.objects()[0];
    let frames = (cli.seconds * FPS).round() as usize;
    let span_s = frames as f64 / FPS;
    let (mut cpu_ms, mut camera_bytes) = (Vec::with_capacity(2 * frames), 0u64);
    let t0 = 1_000_000_000u64;
    let mut state_seq = 0u64;
    let mut writer_ns = 0u64;
    for k in 0..frames {
        let t = k as f64 / FPS;
        // The tool sweeps 10 cm back and forth behind the box, 20 cm above the table.
        let x = b.x_m as f64 + 0.1 * (t * 1.5).sin();
        world.step(
            &TcpPose::pointing_down([x, b.y_m as f64, 0.2]),
            0.04,
            1.0 / FPS,
        )?;
        world.render_agent_view(&mut views[0])?;
        world.render_hand_view(&mut views[1])?;
        if scene == "noisy" {
            let n = i16::from(cli.noise);
            for v in views.iter_mut().flat_map(|v| v.iter_mut()) {
                *v = (i16::from(*v) + rng.random_range(-n..=n)).clamp(0, 255) as u8;
            }
        }
        let capture_ns = t0 + (t * 1e9) as u64;
        for (channel, pixels) in [
            (Channel::FramesAgent, &views[0]),
            (Channel::FramesHand, &views[1]),
        ] {
            let header = FrameHeader {
                width: w,
                height: h,
                stride_bytes: w * 3,
                seq: k as u64,
                capture_ns,
                ..FrameHeader::default()
            };
            let start = thread_cpu_ns();
            let messages: Vec<_> = encoder
                .frame(channel, &header, pixels, capture_ns)?
                .collect();
            cpu_ms.push((thread_cpu_ns() - start) as f64 / 1e6);
            let start = thread_cpu_ns();
            for m in messages {
                camera_bytes += m.data.len() as u64;
                writer.write_message(&m)?;
            }
            writer_ns += thread_cpu_ns() - start;
        }
        // The robot states of this frame period.
        while state_seq * 1_000_000_000 / STATE_HZ <= (t * 1e9) as u64 {
            let host_ns = t0 + state_seq * 1_000_000_000 / STATE_HZ;
            let s = RobotState {
                seq: state_seq,
                host_ns,
                robot_mode: 7,
                tcp_pose: [x, b.y_m as f64, 0.2, 0.0, 3.14, 0.0],
                target_pose: [x + 0.001, b.y_m as f64, 0.2, 0.0, 3.14, 0.0],
                ..RobotState::default()
            };
            let messages: Vec<_> = encoder.state(&s, host_ns, host_ns).collect();
            let start = thread_cpu_ns();
            for m in messages {
                writer.write_message(&m)?;
            }
            writer_ns += thread_cpu_ns() - start;
            state_seq += 1;
        }
    }
    let start = thread_cpu_ns();
    let file = writer.finish(&Default::default())?;
    writer_ns += thread_cpu_ns() - start;
    let file_bytes = std::fs::metadata(&file)?.len() as f64;
    Ok(Run {
        encoding: rt_config::Choice::name(encoding),
        scene,
        frames_per_camera: frames,
        bytes_per_frame: camera_bytes as f64 / (2 * frames) as f64,
        encode_cpu_share: cpu_ms.iter().sum::<f64>() / 1e3 / span_s,
        writer_cpu_share: writer_ns as f64 / 1e9 / span_s,
        encode_cpu_ms_per_frame: percentiles(cpu_ms),
        camera_bytes_per_s: camera_bytes as f64 / span_s,
        file_bytes_per_s: file_bytes / span_s,
        file_mb_per_s: file_bytes / span_s / 1e6,
    })
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let mut runs = Vec::new();
    for scene in ["synthetic", "noisy"] {
        for encoding in [
            CameraEncoding::Raw,
            CameraEncoding::Jpeg,
            CameraEncoding::H264,
        ] {
            let r = run(encoding, scene, &cli).with_context(|| format!("{encoding:?} {scene}"))?;
            println!(
                "{:>4} {:>9}: {:7.2} MB/s file, {:7.1} kB/frame, encode {:.0}% + write {:.0}% of a core, p50 {:.2} p99 {:.2} max {:.2} ms/frame",
                r.encoding,
                r.scene,
                r.file_mb_per_s,
                r.bytes_per_frame / 1e3,
                r.encode_cpu_share * 100.0,
                r.writer_cpu_share * 100.0,
                r.encode_cpu_ms_per_frame.p50,
                r.encode_cpu_ms_per_frame.p99,
                r.encode_cpu_ms_per_frame.max
            );
            runs.push(r);
        }
    }
    let defaults = Settings::default();
    let out = serde_json::json!({
        "what": "two 640x480 cameras at 30 Hz, frame_every = 1, the 500 Hz robot state and /tf at 50 Hz, into an lz4 MCAP episode through flowrt_episode::encode::Encoder",
        "seconds": cli.seconds,
        "noise_levels": cli.noise,
        "jpeg_quality": defaults.jpeg_quality,
        "h264_bitrate_bps_per_camera": defaults.h264_bitrate_bps,
        "h264_keyframe_s": defaults.h264_keyframe_s,
        "cpu": std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|c| c.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_owned())),
        "load_average_at_end": std::fs::read_to_string("/proc/loadavg").ok().map(|l| l.split(' ').take(3).collect::<Vec<_>>().join(" ")),
        "cpus": std::thread::available_parallelism().map_or(0, |n| n.get()),
        "runs": runs,
    });
    let text = serde_json::to_string_pretty(&out)?;
    match &cli.out {
        Some(path) => std::fs::write(path, text + "\n")
            .with_context(|| format!("writing {}", path.display()))?,
        None => println!("{text}"),
    }
    Ok(())
}
