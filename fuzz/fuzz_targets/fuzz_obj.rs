//! Arbitrary bytes as an OBJ file through `obj::parse`. Must hold: no panic; what loads
//! validates, its normals and tangents are finite, every tangent is unit and
//! perpendicular to its (normalised) normal; and the mesh renders at 16 x 16 in a tiny
//! scene whose shader reads the tangent frame (t, b, n against the light), on the naive
//! engine and the highp VM with the same bytes and finite colours.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use texshade_pipeline::{obj, render, EngineKind, RenderOptions, Scene};

const FRAME_SCENE: &str = r#"
[camera]
eye = [0.0, 0.5, 3.0]
target = [0.0, 0.0, 0.0]
[[lights]]
position = [2.0, 2.0, 2.0]
color = [1.0, 1.0, 1.0, 1.0]
[textures.env]
procedural = "gradient"
size = [8, 8]
[materials.frame]
source = "shader frame\n  texture env 0\n  lighting 0\n  modulate\nend\n"
textures = { env = "env" }
[[materials.frame.coords]]
texgen = ["t.wi0", "b.wi0", "n.wi0", "1"]
[[objects]]
mesh = "quad"
material = "frame"
"#;

fuzz_target!(|data: &[u8]| {
    let Ok(mesh) = obj::parse(data) else {
        return;
    };
    mesh.validate().expect("a parsed mesh validates");
    for (n, t) in mesh.normals.iter().zip(&mesh.tangents) {
        assert!(n.is_finite() && t.is_finite());
        assert!((t.length() - 1.0).abs() < 1e-3, "tangent {t} not unit");
        // The normal as the tangent frame normalises it (tangent_space's cut-off).
        let l2 = n.length_squared();
        if l2.is_finite() && l2 > 1e-20 {
            let n = *n / l2.sqrt();
            assert!(
                n.dot(*t).abs() < 1e-3,
                "tangent {t} not perpendicular to {n}"
            );
        }
    }
    let mut scene = Scene::parse(FRAME_SCENE, Path::new("."), "frame.toml").expect("loads");
    scene.objects[0].mesh = mesh;
    let image = |engine| {
        let opts = RenderOptions {
            size: Some((16, 16)),
            keep_f32: true,
            engine,
        };
        render(&scene, &opts).expect("the frame scene renders")
    };
    let (naive, vm) = (image(EngineKind::Naive), image(EngineKind::Vm));
    let f32s = naive.framebuffer.rgba32f.as_ref().expect("kept");
    assert!(f32s.iter().flatten().all(|c| c.is_finite()), "a NaN pixel");
    assert_eq!(naive.framebuffer.rgba8, vm.framebuffer.rgba8, "vm != naive");
});
