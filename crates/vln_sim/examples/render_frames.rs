//! Renders frames of the lab from the start pose and writes the last one as PNGs (RGB, depth,
//! labels) to the directory given as the first argument, to look at what the simulator sees.

use std::path::PathBuf;

use vln_core::{Pose2, Stamp};
use vln_sim::{SimConfig, Simulator, World};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "/tmp/vln_sim_frames".into()));
    let frames: usize = std::env::args().nth(2).map_or(Ok(20), |s| s.parse())?;
    std::fs::create_dir_all(&out)?;
    let world =
        World::from_path(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds/lab.yaml"))?;
    let mut sim = Simulator::new(world, SimConfig::default(), Pose2::new(4.0, 3.0, 0.0), Stamp::default())?;
    let start = std::time::Instant::now();
    let mut frame = sim.render_robot_view();
    for _ in 1..frames {
        frame = sim.render_robot_view();
    }
    let ms = start.elapsed().as_secs_f64() * 1000.0 / frames as f64;
    frame.rgb.save(out.join("rgb.png"))?;
    frame.depth_mm.save(out.join("depth_mm.png"))?;
    // Label ids scaled up so that they are visible.
    let labels = image::ImageBuffer::from_fn(frame.labels.width(), frame.labels.height(), |u, v| {
        image::Luma([(frame.labels.get_pixel(u, v)[0].saturating_mul(17)) as u8])
    });
    labels.save(out.join("labels.png"))?;
    println!("{{\"frames\": {frames}, \"wall_ms_per_frame\": {ms:.2}}}");
    Ok(())
}
