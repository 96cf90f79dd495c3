//! `texshade compile --emit glsl|wgsl`, `--emit json`'s interface, `texshade eval --batch`,
//! and tools/gl_check.py on a real OpenGL where one exists (skipped, saying so, where not).

use std::io::Write;
use std::process::Command;

mod binary;
use binary::{stderr, stdout, texshade, Scratch};

#[test]
fn emit_glsl_and_wgsl_write_a_fragment_shader() {
    let o = texshade(&["compile", "tests/shaders/fig2.tsh", "--emit", "glsl"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let g = stdout(&o);
    assert!(g.contains("\n#version 330 core\n"), "{g}");
    assert!(
        g.contains("uniform sampler2D a;") && g.contains("uniform vec4 E0;"),
        "{g}"
    );
    assert!(g.contains("clamp((v0_9 * v0_10) * 8.0, -1.0, 1.0)"), "{g}");
    let o = texshade(&["compile", "tests/shaders/fig2.tsh", "--emit", "wgsl"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("@fragment\nfn ts_main("));
    // An op that multiplies and adds inside itself needs `precise`, so GLSL 4.00.
    let o = texshade(&["compile", "tests/shaders/eq8.tsh", "--emit", "glsl"]);
    assert!(stdout(&o).contains("\n#version 400 core\n"));
    assert!(stdout(&o).contains("precise vec4"));
}

#[test]
fn json_carries_the_interface() {
    let o = texshade(&["compile", "tests/shaders/shadow1.tsh", "--emit", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let i = &v["interface"];
    assert_eq!(i["glsl_version"], 330);
    let names: Vec<&str> = i["textures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["sampler"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["g", "h", "shadow0"]);
    let shadow = &i["textures"][2];
    assert_eq!(shadow["glsl_type"], "sampler2DShadow");
    assert_eq!(shadow["compare"]["gl"], "GL_LEQUAL");
    assert_eq!(shadow["compare"]["wgsl"], "less-equal");
    let sets: Vec<u64> = i["coord_sets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["set"].as_u64().unwrap())
        .collect();
    assert_eq!(sets, [0, 1, 8]);
    assert_eq!(i["uniforms"][0]["name"], "E0");
    assert_eq!(i["uniforms"][0]["offset"], 0);
}

#[test]
fn a_shader_without_an_exact_gpu_form_is_refused_with_the_reason() {
    let tmp = Scratch::new();
    let f = tmp.file("two-maps.tsh");
    std::fs::write(
        &f,
        "depth_texture m\ndepth_texture n\nshader s\n  texture m 0\n  texture n 0\n  lt\nend\n",
    )
    .unwrap();
    for emit in ["glsl", "wgsl"] {
        let o = texshade(&["compile", f.to_str().unwrap(), "--emit", emit]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(stderr(&o).contains("two depth textures"), "{}", stderr(&o));
    }
    let o = texshade(&["compile", f.to_str().unwrap(), "--emit", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(v["interface"]["error"]
        .as_str()
        .unwrap()
        .contains("two depth textures"));
}

#[test]
fn signed_and_stencil_textures_are_converted_in_the_shader() {
    let tmp = Scratch::new();
    let f = tmp.file("formats.tsh");
    std::fs::write(&f, "shader s\n  texture n 0\n  texture m 0\n  add\nend\n").unwrap();
    let path = f.to_str().unwrap();
    let o = texshade(&[
        "compile",
        path,
        "--emit",
        "glsl",
        "--signed-texture",
        "n",
        "--stencil-texture",
        "m",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let g = stdout(&o);
    assert!(g.contains("ts_in(2.0 * ts_tex_n(ts_uv(t0)) - 1.0)"), "{g}");
    assert!(
        g.contains("ts_in(vec4(1.0, 1.0, 1.0, ts_tex_m(ts_uv(t0)).r))"),
        "{g}"
    );
    let o = texshade(&["compile", path, "--emit", "wgsl", "--stencil-texture", "zz"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("`zz`"), "{}", stderr(&o));
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The batch runs each fragment with its own inputs: the same colours as one `eval` per
/// fragment with those inputs (a 1x1 texture samples its texel wherever it is read).
#[test]
fn eval_batch_agrees_with_eval_per_fragment() {
    let tmp = Scratch::new();
    let n = 3;
    let texel = |k: usize| [0.25 + 0.125 * k as f32, 0.5, -0.75, 1.0];
    let light = [
        [0.1f32, 0.2, 0.3, 0.4],
        [0.5, 0.6, 0.7, 0.8],
        [-0.1, 0.9, 1.5, 0.05],
    ];
    let tex = |k: usize| serde_json::json!({"width": 1, "height": 1, "texels": bits(&texel(k)), "filter": "nearest"});
    let batch = serde_json::json!({
        "fragments": n,
        "lights": {"0": bits(&light.concat())},
        "coord_sets": {"0": bits(&[0.5, 0.5, 0.0, 1.0]), "1": bits(&[0.3, 0.1, 0.0, 2.0])},
        "textures": {"a": tex(0), "b": tex(1), "c": tex(2), "d": tex(3)},
    });
    let f = tmp.file("batch.json");
    std::fs::write(&f, batch.to_string()).unwrap();
    for engine in ["naive", "vm"] {
        let o = texshade(&[
            "eval",
            "tests/shaders/fig2.tsh",
            "--batch",
            f.to_str().unwrap(),
            "--engine",
            engine,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        let got: Vec<u32> = v["rgba_bits"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as u32)
            .collect();
        assert_eq!(got.len(), 4 * n);
        for (i, l) in light.iter().enumerate() {
            let rgba = |v: [f32; 4]| format!("{},{},{},{}", v[0], v[1], v[2], v[3]);
            let args: Vec<String> = ["a", "b", "c", "d"]
                .iter()
                .enumerate()
                .flat_map(|(k, t)| ["--texture".to_string(), format!("{t}={}", rgba(texel(k)))])
                .chain(["--light".to_string(), format!("0={}", rgba(*l))])
                .chain(["--json".to_string()])
                .collect();
            let mut all = vec!["eval", "tests/shaders/fig2.tsh"];
            all.extend(args.iter().map(String::as_str));
            let one = texshade(&all);
            let v: serde_json::Value = serde_json::from_str(&stdout(&one)).unwrap();
            let want: Vec<u32> = v["rgba"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| (x.as_f64().unwrap() as f32).to_bits())
                .collect();
            assert_eq!(&got[4 * i..4 * i + 4], &want[..], "{engine}, fragment {i}");
        }
    }
}

#[test]
fn a_bad_batch_is_an_error_with_the_reason() {
    let tmp = Scratch::new();
    let cases = [
        (
            r#"{"fragments": 2, "lights": {"0": [1, 2, 3]}}"#,
            "light 0: 3 numbers",
        ),
        (
            r#"{"fragments": 1, "textures": {"zz": {"width": 1, "height": 1, "texels": [0,0,0,0]}}}"#,
            "texture `zz`",
        ),
        (
            r#"{"fragments": 1, "textures": {"a": {"width": 2, "height": 1, "texels": [0,0,0,0]}}}"#,
            "4 numbers for 2x1",
        ),
        (
            r#"{"fragments": 1, "textures": {"a": {"width": 1, "height": 1, "texels": [0,0,0,0], "filter": "cubic"}}}"#,
            "filter `cubic`",
        ),
        (
            r#"{"fragments": 1, "coord_sets": {"x": [0,0,0,0]}}"#,
            "coordinate set `x`",
        ),
        (r#"{"fragments": 1, "nonsense": 1}"#, "nonsense"),
        ("[", "EOF"),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let f = tmp.file(&format!("bad{i}.json"));
        std::fs::write(&f, text).unwrap();
        let o = texshade(&[
            "eval",
            "tests/shaders/fig2.tsh",
            "--batch",
            f.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(1), "{text}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{text}: {}", stderr(&o));
    }
    let o = texshade(&[
        "eval",
        "tests/shaders/fig2.tsh",
        "--batch",
        "x.json",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// tools/gl_check.py on this machine's OpenGL: every corpus shader bit for bit. Where
/// Python's moderngl or a GL context is missing the test says so on the terminal
/// (written past the test harness's capture) and passes.
#[test]
fn gl_check_agrees_bit_for_bit_where_a_gl_exists() {
    let skip = |why: &str| {
        let _ = writeln!(
            std::io::stderr(),
            "gl_check_agrees_bit_for_bit_where_a_gl_exists: SKIPPED: {why}"
        );
    };
    let has = Command::new("python3")
        .args(["-c", "import moderngl, numpy"])
        .output();
    if !has.is_ok_and(|o| o.status.success()) {
        return skip("python3 with moderngl and numpy is not installed");
    }
    let o = Command::new("python3")
        .args([
            "tools/gl_check.py",
            "--size",
            "24",
            "--texshade",
            env!("CARGO_BIN_EXE_texshade"),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs");
    let (out, err) = (stdout(&o), stderr(&o));
    if o.status.code() == Some(2) {
        return skip(err.trim());
    }
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.lines().count() >= 30, "{out}");
    assert!(
        out.lines()
            .skip(1)
            .all(|l| l.contains(" 0 different  max 0")),
        "{out}"
    );
}
