//! Shadow maps end to end (docs/shadows.md states each outcome): lit and shadowed points,
//! naive = vm on the example scene, acne against the bias, peter-panning against the
//! bias, the map's edges, and degenerate lights.
//!
//! The probe shader shows the comparison alone: white where lit (`depth <= stored`),
//! black in shadow. The probe camera looks straight down (orthographic, 4 x 4 world units)
//! at a floor of [-2, 2]^2 in y = 0, so pixel (px, py) of a W x H image is the floor point
//! x = 4 (px + 0.5) / W - 2, z = 2 - 4 (py + 0.5) / H.

use std::path::{Path, PathBuf};

use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

const PROBE: &str = r#"
depth_texture shadow0
shader lit
  depth 0
  texture shadow0 0
  le
end
"#;

/// The probe scene: floor (casting or not), optional wall, optional cube, one light.
struct Probe {
    light: String,
    shadow: String,
    floor_casts: bool,
    /// A zero-thickness wall in z = 0, x in [-1, 1], y in [0, 1]: contact with the floor.
    wall: bool,
    /// A quad hovering at y = 1 over x, z in [-0.5, 0.5].
    plate: bool,
}

impl Probe {
    fn toml(&self) -> String {
        let mut s = format!(
            r#"
size = [128, 128]
[camera]
kind = "orthographic"
eye = [0.0, 5.0, 0.0]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
height = 4.0
[[lights]]
{}
color = [1.0, 1.0, 1.0, 1.0]
shadow = {{ {} }}
[materials.probe]
source = '''{PROBE}'''
textures = {{ shadow0 = "light:0" }}
[[materials.probe.coords]]
shadow = 0
[[objects]]
mesh = "plane"
material = "probe"
scale = [2.0, 1.0, 2.0]
casts_shadow = {}
"#,
            self.light, self.shadow, self.floor_casts
        );
        if self.wall {
            s += r#"
[[objects]]
mesh = "quad"
material = "probe"
translate = [0.0, 0.5, 0.0]
scale = [1.0, 0.5, 1.0]
"#;
        }
        if self.plate {
            s += r#"
[[objects]]
mesh = "plane"
material = "probe"
translate = [0.0, 1.0, 0.0]
scale = [0.5, 1.0, 0.5]
"#;
        }
        s
    }

    fn scene(&self) -> Scene {
        Scene::parse(&self.toml(), Path::new("."), "probe.toml").expect("probe scene")
    }
}

fn lit_image(scene: &Scene) -> (u32, u32, Vec<bool>) {
    let out = render(
        scene,
        &RenderOptions {
            keep_f32: true,
            engine: EngineKind::Vm,
            ..RenderOptions::default()
        },
    )
    .expect("renders");
    let fb = &out.framebuffer;
    let f = fb.rgba32f.as_ref().unwrap();
    assert!(f.iter().flatten().all(|c| c.is_finite()));
    let lit = fb.rgba8.iter().map(|p| p[0] > 127).collect();
    (fb.width, fb.height, lit)
}

fn floor_point(px: u32, py: u32, w: u32, h: u32) -> (f32, f32) {
    (
        4.0 * (px as f32 + 0.5) / w as f32 - 2.0,
        2.0 - 4.0 * (py as f32 + 0.5) / h as f32,
    )
}

#[test]
fn a_point_under_the_caster_is_dark_and_one_beside_it_lit() {
    let scene = Probe {
        light: "kind = \"directional\"\ndirection = [0.0, 1.0, 0.0]".into(),
        shadow: "size = 256".into(),
        floor_casts: false,
        wall: false,
        plate: true,
    }
    .scene();
    let (w, h, lit) = lit_image(&scene);
    let (mut dark, mut checked) = (0, 0);
    for py in 0..h {
        for px in 0..w {
            let (x, z) = floor_point(px, py, w, h);
            let (ax, az) = (x.abs(), z.abs());
            let k = (py * w + px) as usize;
            // Straight down: the shadow is the plate's square. The plate itself (at
            // y = 1, nearer the camera) covers those pixels and is lit.
            if ax.max(az) > 0.55 {
                assert!(
                    lit[k],
                    "floor ({x}, {z}) outside the plate's shadow is dark"
                );
                checked += 1;
            }
            dark += !lit[k] as u32;
        }
    }
    assert!(checked > 10000);
    // The plate hides its own shadow from this camera: nothing visible is dark.
    assert_eq!(dark, 0);

    // Seen from a tilted light the shadow moves out from under the plate: x shifted by
    // 1 (the plate is 1 above the floor, the light at 45 degrees towards -x).
    let scene = Probe {
        light: "kind = \"directional\"\ndirection = [-1.0, 1.0, 0.0]".into(),
        shadow: "size = 256".into(),
        floor_casts: false,
        wall: false,
        plate: true,
    }
    .scene();
    let (w, h, lit) = lit_image(&scene);
    let at = |x: f32, z: f32| {
        let px = ((x + 2.0) / 4.0 * w as f32) as u32;
        let py = ((2.0 - z) / 4.0 * h as f32) as u32;
        lit[(py * w + px) as usize]
    };
    assert!(!at(1.0, 0.0), "the centre of the shadow (1, 0) is dark");
    assert!(!at(1.4, 0.4), "(1.4, 0.4) is in the shadow");
    assert!(at(1.0, 0.7), "(1, 0.7) beside the shadow is lit");
    assert!(at(1.7, 0.0), "(1.7, 0) beyond the shadow is lit");
    assert!(
        at(-1.5, -1.5),
        "the far corner, outside the light's box, is lit"
    );
}

fn count_dark(lit: &[bool], w: u32, h: u32, keep: impl Fn(f32, f32) -> bool) -> (u32, u32) {
    let (mut dark, mut all) = (0, 0);
    for py in 0..h {
        for px in 0..w {
            let (x, z) = floor_point(px, py, w, h);
            if keep(x, z) {
                all += 1;
                dark += !lit[(py * w + px) as usize] as u32;
            }
        }
    }
    (dark, all)
}

/// A casting floor under a 60-degree light (no other caster): every floor point is lit,
/// so every dark pixel is self-shadowing acne.
fn acne(shadow: &str) -> (u32, u32) {
    let scene = Probe {
        light: "kind = \"directional\"\ndirection = [1.0, 0.6, 0.3]".into(),
        shadow: shadow.into(),
        floor_casts: true,
        wall: false,
        plate: false,
    }
    .scene();
    let (w, h, lit) = lit_image(&scene);
    count_dark(&lit, w, h, |_, _| true)
}

#[test]
fn acne_without_bias_and_none_with_it() {
    let (dark, all) = acne("size = 256, bias = 0.0, slope_bias = 0.0");
    eprintln!("acne, no bias: {dark} of {all} floor pixels self-shadowed");
    // Nearest-texel quantisation puts about half the receivers behind the stored plane.
    assert!(
        dark * 5 > all,
        "no bias: {dark} of {all} floor pixels self-shadowed"
    );
    let (dark, _) = acne("size = 256, bias = 0.0, slope_bias = 1.0");
    assert_eq!(dark, 0, "slope_bias = 1 covers the half-texel error");
    let (dark, _) = acne("size = 256");
    assert_eq!(dark, 0, "the default bias leaves no acne");
}

/// The wall's shadow on the floor under a 45-degree light towards -z: the first shadowed
/// pixel along x = 0 from the contact line z = 0 outwards, as a floor distance.
fn contact_gap(bias: f32) -> (f32, f32) {
    let scene = Probe {
        light: "kind = \"directional\"\ndirection = [0.0, 1.0, -1.0]".into(),
        shadow: format!("size = 1024, bias = {bias}, slope_bias = 0.0"),
        floor_casts: false,
        wall: true,
        plate: false,
    }
    .scene();
    let sv = scene.shadows[0].expect("fitted");
    // Orthographic: window depth = (d - near) / (far - near), m22 = -2 / (far - near).
    let range = -2.0 / sv.projection.z_axis.z;
    // The floor point at distance g behind the wall is g * sqrt(2) deeper than the wall
    // point on its light ray: shadowed once g sqrt(2) > bias * range.
    let predicted = bias * range / 2f32.sqrt();
    let (w, h, lit) = lit_image(&scene);
    let px = w / 2;
    let first = (0..h / 2)
        .rev()
        .find(|&py| !lit[(py * w + px) as usize])
        .expect("a shadow behind the wall");
    let (_, z) = floor_point(px, first, w, h);
    (z, predicted)
}

#[test]
fn peter_panning_grows_linearly_with_the_bias() {
    let pixel = 4.0 / 128.0;
    let mut last = -1.0;
    for bias in [0.0005, 0.05, 0.1, 0.2] {
        let (gap, predicted) = contact_gap(bias);
        eprintln!("bias {bias}: contact gap {gap:.4}, predicted {predicted:.4}");
        // The gap is measured at pixel centres: the first dark one lies at most one
        // pixel beyond the predicted edge, never before it.
        assert!(
            gap >= predicted - 0.25 * pixel && gap <= predicted + 1.25 * pixel,
            "bias {bias}: gap {gap}, predicted {predicted}"
        );
        assert!(gap > last, "the gap grows with the bias");
        last = gap;
    }
}

#[test]
fn lights_inside_or_on_casters_give_no_nan() {
    for light in [
        // Inside the hovering plate's plane, at its centre (a degenerate frustum fit).
        "position = [0.0, 1.0, 0.0]",
        // On a caster vertex.
        "position = [0.5, 1.0, 0.5]",
        // Directly on the floor, below the plate.
        "position = [0.0, 0.0, 0.0]",
        // Far away.
        "position = [1e6, 1e6, 0.0]",
    ] {
        let scene = Probe {
            light: light.into(),
            shadow: "size = 64".into(),
            floor_casts: true,
            wall: true,
            plate: true,
        }
        .scene();
        assert!(scene.shadows[0].unwrap().to_map.is_finite(), "{light}");
        // lit_image asserts every f32 colour is finite.
        let _ = lit_image(&scene);
    }
}

fn examples() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/scenes")
}

/// The example scene with `shadowN.tsh`: N lights summed (equation 9).
fn shadows_scene(lights: u32) -> Scene {
    let path = examples().join("shadows.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text.replace("shadow4.tsh", &format!("shadow{lights}.tsh"));
    // Bindings of maps the shader does not declare are errors: keep the first N.
    let keep: Vec<String> = (0..lights)
        .map(|l| format!("shadow{l} = \"light:{l}\""))
        .collect();
    let all = (0..4)
        .map(|l| format!("shadow{l} = \"light:{l}\""))
        .collect::<Vec<_>>()
        .join(", ");
    let text = text.replace(&all, &keep.join(", "));
    Scene::parse(&text, &examples(), "shadows.toml").unwrap()
}

#[test]
fn naive_and_vm_agree_pixel_for_pixel_on_the_shadow_scene() {
    for lights in [1, 4] {
        let scene = shadows_scene(lights);
        let maps = scene
            .materials
            .iter()
            .flat_map(|m| m.shadow_maps.iter().map(|&(_, l)| l))
            .max();
        assert_eq!(maps, Some(lights - 1));
        let img = |engine| {
            render(
                &scene,
                &RenderOptions {
                    size: Some((96, 72)),
                    keep_f32: true,
                    engine,
                },
            )
            .unwrap()
            .framebuffer
        };
        let (a, b) = (img(EngineKind::Naive), img(EngineKind::Vm));
        assert_eq!(a.rgba8, b.rgba8, "{lights} lights");
        let bits =
            |f: &[[f32; 4]]| -> Vec<u32> { f.iter().flatten().map(|x| x.to_bits()).collect() };
        assert_eq!(
            bits(a.rgba32f.as_ref().unwrap()),
            bits(b.rgba32f.as_ref().unwrap())
        );
    }
}

#[test]
fn only_sampled_lights_get_a_depth_pass() {
    let scene = shadows_scene(2);
    for m in &scene.materials {
        for &(tex, l) in &m.shadow_maps {
            assert!(l < 2);
            assert_eq!(m.binding.textures[tex].width(), 1024);
        }
    }
    // All four views are fitted (their coordinates are defined), two maps rendered.
    assert_eq!(scene.shadows.iter().flatten().count(), 4);
}

#[test]
fn bad_shadow_fields_are_reported() {
    let base = Probe {
        light: "kind = \"directional\"\ndirection = [0.0, 1.0, 0.0]".into(),
        shadow: "size = 64".into(),
        floor_casts: false,
        wall: false,
        plate: false,
    }
    .toml();
    let bad = |from: &str, to: &str| -> String {
        assert!(base.contains(from), "{from}");
        match Scene::parse(&base.replace(from, to), Path::new("."), "bad.toml") {
            Ok(_) => panic!("accepted {to}"),
            Err(e) => e.to_string(),
        }
    };
    assert!(bad("size = 64", "size = 0").contains("lights[0].shadow.size"));
    assert!(bad("size = 64", "size = 64, pcf = 2").contains("pcf"));
    assert!(bad("size = 64", "bias = nan").contains("lights[0].shadow.bias"));
    assert!(bad("\"light:0\"", "\"light:1\"").contains("light:1"));
    assert!(bad("shadow = 0", "shadow = 3").contains("coords[0].shadow"));
    assert!(bad("shadow = 0", "uv = true\noffset = [1.0, 0.0]").contains("offset"));
    assert!(bad(
        "kind = \"directional\"\ndirection = [0.0, 1.0, 0.0]",
        "kind = \"constant\""
    )
    .contains("constant light"));
}

/// Percentage-closer filtering in the shader (examples/scenes/shadows-pcf.toml's four
/// lookups at +-0.5 texel, averaged) on the probe: every value is a multiple of 1/4, and
/// the plate's shadow edge has the fractional ones.
#[test]
fn pcf_in_the_shader_gives_quarter_steps_at_the_edges() {
    let probe = Probe {
        light: "kind = \"directional\"\ndirection = [-1.0, 1.0, 0.3]".into(),
        shadow: "size = 64".into(),
        floor_casts: false,
        wall: false,
        plate: true,
    };
    let pcf = r#"
depth_texture shadow0
shader pcf4
  depth 0
  texture shadow0 0
  le
  depth 0
  texture shadow0 1
  le
  shift -1
  add
  shift 0
  depth 0
  texture shadow0 2
  le
  depth 0
  texture shadow0 3
  le
  shift -1
  add
  add
end
"#;
    let mut text = probe.toml().replace(PROBE, pcf);
    let one = "[[materials.probe.coords]]\nshadow = 0\n";
    let four: String = [[-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5], [0.5, 0.5]]
        .iter()
        .map(|[x, y]| format!("[[materials.probe.coords]]\nshadow = 0\noffset = [{x}, {y}]\n"))
        .collect();
    assert!(text.contains(one));
    text = text.replace(one, &four);
    let scene = Scene::parse(&text, Path::new("."), "pcf.toml").unwrap();
    let out = render(
        &scene,
        &RenderOptions {
            keep_f32: true,
            engine: EngineKind::Vm,
            ..RenderOptions::default()
        },
    )
    .unwrap();
    let f = out.framebuffer.rgba32f.unwrap();
    let mut seen = [0u32; 5];
    for c in &f {
        let k = (c[0] * 4.0).round();
        assert_eq!(c[0] * 4.0, k, "{c:?} is not a multiple of 1/4");
        seen[k as usize] += 1;
    }
    eprintln!("pcf: pixels at 0, 1/4, 1/2, 3/4, 1 lit: {seen:?}");
    assert!(seen[0] > 0 && seen[4] > 0);
    assert!(
        seen[1] + seen[2] + seen[3] > 0,
        "no partial values: {seen:?}"
    );
}
