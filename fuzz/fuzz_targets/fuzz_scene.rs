//! Arbitrary text as a scene file through `Scene::parse`, with the example scenes'
//! directory for relative paths (so seeds load their real shaders, textures and meshes,
//! and mutated names miss them). Must hold: no panic; an error is a non-empty message;
//! a scene that loads has its sizes in range and valid meshes, and renders at 8 x 8 on
//! the naive engine and the highp VM with the same bytes and finite colours.
//!
//! Skipped, not fed (the loader would accept them, but at a cost that starves the
//! fuzzer): integers from 257 to 2^20 (texture and shadow-map sizes, segments), brdf
//! `resolution` above 8, `impute` above 2 and environment `size` above 32 (far above
//! what a test needs; larger values are fed, since every limit is below them and they
//! must be refused cheaply; the top-level framebuffer `size` is free, the render being
//! 8 x 8 whatever it says); and
//! paths that are absolute, leave the repository or enter a `target` directory (the
//! fuzzer has no business reading the machine's files; that an endless file such as
//! /dev/zero is refused by its byte limit is pipeline/tests/endless_files.rs).
#![no_main]

use std::path::{Component, Path, PathBuf};

use libfuzzer_sys::fuzz_target;
use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenes")
}

/// A path the fuzzer may open: relative, at most two levels up (the repository root seen
/// from examples/scenes), never into a build directory.
fn contained(path: &str) -> bool {
    let mut depth = 0i32;
    for c in Path::new(path).components() {
        match c {
            Component::Normal(n) if n == "target" => return false,
            Component::Normal(_) => depth += 1,
            Component::ParentDir => depth -= 1,
            Component::CurDir => {}
            Component::RootDir | Component::Prefix(_) => return false,
        }
        if depth < -2 {
            return false;
        }
    }
    true
}

/// The largest value of `key` (in table `parent`) worth feeding, below 2^20: a brdf fit
/// is an SVD of an R^2 x R^2 matrix per imputation round (R = 16, 4 rounds: 0.1 s in
/// release), an environment map integrates a Phong lobe per texel of 6 faces.
fn cheap_up_to(parent: &str, key: &str) -> i64 {
    match (parent, key) {
        (_, "resolution") => 8,
        (_, "impute") => 2,
        ("environment", "size") => 32,
        _ => 256,
    }
}

fn affordable(parent: &str, key: &str, v: &toml::Value) -> bool {
    match v {
        toml::Value::Integer(i) => !(cheap_up_to(parent, key) + 1..(1 << 20)).contains(i),
        toml::Value::String(s) => !matches!(key, "shader" | "file") || contained(s),
        toml::Value::Array(a) => a.iter().all(|x| affordable(parent, key, x)),
        toml::Value::Table(t) => t.iter().all(|(k, x)| affordable(key, k, x)),
        _ => true,
    }
}

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(doc) = toml::from_str::<toml::Table>(&text) {
        if !doc.iter().all(|(k, v)| k == "size" || affordable("", k, v)) {
            return;
        }
    }
    let scene = match Scene::parse(&text, &scenes_dir(), "fuzz.toml") {
        Ok(scene) => scene,
        Err(e) => {
            assert!(e.to_string().len() > "fuzz.toml: ".len(), "empty error");
            // Locating and showing the error against arbitrary text must not panic.
            assert!(e.render().starts_with("error: "));
            return;
        }
    };
    assert!((1..=16384).contains(&scene.width) && (1..=16384).contains(&scene.height));
    for o in &scene.objects {
        assert!(o.material < scene.materials.len());
        o.mesh.validate().expect("a loaded mesh validates");
    }
    let image = |engine| {
        let opts = RenderOptions {
            size: Some((8, 8)),
            keep_f32: true,
            engine,
        };
        render(&scene, &opts)
    };
    let Ok(naive) = image(EngineKind::Naive) else {
        return;
    };
    let f32s = naive.framebuffer.rgba32f.as_ref().expect("kept");
    assert!(f32s.iter().flatten().all(|c| c.is_finite()), "a NaN pixel");
    if let Ok(vm) = image(EngineKind::Vm) {
        assert_eq!(naive.framebuffer.rgba8, vm.framebuffer.rgba8, "vm != naive");
    }
});
