//! The GPU back ends without a GPU: every corpus shader (tests/shaders, examples/**,
//! tools/gl_check_ops.tsh, the scenes' materials) emits GLSL and WGSL that naga's front ends parse and its
//! validator accepts, and Figure 2's texts are golden files
//! (`BLESS=1 cargo test --test gpu` rewrites them).
//!
//! naga's GLSL front end reads only Vulkan-style GLSL 4.40+, so the GLSL is validated in
//! its validation dialect: the same body (every statement the GL runs, checked to be
//! byte for byte the `--emit glsl` body) behind the declarations naga wants. The
//! OpenGL declarations themselves are checked on a real GL by tools/gl_check.py.

use std::path::{Path, PathBuf};

use texshade::compiler::gpu::{self, glsl, wgsl, GpuOptions};
use texshade::compiler::{front, machine::Machine};
use texshade::pipeline::Scene;

const SLOW_SCENES: &[&str] = &["fig6.toml"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tsh_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries {
        let p = e.expect("entry").path();
        if p.is_dir() {
            tsh_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "tsh") {
            out.push(p);
        }
    }
}

/// (name, shader text) of every shader file and every scene material's shader.
fn corpus(slow: bool) -> Vec<(String, String)> {
    let mut files = Vec::new();
    if !slow {
        tsh_files(&root().join("tests/shaders"), &mut files);
        tsh_files(&root().join("examples"), &mut files);
        tsh_files(&root().join("tools"), &mut files);
    }
    files.sort();
    let mut out: Vec<(String, String)> = files
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).expect("read");
            (
                p.strip_prefix(root()).unwrap_or(p).display().to_string(),
                text,
            )
        })
        .collect();
    let mut scenes: Vec<PathBuf> = ["examples/scenes", "tests/scenes"]
        .iter()
        .flat_map(|d| std::fs::read_dir(root().join(d)).expect("scenes"))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            SLOW_SCENES.contains(&name) == slow
        })
        .collect();
    scenes.sort();
    for path in scenes {
        let scene =
            Scene::resolve_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        for m in scene.materials {
            out.push((
                format!("{} material {}", path.display(), m.name),
                m.shader_text.clone(),
            ));
        }
    }
    out
}

/// Parse and validate `text` with naga; the error rendered against the text.
fn naga_glsl(text: &str) -> Result<(), String> {
    let mut fe = naga::front::glsl::Frontend::default();
    let module = fe
        .parse(
            &naga::front::glsl::Options::from(naga::ShaderStage::Fragment),
            text,
        )
        .map_err(|e| e.emit_to_string(text))?;
    validate(&module, text)
}

fn naga_wgsl(text: &str) -> Result<(), String> {
    let module = naga::front::wgsl::parse_str(text).map_err(|e| e.emit_to_string(text))?;
    validate(&module, text)
}

/// naga's validator with every check and no optional capability.
fn validate(module: &naga::Module, text: &str) -> Result<(), String> {
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(module)
    .map(|_| ())
    .map_err(|e| e.emit_to_string(text))
}

fn body(text: &str) -> &str {
    let at = text.find(glsl::BODY_MARK).expect("the body mark");
    &text[at..]
}

/// Every shader of `corpus` through both back ends and naga; the failures, one per line.
fn check_corpus(corpus: &[(String, String)]) -> Vec<String> {
    let limits = Machine::default().limits();
    let mut failures = Vec::new();
    for (name, text) in corpus {
        let program = match front::parse(text, &limits) {
            Ok((p, _)) => p,
            Err(d) => {
                failures.push(format!("{name}: {}", front::diag::render(&d, name, text)));
                continue;
            }
        };
        let lowered = match gpu::lower(&program, &GpuOptions::default()) {
            Ok(l) => l,
            Err(e) => {
                failures.push(format!("{name}: refused: {e}"));
                continue;
            }
        };
        let gl = glsl::emit(&lowered, glsl::Dialect::OpenGl);
        let val = glsl::emit(&lowered, glsl::Dialect::Validation);
        if body(&gl) != body(&val) {
            failures.push(format!("{name}: the GLSL dialects' bodies differ"));
        }
        if !gl.contains("#version 330 core\n") && !gl.contains("#version 400 core\n") {
            failures.push(format!("{name}: no #version 330/400 core line"));
        }
        if let Err(e) = naga_glsl(&val) {
            failures.push(format!("{name}: GLSL: {e}\n{val}"));
        }
        let w = wgsl::emit(&lowered);
        if let Err(e) = naga_wgsl(&w) {
            failures.push(format!("{name}: WGSL: {e}\n{w}"));
        }
    }
    failures
}

#[test]
fn every_corpus_shader_emits_glsl_and_wgsl_that_naga_validates() {
    let corpus = corpus(false);
    assert!(corpus.len() >= 40, "{} shaders", corpus.len());
    let failures = check_corpus(&corpus);
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
#[ignore = "fig6's BRDF fits take about 2 minutes unoptimised; run with --release"]
fn the_slow_scenes_shaders_emit_glsl_and_wgsl_that_naga_validates() {
    let corpus = corpus(true);
    assert!(!corpus.is_empty());
    let failures = check_corpus(&corpus);
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// The default scene (embedded, BRDF materials) is part of the corpus too.
#[test]
fn the_default_scenes_shaders_validate() {
    let scene = Scene::resolve_text(
        texshade::pipeline::scene::DEFAULT_SCENE,
        Path::new("."),
        "default",
    )
    .expect("default scene");
    let corpus: Vec<(String, String)> = scene
        .materials
        .iter()
        .map(|m| {
            (
                format!("default material {}", m.name),
                m.shader_text.clone(),
            )
        })
        .collect();
    assert!(!corpus.is_empty());
    let failures = check_corpus(&corpus);
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// naga really rejects what is wrong: the check is not vacuous.
#[test]
fn naga_rejects_a_broken_body() {
    let text = std::fs::read_to_string(root().join("tests/shaders/fig2.tsh")).unwrap();
    let (program, _) = front::parse(&text, &Machine::default().limits()).unwrap();
    let l = gpu::lower(&program, &GpuOptions::default()).unwrap();
    let val = glsl::emit(&l, glsl::Dialect::Validation);
    assert!(naga_glsl(&val).is_ok());
    assert!(naga_glsl(&val.replace("ts_in(E0)", "ts_in(E9)")).is_err());
    let w = wgsl::emit(&l);
    assert!(naga_wgsl(&w).is_ok());
    assert!(naga_wgsl(&w.replace("ts_c(v0_0 * v0_1)", "ts_c(v0_0 * 1u)")).is_err());
}

#[test]
fn figure_2_glsl_and_wgsl_are_golden() {
    let text = std::fs::read_to_string(root().join("tests/shaders/fig2.tsh")).unwrap();
    let (program, _) = front::parse(&text, &Machine::default().limits()).unwrap();
    let options = GpuOptions {
        source_name: "tests/shaders/fig2.tsh".into(),
        ..GpuOptions::default()
    };
    let l = gpu::lower(&program, &options).unwrap();
    texshade_golden::assert_text(
        &root().join("tests/shaders/fig2.glsl"),
        &glsl::emit(&l, glsl::Dialect::OpenGl),
    );
    texshade_golden::assert_text(&root().join("tests/shaders/fig2.wgsl"), &wgsl::emit(&l));
}

/// The README shows Figure 2's GLSL and WGSL as emitted: the golden texts, whole.
#[test]
fn the_readme_shows_the_emitted_figure_2() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    for f in ["tests/shaders/fig2.glsl", "tests/shaders/fig2.wgsl"] {
        let text = std::fs::read_to_string(root().join(f)).unwrap();
        assert!(
            readme.contains(&text),
            "README.md does not show {f} as it stands"
        );
    }
}
