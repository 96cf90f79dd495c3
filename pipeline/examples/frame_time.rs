//! Frame times of a scene on one engine, for profiling without the CLI:
//! `cargo run --release -p texshade-pipeline --example frame_time -- SCENE.toml SIZE FRAMES [naive|vm|lowp]`.

use std::path::Path;
use std::time::Instant;

use texshade_pipeline::{engines, render_with, EngineKind, RenderOptions, Scene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .ok_or("usage: frame_time SCENE.toml [SIZE] [FRAMES] [ENGINE]")?;
    let size: u32 = args.get(2).map_or(Ok(512), |s| s.parse())?;
    let frames: usize = args.get(3).map_or(Ok(5), |s| s.parse())?;
    let kind = match args.get(4).map(String::as_str) {
        Some("naive") => EngineKind::Naive,
        Some("lowp") => EngineKind::Lowp,
        _ => EngineKind::Vm,
    };
    let scene = Scene::load(Path::new(path))?;
    let engines = engines(&scene, kind)?;
    let opts = RenderOptions {
        size: Some((size, size)),
        keep_f32: false,
        engine: kind,
    };
    let mut times = Vec::new();
    let mut frags = 0;
    for _ in 0..frames {
        let t0 = Instant::now();
        let out = render_with(&scene, &engines, &opts)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        frags = out.stats.fragments;
    }
    times.sort_by(f64::total_cmp);
    let med = times[times.len() / 2];
    println!(
        "{size}x{size} {kind:?}: median {med:.2} ms ({:.2}..{:.2}), {:.1} Mfrag/s",
        times[0],
        times[times.len() - 1],
        frags as f64 / med / 1e3
    );
    Ok(())
}
