//! Writes the agent view, hand view and label image of a task's start to PNG files, to look at.
//!
//! `cargo run --release -p flowrt-world --example snapshot -- TASK SCENARIO SEED OUT_DIR`

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use flowrt_world::{TcpPose, ViewSize, World, WorldConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [task, scenario, seed, out_dir] = args.as_slice() else {
        return Err("usage: snapshot TASK SCENARIO SEED OUT_DIR (e.g. 2 seen 0 /tmp)".into());
    };
    let config = WorldConfig {
        task: task.parse()?,
        scenario: scenario.parse()?,
        seed: seed.parse()?,
        ..WorldConfig::default()
    };
    let mut world = World::new(&config)?;
    let start = world.objects()[0];
    // Hover beside the object, on the side the hand camera sees from.
    let tcp = TcpPose::pointing_down([start.x_m as f64 - 0.07, start.y_m as f64, 0.05]);
    world.step(&tcp, 0.02, 1.0 / 30.0)?;
    let out = Path::new(out_dir);
    let (agent, hand) = (world.agent_size(), world.hand_size());
    let mut rgb = vec![0u8; world.agent_rgb_len()];
    world.render_agent_view(&mut rgb)?;
    save(
        &out.join(format!("world_task{task}_agent.png")),
        agent,
        png::ColorType::Rgb,
        &rgb,
    )?;
    let mut rgb = vec![0u8; world.hand_rgb_len()];
    world.render_hand_view(&mut rgb)?;
    save(
        &out.join(format!("world_task{task}_hand.png")),
        hand,
        png::ColorType::Rgb,
        &rgb,
    )?;
    let mut labels = vec![0u8; world.labels_len()];
    world.render_agent_labels(&mut labels)?;
    // Spread the few label values over the grey range so they are visible.
    let visible: Vec<u8> = labels.iter().map(|&l| l.saturating_mul(60)).collect();
    let labels_path = out.join(format!("world_task{task}_labels.png"));
    save(&labels_path, agent, png::ColorType::Grayscale, &visible)?;
    Ok(())
}

fn save(
    path: &Path,
    size: ViewSize,
    colour: png::ColorType,
    data: &[u8],
) -> Result<(), Box<dyn std::error::Error>> {
    let file = BufWriter::new(File::create(path)?);
    let mut encoder = png::Encoder::new(file, size.width_px, size.height_px);
    encoder.set_color(colour);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header()?.write_image_data(data)?;
    println!("wrote {}", path.display());
    Ok(())
}
