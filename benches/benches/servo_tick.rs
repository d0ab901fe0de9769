//! Criterion: one servo tick over plain values (fault checks, scheduler, Ruckig step, safety),
//! on an arm that follows the command exactly, with a chunk every h_e actions.

use criterion::{Criterion, criterion_group, criterion_main};
use flowrt_runtime::motion::TcpPose;
use flowrt_runtime::msg::ActionChunk;
use flowrt_runtime::rtde::RobotSample;
use flowrt_servo::{ServoTick, TickInput};

const HOME: [f64; 6] = [0.13, -0.49, 0.39, 0.0, 3.14, 0.0];

fn tick(c: &mut Criterion) {
    let cfg = rt_config::Config::embedded();
    let period_ns = cfg.servo.period_ns();
    let ticks_per_chunk = cfg.cadence.h_e as u64 * cfg.cadence.action_dt_ns() / period_ns;
    let mut servo = ServoTick::new(&cfg, TcpPose::from_ur(HOME), 0.0).expect("valid limits");
    let mut sample = RobotSample {
        actual_tcp_pose: HOME,
        robot_mode: 7,
        safety_mode: 1,
        runtime_state: 2,
        safety_status_bits: 1,
        speed_scaling: 1.0,
        ..RobotSample::default()
    };
    let (mut now_ns, mut k, mut next_id) = (1_000_000_000u64, 0u64, 1u64);
    c.bench_function("servo_tick", |b| {
        b.iter(|| {
            now_ns += period_ns;
            k += 1;
            let mut chunk = None;
            if k % ticks_per_chunk == 1 {
                let mut ch = ActionChunk {
                    chunk_id: next_id,
                    t_obs_ns: now_ns - period_ns,
                    dt_ns: cfg.cadence.action_dt_ns(),
                    ..ActionChunk::default()
                };
                next_id += 1;
                let dx = if (k / 5000) % 2 == 0 { 0.002 } else { -0.002 };
                for _ in 0..cfg.cadence.h_a {
                    let _ = ch.push([dx, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04]);
                }
                chunk = Some(ch);
            }
            let out = servo.update(&TickInput {
                now_ns,
                sample: &sample,
                sample_host_ns: now_ns - period_ns,
                link_up: true,
                chunk: chunk.as_ref(),
            });
            sample.actual_tcp_pose = out.command.target;
            std::hint::black_box(out.command.seq)
        })
    });
}

criterion_group!(benches, tick);
criterion_main!(benches);
