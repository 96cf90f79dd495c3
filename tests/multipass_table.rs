//! The issue 7 comparison table: multipass (8-bit and float buffers) against single-pass
//! shading, as markdown for `docs/multipass.md`. Ignored (it renders every scene at
//! 256 x 256 several times); run in release:
//!
//! ```text
//! cargo test --release --test multipass_table -- --ignored --nocapture
//! ```
//!
//! Time is the median of `FRAMES` whole frames after one warm-up (engines built outside
//! the timing, as `texshade bench SCENE.toml` does); it is printed, never asserted.

use std::path::Path;
use std::time::Instant;

use texshade_compiler::machine::Machine;
use texshade_pipeline::brdf::material::{Override, TextureFormat};
use texshade_pipeline::reference::{self, ReferenceOptions};
use texshade_pipeline::{engines, render_with, EngineKind, RenderOptions, Rendered, Scene};

#[path = "../pipeline/tests/ward_sphere/mod.rs"]
mod ward_sphere;
use ward_sphere::WardSphere;

const SIZE: (u32, u32) = (256, 256);
const FRAMES: usize = 5;

fn brdf(n: usize) -> Scene {
    let o = Override {
        terms: Some(n),
        resolution: Some(16),
        format: Some(TextureFormat::EightBit),
        ..Override::default()
    };
    WardSphere {
        resolution: 16,
        impute: None,
        ..WardSphere::new(256, 48)
    }
    .scene(&o, "brdf")
}

struct Row {
    passes: String,
    geometry: String,
    bytes: String,
    ms: String,
    err_naive: String,
    err_ref: String,
}

fn render_timed(scene: &Scene, engine: EngineKind) -> Result<(Rendered, f64), String> {
    let e = engines(scene, engine).map_err(|e| e.to_string())?;
    let opts = RenderOptions {
        size: Some(SIZE),
        keep_f32: true,
        engine,
    };
    let mut times = Vec::new();
    let mut last = None;
    for i in 0..=FRAMES {
        let t0 = Instant::now();
        let out = render_with(scene, &e, &opts).map_err(|e| e.to_string())?;
        if i > 0 {
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        last = Some(out);
    }
    times.sort_by(f64::total_cmp);
    Ok((last.ok_or("no frame")?, times[times.len() / 2]))
}

fn colours(r: &Rendered) -> &[[f32; 4]] {
    r.framebuffer.rgba32f.as_deref().unwrap_or(&[])
}

/// Max and mean of |a - b| over the RGB of every pixel, in 1/255 steps.
fn against(a: &Rendered, b: &Rendered) -> String {
    let (mut max, mut sum, mut n) = (0f64, 0f64, 0usize);
    for (x, y) in colours(a).iter().zip(colours(b)) {
        for k in 0..3 {
            let d = f64::from((x[k] - y[k]).abs());
            max = max.max(d);
            sum += d;
            n += 1;
        }
    }
    if max == 0.0 {
        "0 (bit-exact)".into()
    } else {
        format!("{:.2} / {:.3}", max * 255.0, sum / n.max(1) as f64 * 255.0)
    }
}

fn row(
    scene: &Scene,
    engine: EngineKind,
    naive: &Rendered,
    exact: Option<&reference::ReferenceImage>,
) -> Row {
    let (out, ms) = match render_timed(scene, engine) {
        Ok(r) => r,
        Err(e) => {
            let why = e.split(": ").last().unwrap_or(&e).to_string();
            return Row {
                passes: format!("no plan ({why})"),
                geometry: "-".into(),
                bytes: "-".into(),
                ms: "-".into(),
                err_naive: "-".into(),
                err_ref: "-".into(),
            };
        }
    };
    let (passes, bytes) = match engine {
        EngineKind::Multipass(_) => {
            let e = engines(scene, engine).unwrap();
            let st = e.plans().unwrap()[0].plan.stats();
            (st.passes.to_string(), st.buffer_bytes_per_pixel.to_string())
        }
        _ => {
            let program = &scene.materials[0].binding.program;
            let p = texshade_compiler::compile(program, &Machine::default())
                .map(|c| c.schedules.iter().map(|s| s.passes).sum::<u32>())
                .map_or("-".into(), |p| p.to_string());
            (p, "0".into())
        }
    };
    let err_ref = exact.map_or("-".into(), |r| {
        reference::compare(r, colours(&out)).map_or("-".into(), |m| {
            format!("{:.4} / {:.3}", m.rmse_all, m.max_all)
        })
    });
    Row {
        passes,
        geometry: out.geometry_passes.to_string(),
        bytes,
        ms: format!("{ms:.1}"),
        err_naive: against(naive, &out),
        err_ref,
    }
}

fn table_for(name: &str, scene: &Scene, exact: bool) {
    let (naive, _) = render_timed(scene, EngineKind::Naive).unwrap();
    let reference = exact.then(|| {
        reference::render(scene, &ReferenceOptions::for_scene(scene, Some(SIZE))).unwrap()
    });
    for (label, engine) in [
        ("multipass 8-bit", EngineKind::multipass_1999()),
        ("multipass float", EngineKind::multipass_float()),
        ("single-pass VM", EngineKind::Vm),
    ] {
        let r = row(scene, engine, &naive, reference.as_ref());
        println!(
            "| {name} | {label} | {} | {} | {} | {} | {} | {} |",
            r.passes, r.geometry, r.bytes, r.ms, r.err_naive, r.err_ref
        );
    }
}

#[test]
#[ignore]
fn multipass_comparison_table() {
    println!(
        "| shader | engine | passes | geometry passes | buffer bytes/pixel | ms/frame | \
         error vs naive (max / mean, 1/255) | error vs exact (RMSE / max) |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    let fig2 = Scene::load(Path::new("examples/scenes/peer-fig2.toml")).unwrap();
    table_for("Figure 2", &fig2, false);
    for n in 1..=5 {
        table_for(&format!("BRDF, {n} term(s)"), &brdf(n), true);
    }
    // The four-light shadowed shader (eq. 9) in its scene: four 1024^2 shadow maps.
    let shadows = Scene::load(Path::new("examples/scenes/shadows.toml")).unwrap();
    table_for("shadow4 (shadows.toml)", &shadows, false);
    // Where the 8-bit BRDF error comes from: the 3-term plan.
    let s3 = brdf(3);
    let program = &s3.materials[0].binding.program;
    let e = engines(&s3, EngineKind::multipass_1999()).unwrap();
    let plan = &e.plans().unwrap()[0].plan;
    println!(
        "\n```text\n{}```\n",
        plan.text(&program.textures, &program.params)
    );
}
