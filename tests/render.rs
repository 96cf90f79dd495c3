//! End-to-end tests of the rendering pipeline and `texshade render`.
//!
//! Golden images live in tests/scenes/ and are compared pixel for pixel; re-bless them
//! with `BLESS=1 cargo test --test render`.

use std::path::{Path, PathBuf};
use std::process::Command;

use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn render_png(scene: &Scene, size: (u32, u32)) -> Vec<u8> {
    let opts = RenderOptions {
        size: Some(size),
        ..RenderOptions::default()
    };
    let out = render(scene, &opts).expect("renders");
    assert!(out.stats.fragments > 0);
    out.framebuffer.encode_png().expect("encodes")
}

/// Compare the decoded pixels with the golden PNG `tests/scenes/NAME` (or write it under
/// BLESS=1): the encoder's bytes may change while the image does not.
fn golden(name: &str, png: &[u8]) {
    let path = root().join("tests/scenes").join(name);
    let same = |want: &[u8], got: &[u8]| {
        let decode = |b: &[u8]| image::load_from_memory(b).map(|i| i.into_rgba8());
        let want = decode(want).map_err(|e| format!("the golden does not decode: {e}"))?;
        let got = decode(got).map_err(|e| format!("the output does not decode: {e}"))?;
        if got.dimensions() != want.dimensions() {
            return Err(format!(
                "{:?} pixels expected, {:?} got",
                want.dimensions(),
                got.dimensions()
            ));
        }
        let diff = got
            .pixels()
            .zip(want.pixels())
            .filter(|(a, b)| a != b)
            .count();
        match diff {
            0 => Ok(()),
            n => Err(format!("{n} pixels differ")),
        }
    };
    if let Err(m) = texshade_golden::check_with(&path, png, same) {
        panic!("{m}");
    }
}

#[test]
fn default_scene_matches_golden() {
    let scene = Scene::default_scene().unwrap();
    golden("default-64.png", &render_png(&scene, (64, 64)));
}

#[test]
fn peer_scene_matches_golden() {
    let scene = Scene::load(&root().join("examples/scenes/peer-fig2.toml")).unwrap();
    golden("peer-fig2-64.png", &render_png(&scene, (64, 64)));
}

#[test]
fn output_does_not_depend_on_the_thread_count() {
    let scene = Scene::default_scene().unwrap();
    let with = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| render_png(&scene, (64, 48)))
    };
    assert_eq!(with(1), with(2));
}

fn bad_scene(text: &str) -> String {
    let dir = root().join("examples/scenes");
    match Scene::parse(text, &dir, "bad.toml") {
        Ok(_) => panic!("accepted a bad scene"),
        Err(e) => e.to_string(),
    }
}

const CAMERA: &str = "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n";
const MATERIAL: &str = "[materials.m]\nsource = \"shader s\\n  color\\nend\\n\"\n";

#[test]
fn bad_scenes_give_clear_errors() {
    let e = bad_scene(&format!("{CAMERA}[textures.t]\nfile = \"no-such.png\"\n"));
    assert!(
        e.contains("textures.t.file") && e.contains("no-such.png"),
        "{e}"
    );

    let e = bad_scene(&format!("{CAMERA}colour = 3\n"));
    assert!(e.contains("unknown field") && e.contains("colour"), "{e}");

    let e = bad_scene(&format!(
        "{CAMERA}{MATERIAL}[[objects]]\nmesh = \"triangles\"\nmaterial = \"m\"\n\
         positions = [[0.0, 0.0, 0.0], [nan, 0.0, 0.0], [0.0, 1.0, 0.0]]\ntriangles = [[0, 1, 2]]\n"
    ));
    assert!(
        e.contains("objects[0]") && e.contains("positions[1]"),
        "{e}"
    );

    let e = bad_scene(&format!(
        "{CAMERA}[textures.t]\nprocedural = \"checker\"\nsize = [100000, 100000]\n"
    ));
    assert!(e.contains("textures.t") && e.contains("too large"), "{e}");

    let e = bad_scene(&format!(
        "{CAMERA}[materials.m]\nsource = \"shader s\\n  texture a 0\\nend\\n\"\n"
    ));
    assert!(
        e.contains("materials.m.textures") && e.contains("`a`"),
        "{e}"
    );

    let e = bad_scene(&format!(
        "{CAMERA}[materials.m]\nsource = \"shader s\\n  lighting 0\\nend\\n\"\n"
    ));
    assert!(e.contains("lighting 0"), "{e}");

    let e = bad_scene(&format!(
        "{CAMERA}[materials.m]\nsource = \"shader s\\n  bogus\\nend\\n\"\n"
    ));
    assert!(e.contains("materials.m"), "{e}");
}

/// A PNG whose header claims 100000 x 100000 pixels (and holds no data).
fn huge_png() -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &b in bytes {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let chunk = |kind: &[u8], data: &[u8]| {
        let mut out = (data.len() as u32).to_be_bytes().to_vec();
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32(&body).to_be_bytes());
        out
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&100_000u32.to_be_bytes());
    ihdr.extend_from_slice(&100_000u32.to_be_bytes());
    ihdr.extend_from_slice(&[8, 6, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(chunk(b"IHDR", &ihdr));
    png.extend(chunk(b"IEND", &[]));
    png
}

fn cli(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_texshade"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn cli_failures_leave_no_output_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("huge.png"), huge_png()).unwrap();
    let scene = format!(
        "{CAMERA}[textures.t]\nfile = \"huge.png\"\n{MATERIAL}[[objects]]\nmesh = \"quad\"\nmaterial = \"m\"\n"
    );
    std::fs::write(dir.path().join("huge.toml"), scene).unwrap();
    let out = cli(
        &["render", "huge.toml", "-o", "out.png", "--size", "16x16"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("textures.t.file"), "{err}");
    assert!(!dir.path().join("out.png").exists());

    let out = cli(&["render", "-o", "out.png", "--size", "16by16"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(!dir.path().join("out.png").exists());

    let out = cli(&["render", "missing.toml", "-o", "out.png"], dir.path());
    assert_eq!(out.status.code(), Some(1));
    assert!(!dir.path().join("out.png").exists());
    // Nothing else was left behind either (no temporary files).
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 2);
}

#[test]
fn cli_renders_the_default_scene() {
    let dir = tempfile::tempdir().unwrap();
    let out = cli(&["render", "-o", "d.png", "--size", "32x24"], dir.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("32x24") && err.contains("fragments") && err.contains("Mfragments/s"),
        "{err}"
    );
    let img = image::open(dir.path().join("d.png")).unwrap();
    assert_eq!((img.width(), img.height()), (32, 24));
}

/// Render `scene` at `size` with `engine`, keeping the f32 colours.
fn render_engine(
    scene: &Scene,
    size: (u32, u32),
    engine: EngineKind,
) -> texshade_pipeline::framebuffer::Framebuffer {
    let opts = RenderOptions {
        size: Some(size),
        keep_f32: true,
        engine,
    };
    render(scene, &opts).expect("renders").framebuffer
}

/// The scenes every engine must agree on: the default scene (vertex texgen, trilinear),
/// the peer workload (four bilinear lookups), and a dependent lookup (`texgen`).
fn engine_scenes() -> Vec<(&'static str, Scene)> {
    let ex = |f: &str| Scene::load(&root().join("examples/scenes").join(f)).unwrap();
    vec![
        ("default", Scene::default_scene().unwrap()),
        ("peer-fig2", ex("peer-fig2.toml")),
        ("bump-env", ex("bump-env.toml")),
    ]
}

#[test]
fn vm_engine_is_bit_exact_with_the_naive_engine() {
    for (name, scene) in engine_scenes() {
        let naive = render_engine(&scene, (64, 64), EngineKind::Naive);
        let vm = render_engine(&scene, (64, 64), EngineKind::Vm);
        assert_eq!(naive.rgba8, vm.rgba8, "{name}: RGBA8 differs");
        let (a, b) = (naive.rgba32f.unwrap(), vm.rgba32f.unwrap());
        let bits =
            |v: &[[f32; 4]]| -> Vec<[u32; 4]> { v.iter().map(|p| p.map(f32::to_bits)).collect() };
        assert_eq!(bits(&a), bits(&b), "{name}: f32 framebuffer differs");
        // Not a trivially blank picture.
        let lit = vm.rgba8.iter().filter(|p| p[..3] != [0, 0, 0]).count();
        assert!(lit > 64 * 64 / 8, "{name}: only {lit} lit pixels");
    }
}

#[test]
fn lowp_engine_stays_within_its_bound() {
    use texshade_pipeline::batched::LowpEngine;
    for (name, scene) in engine_scenes() {
        // The bound of every material (the dependent lookup is refused: no bound).
        let bounds: Result<Vec<f32>, _> = scene
            .materials
            .iter()
            .map(|m| LowpEngine::new(m.binding.clone()).map(|e| e.bound().max_abs_error))
            .collect();
        let bounds = match bounds {
            Ok(b) => b,
            Err(e) => {
                // bump-env's dependent lookup has no bound; the default scene's shadow
                // tests compare depths, which the fixed-point VM does not hold.
                match name {
                    "bump-env" => assert!(e.to_string().contains("computed coordinates"), "{e}"),
                    "default" => assert!(e.to_string().contains("depth value"), "{e}"),
                    _ => panic!("{name}: {e}"),
                }
                let opts = RenderOptions {
                    size: Some((8, 8)),
                    keep_f32: false,
                    engine: EngineKind::Lowp,
                };
                assert!(render(&scene, &opts).is_err());
                continue;
            }
        };
        let bound = bounds.iter().copied().fold(0.0f32, f32::max);
        assert!(bound < 0.02, "{name}: bound {bound}");
        let hi = render_engine(&scene, (64, 64), EngineKind::Vm);
        let lo = render_engine(&scene, (64, 64), EngineKind::Lowp);
        let worst = hi
            .rgba32f
            .unwrap()
            .iter()
            .zip(lo.rgba32f.unwrap().iter())
            .flat_map(|(a, b)| (0..4).map(move |k| (a[k] - b[k]).abs()))
            .fold(0.0f32, f32::max);
        assert!(
            worst <= bound,
            "{name}: lowp differs by {worst} > bound {bound}"
        );
    }
}

#[test]
fn rendering_into_a_kept_framebuffer_gives_the_fresh_images() {
    // One framebuffer through different scenes, sizes, engines and f32 settings, as
    // `texshade bench` keeps it from frame to frame: each image is the fresh render's.
    use texshade_pipeline::framebuffer::Framebuffer;
    use texshade_pipeline::{engines, render_into};
    let scenes = engine_scenes();
    let runs = [
        (1, (64, 64), EngineKind::Vm, true),
        (0, (48, 80), EngineKind::Vm, false),
        (2, (33, 17), EngineKind::Naive, true),
        (1, (64, 64), EngineKind::Lowp, false),
        (1, (96, 96), EngineKind::multipass_float(), true),
        (1, (40, 40), EngineKind::Vm, true),
    ];
    let mut kept = Framebuffer::default();
    for (k, size, engine, keep_f32) in runs {
        let (name, scene) = &scenes[k];
        let opts = RenderOptions {
            size: Some(size),
            keep_f32,
            engine,
        };
        let fresh = render(scene, &opts).expect("renders");
        let e = engines(scene, engine).expect("engines");
        let drawn = render_into(scene, &e, &opts, &|_| {}, &mut kept).expect("renders");
        assert_eq!(drawn.stats, fresh.stats, "{name}");
        assert!(kept == fresh.framebuffer, "{name} at {size:?}, {engine:?}");
    }
}
