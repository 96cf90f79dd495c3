//! The exact reference of `examples/scenes/fig7.toml` and the rendered image's error
//! against it (docs/glossy.md):
//!
//! ```sh
//! cargo run --release -p texshade-pipeline --example fig7_reference -- [SIZE] [OUT_DIR]
//! ```
//!
//! The scene's materials declare their exact model (`reference = { glossy = [...] }`), so
//! [`texshade_pipeline::reference::render`] ray-casts the tessellated spheres in f64 and
//! shades each hit with the exact lobe integrals of the sky at the exact per-pixel
//! reflection vector ([`texshade_pipeline::envmap::reference`]). The VM's f32 image is
//! compared over the measured pixels. Writes `fig7-reference.png` and `fig7-error.png`
//! (largest channel error, red at 0.05) to OUT_DIR (default `docs`) and prints the metrics.

use std::path::{Path, PathBuf};

use texshade_pipeline::framebuffer::{quantise4, Framebuffer};
use texshade_pipeline::reference::{self, compare, error_map, ReferenceOptions};
use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let size: u32 = args.first().map_or(Ok(384), |s| s.parse())?;
    let out_dir = PathBuf::from(args.get(1).map_or("docs", String::as_str));
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scene = Scene::load(&root.join("examples/scenes/fig7.toml"))?;
    let opts = RenderOptions {
        size: Some((size, size)),
        keep_f32: true,
        engine: EngineKind::Vm,
    };
    let shown = render(&scene, &opts)?.framebuffer;
    let got = shown.rgba32f.as_ref().ok_or("no f32 output")?;
    let exact = reference::render(
        &scene,
        &ReferenceOptions::for_scene(&scene, Some((size, size))),
    )?;
    let m = compare(&exact, got)?;
    let picture = |rgba8: Vec<[u8; 4]>| Framebuffer {
        rgba8,
        ..Framebuffer::new(size, size, [0.0; 4], false)
    };
    std::fs::create_dir_all(&out_dir)?;
    let linear: Vec<[u8; 4]> = exact
        .rgba
        .iter()
        .map(|p| quantise4(p.map(|c| c as f32)))
        .collect();
    picture(linear).write_png(&out_dir.join("fig7-reference.png"))?;
    picture(error_map(&exact, got, 0.05)?).write_png(&out_dir.join("fig7-error.png"))?;
    println!(
        "fig7 {size}x{size}: {} measured pixels, RMSE {:.4} (r {:.4} g {:.4} b {:.4}), max {:.4}, PSNR {:.1} dB",
        m.pixels, m.rmse_all, m.rmse[0], m.rmse[1], m.rmse[2], m.max_all, m.psnr
    );
    Ok(())
}
