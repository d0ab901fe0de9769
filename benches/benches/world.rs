//! Rendering cost of the synthetic world: both camera views at 640x480 per frame (target: well
//! under 5 ms together), the label image, and one 30 Hz physics step with the tool pushing.
//! Criterion writes its estimates as JSON under target/criterion/; a timed pass over many frames
//! adds p50/p99 per frame, printed and written to target/criterion/world_frame_percentiles.json.

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use flowrt_world::{TcpPose, World, WorldConfig};

const DT_S: f64 = 1.0 / 30.0;
const PERCENTILE_FRAMES: usize = 2000;

/// Task 2 with the gripper low behind the black box, so the views show every kind of polygon.
fn world() -> World {
    let mut world = World::new(&WorldConfig {
        task: 2,
        ..WorldConfig::default()
    })
    .expect("valid config");
    let b = world.objects()[0];
    let tcp = TcpPose::pointing_down([b.x_m as f64 + 0.07, b.y_m as f64, 0.02]);
    world.step(&tcp, 0.03, DT_S).expect("valid step");
    world
}

fn both_views(world: &mut World, agent: &mut [u8], hand: &mut [u8]) {
    world.render_agent_view(agent).expect("sized buffer");
    world.render_hand_view(hand).expect("sized buffer");
}

fn bench_world(c: &mut Criterion) {
    let mut w = world();
    let (mut agent, mut hand) = (vec![0u8; w.agent_rgb_len()], vec![0u8; w.hand_rgb_len()]);
    let mut labels = vec![0u8; w.labels_len()];
    c.bench_function("world/agent+hand 640x480", |b| {
        b.iter(|| both_views(&mut w, black_box(&mut agent), black_box(&mut hand)))
    });
    c.bench_function("world/labels 640x480", |b| {
        b.iter(|| {
            w.render_agent_labels(black_box(&mut labels))
                .expect("sized buffer")
        })
    });
    let b0 = w.objects()[0];
    let (x, y) = (b0.x_m as f64 + 0.07, b0.y_m as f64);
    let mut k = 0u32;
    c.bench_function("world/step 1/30 s pushing", |b| {
        b.iter(|| {
            // Back and forth by 1 cm a frame, so the fingers keep touching the box.
            k += 1;
            let dx = if k % 20 < 10 { -0.01 } else { 0.01 } * f64::from(k % 10);
            w.step(&TcpPose::pointing_down([x + dx, y, 0.02]), 0.03, DT_S)
                .expect("valid step")
        })
    });
    percentiles(&mut agent, &mut hand);
}

/// Times each of many frames of both views and reports the median and the 99th percentile.
fn percentiles(agent: &mut [u8], hand: &mut [u8]) {
    let mut w = world();
    let mut frame_ns: Vec<u64> = (0..PERCENTILE_FRAMES)
        .map(|_| {
            let start = Instant::now();
            both_views(&mut w, agent, hand);
            start.elapsed().as_nanos() as u64
        })
        .collect();
    frame_ns.sort_unstable();
    let at = |q: f64| frame_ns[((frame_ns.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    let json = format!(
        "{{\"bench\":\"world/agent+hand 640x480\",\"frames\":{},\"p50_us\":{:.1},\"p99_us\":{:.1},\"max_us\":{:.1}}}",
        frame_ns.len(),
        at(0.5),
        at(0.99),
        at(1.0)
    );
    println!("{json}");
    let criterion_dir = std::env::current_exe().ok().and_then(|exe| {
        exe.ancestors()
            .nth(3)
            .map(|target| target.join("criterion"))
    });
    if let Some(dir) = criterion_dir {
        let written = std::fs::create_dir_all(&dir)
            .and_then(|()| std::fs::write(dir.join("world_frame_percentiles.json"), &json));
        if let Err(err) = written {
            eprintln!("could not write {}: {err}", dir.display());
        }
    }
}

criterion_group!(benches, bench_world);
criterion_main!(benches);
