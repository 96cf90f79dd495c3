//! `texshade compile --target multipass` and `texshade render --engine multipass` from
//! outside: the plan text, the rendered image, and errors as exit statuses.

mod binary;
use binary::{texshade, Scratch};

#[test]
fn compile_prints_the_pass_plan() {
    let o = texshade(&["compile", "tests/shaders/fig2.tsh", "--target", "multipass"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("pass 5 (geometry)"), "{text}");
    assert!(text.contains("(screen quad)"), "{text}");
    assert!(
        text.contains("totals: 5 passes, 4 geometry passes"),
        "{text}"
    );
    // A shader combiners cannot run: exit 1 with the reason.
    let o = texshade(&[
        "compile",
        "tests/shaders/shadow4.tsh",
        "--target",
        "multipass",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("depth comparison"));
}

#[test]
fn render_with_the_multipass_engines() {
    let tmp = Scratch::new();
    let scene = "examples/scenes/peer-fig2.toml";
    let mut pngs = Vec::new();
    for engine in ["vm", "multipass-float", "multipass"] {
        let out = tmp.file(&format!("{engine}.png"));
        let o = texshade(&[
            "render",
            scene,
            "--size",
            "24x16",
            "--engine",
            engine,
            "-o",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{engine}: {err}");
        if engine.starts_with("multipass") {
            assert!(err.contains("4 geometry passes"), "{err}");
        }
        pngs.push(std::fs::read(&out).unwrap());
    }
    // Float buffers: the same file as single-pass; 8-bit ones differ somewhere.
    assert_eq!(pngs[0], pngs[1]);
    assert_ne!(pngs[0], pngs[2]);
    // A target file, a missing one, and an unknown engine.
    let target = tmp.file("t.toml");
    std::fs::write(&target, "name = \"t\"\nbuffer_format = \"float32\"\n").unwrap();
    let spec = format!("multipass={}", target.display());
    let out = tmp.file("file.png");
    let o = texshade(&[
        "render",
        scene,
        "--size",
        "8x8",
        "--engine",
        &spec,
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = texshade(&[
        "render",
        scene,
        "--engine",
        "multipass=/nonexistent.toml",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let o = texshade(&["render", scene, "--engine", "gpu"]);
    assert_eq!(o.status.code(), Some(2));
    // A shader with no plan is refused with its reason.
    let o = texshade(&[
        "render",
        "examples/scenes/bump-env.toml",
        "--size",
        "8x8",
        "--engine",
        "multipass",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no multipass implementation"));
}

#[test]
fn bench_reports_geometry_passes() {
    let o = texshade(&[
        "bench",
        "examples/scenes/peer-fig2.toml",
        "--size",
        "16x16",
        "--frames",
        "1",
        "--engine",
        "multipass",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["geometry_passes"], 4);
    assert_eq!(j["engine"], "multipass:multitexture-1999");
}

#[test]
fn the_plan_has_a_json_form_and_refuses_forms_that_do_not_apply() {
    let tmp = Scratch::new();
    let o = texshade(&[
        "compile",
        "tests/shaders/fig2.tsh",
        "--target",
        "multipass",
        "--emit",
        "json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let passes = v["passes"].as_array().unwrap();
    assert_eq!(passes.len(), 5);
    assert_eq!(v["totals"]["passes"], 5);
    assert_eq!(v["totals"]["geometry_passes"], 4);
    assert_eq!(passes[4]["dest"], "framebuffer");
    for p in passes {
        for key in [
            "textures", "stages", "dest", "blend", "value", "biased", "geometry",
        ] {
            assert!(p.get(key).is_some(), "pass without {key}: {p}");
        }
    }
    // The text form and the JSON describe the same plan.
    let text = texshade(&["compile", "tests/shaders/fig2.tsh", "--target", "multipass"]);
    let text = String::from_utf8_lossy(&text.stdout);
    let stages: usize = passes
        .iter()
        .map(|p| p["stages"].as_array().unwrap().len())
        .sum();
    assert_eq!(
        text.lines().filter(|l| l.starts_with("  r")).count(),
        stages
    );

    for form in ["dot", "bytecode", "asm"] {
        let out = tmp.file(&format!("plan.{form}"));
        let o = texshade(&[
            "compile",
            "tests/shaders/fig2.tsh",
            "--target",
            "multipass",
            "--emit",
            form,
            "-o",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{form}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("does not apply"));
        assert!(!out.exists(), "{form}: nothing written");
    }
}

#[test]
fn compile_takes_the_float_target_and_checks_signed_texture_names() {
    let o = texshade(&[
        "compile",
        "tests/shaders/fig2.tsh",
        "--target",
        "multipass-float",
    ]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("target multitexture-float"));
    let o = texshade(&[
        "compile",
        "tests/shaders/fig2.tsh",
        "--target",
        "multipass",
        "--signed-texture",
        "nope",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("samples no texture of that name (it has: a, b, c, d)"),
        "{err}"
    );
}

/// Refusals are sentences: over the corpus on the embedded targets and on cramped ones,
/// no message shows a Rust `Debug` form (a struct's `Name { field: .. }`, `Some(..)`).
#[test]
fn refusals_never_show_debug_forms() {
    let tmp = Scratch::new();
    let cramped = [
        ("one-unit", "texture_units = 1\n"),
        ("one-stage", "combiner_stages = 1\ntexture_units = 1\n"),
        ("no-expand", "expand_mapping = false\nconstants = 1\n"),
    ];
    let mut targets = vec!["multipass".to_string(), "multipass-float".to_string()];
    for (name, text) in cramped {
        let path = tmp.file(&format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        targets.push(format!("multipass={}", path.display()));
    }
    let mut refused = 0;
    for entry in std::fs::read_dir("tests/shaders").unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "tsh") {
            continue;
        }
        for t in &targets {
            let o = texshade(&["compile", path.to_str().unwrap(), "--target", t]);
            let err = String::from_utf8_lossy(&o.stderr);
            if !o.status.success() {
                refused += 1;
            }
            for debug in [" { ", "Some(", "None", "Usage", "\")"] {
                assert!(!err.contains(debug), "{} on {t}: {err}", path.display());
            }
        }
    }
    assert!(refused > 0);
}
