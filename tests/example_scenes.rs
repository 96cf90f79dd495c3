//! Every scene in examples/scenes loads and renders (at a small size, so the suite stays
//! fast), with every pixel finite and the naive and VM images identical pixel for pixel.
//! A scene added there is covered without touching this file.
//!
//! Scenes in [`SLOW`] load too slowly in a debug build for the default suite (their BRDF
//! fits: fig6 fits five BRDFs at R = 16, about 2 minutes unoptimised, under a second in
//! release); the ignored test covers them:
//! `cargo test --release --test example_scenes -- --ignored`.

use std::path::{Path, PathBuf};

use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

const SLOW: &[&str] = &["fig6.toml"];

fn scenes(slow: bool) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("examples/scenes")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            SLOW.contains(&name) == slow
        })
        .collect();
    paths.sort();
    paths
}

fn check(path: &Path) {
    let scene = Scene::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let image = |engine| {
        let out = render(
            &scene,
            &RenderOptions {
                size: Some((24, 16)),
                keep_f32: true,
                engine,
            },
        )
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        out.framebuffer
    };
    let (naive, vm) = (image(EngineKind::Naive), image(EngineKind::Vm));
    let f = vm.rgba32f.as_ref().expect("kept f32");
    assert!(
        f.iter().flatten().all(|c| c.is_finite()),
        "{}: a non-finite pixel",
        path.display()
    );
    assert_eq!(naive.rgba8, vm.rgba8, "{}", path.display());
    assert_eq!(naive.rgba32f, vm.rgba32f, "{}", path.display());
}

#[test]
fn every_example_scene_renders_finite_and_naive_equals_vm() {
    let paths = scenes(false);
    assert!(paths.len() >= 8, "{paths:?}");
    for path in &paths {
        check(path);
    }
}

#[test]
#[ignore = "BRDF fits too slow unoptimised; run with --release"]
fn the_slow_example_scenes_render_finite_and_naive_equals_vm() {
    let paths = scenes(true);
    assert_eq!(paths.len(), SLOW.len(), "{paths:?}");
    for path in &paths {
        check(path);
    }
}
