//! The `unorm8` sampler precision end to end: the scene field and its errors, `--sampler`
//! on render and bench, naive = vm bit for bit at either precision, and what it changes in
//! a render.

use std::path::{Path, PathBuf};
use std::process::Command;

use texshade_pipeline::texture::Precision;
use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn example(name: &str) -> Scene {
    Scene::load(&root().join("examples/scenes").join(name)).unwrap()
}

fn frame(scene: &Scene, engine: EngineKind, size: (u32, u32)) -> Vec<[f32; 4]> {
    let opts = RenderOptions {
        size: Some(size),
        keep_f32: true,
        engine,
    };
    render(scene, &opts).unwrap().framebuffer.rgba32f.unwrap()
}

fn bits(v: &[[f32; 4]]) -> Vec<[u32; 4]> {
    v.iter().map(|p| p.map(f32::to_bits)).collect()
}

/// The naive engine reads the same unorm8 lookups as the batched VM (one scalar lookup per
/// fragment against the vector kernels), so the oracle test holds at both precisions.
#[test]
fn naive_and_vm_agree_bit_for_bit_under_unorm8() {
    for name in ["peer-fig2.toml", "brdf-trio.toml"] {
        let mut scene = example(name);
        let exact = frame(&scene, EngineKind::Vm, (48, 40));
        scene.set_sampler(Precision::Unorm8);
        let naive = frame(&scene, EngineKind::Naive, (48, 40));
        let vm = frame(&scene, EngineKind::Vm, (48, 40));
        assert_eq!(bits(&naive), bits(&vm), "{name}");
        // The precision changes the picture, a little.
        let diffs: Vec<f32> = exact
            .iter()
            .zip(&vm)
            .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs()))
            .collect();
        let mean = diffs.iter().sum::<f32>() / diffs.len() as f32;
        assert!(
            diffs.iter().any(|&d| d > 0.0),
            "{name}: unorm8 changed nothing"
        );
        assert!(mean < 2.0 / 255.0, "{name}: mean difference {mean}");
    }
}

const SCENE: &str = "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n";

#[test]
fn the_scene_field_names_the_precision() {
    let dir = root().join("examples/scenes");
    let s = Scene::parse(SCENE, &dir, "s.toml").unwrap();
    assert_eq!(s.sampler, Precision::Exact);
    let s = Scene::parse(&format!("sampler = \"unorm8\"\n{SCENE}"), &dir, "s.toml").unwrap();
    assert_eq!(s.sampler, Precision::Unorm8);
    let e = Scene::parse(
        &format!("size = [8, 8]\nsampler = \"fast\"\n{SCENE}"),
        &dir,
        "s.toml",
    )
    .unwrap_err();
    let text = e.render();
    assert!(
        text.contains("sampler") && text.contains("`fast`") && text.contains("exact, unorm8"),
        "{text}"
    );
    assert!(
        text.contains("s.toml:2:"),
        "points at the field's line: {text}"
    );
    let e = Scene::parse(&format!("sampler = 8\n{SCENE}"), &dir, "s.toml").unwrap_err();
    assert!(e.to_string().contains("sampler"), "{e}");
}

fn cli(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_texshade"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn sampler_option_on_render_and_bench() {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("examples/scenes/peer-fig2.toml");
    let scene = scene.to_str().unwrap();
    let png = |p: &str| dir.path().join(p).display().to_string();
    let o = cli(
        &[
            "render",
            scene,
            "--size",
            "24x24",
            "-o",
            &png("u.png"),
            "--sampler",
            "unorm8",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = cli(
        &[
            "render",
            scene,
            "--size",
            "24x24",
            "-o",
            &png("e.png"),
            "--sampler",
            "exact",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_ne!(
        std::fs::read(png("u.png")).unwrap(),
        std::fs::read(png("e.png")).unwrap()
    );
    let o = cli(
        &["render", scene, "-o", &png("x.png"), "--sampler", "unorm9"],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("exact, unorm8"));
    assert!(!dir.path().join("x.png").exists());
    let o = cli(
        &[
            "bench",
            scene,
            "--size",
            "16x16",
            "--frames",
            "1",
            "--engine",
            "lowp",
            "--sampler",
            "unorm8",
            "--json",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["sampler"], "unorm8");
    assert_eq!(j["engine"], "lowp");
}
