//! Golden diagnostics: every `tests/diagnostics/NAME.tsh` (and `NAME.paper`) is a shader
//! with at least one static error; `front::parse` under the default limits must refuse
//! it, and the rendered diagnostics must equal `NAME.stderr` beside it.
//!
//! Golden warnings: every `tests/diagnostics/warnings/NAME.tsh` (and `.paper`) is a valid
//! shader with at least one warning, rendered the same way into `NAME.stderr`.
//!
//! `BLESS=1 cargo test -p texshade-compiler --test diagnostics` rewrites the `.stderr`
//! files from the current output, so a change of wording shows up as a git diff.

use std::path::{Path, PathBuf};

use texshade_compiler::front;
use texshade_vm::Limits;

fn cases() -> Vec<PathBuf> {
    cases_in("tests/diagnostics")
}

/// The shader files directly in `dir` (relative to this crate).
fn cases_in(dir: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            matches!(
                p.extension().and_then(|x| x.to_str()),
                Some("tsh" | "paper")
            )
        })
        .collect();
    files.sort();
    files
}

/// What `texshade` would print for the file: the rendered diagnostics.
fn render(path: &Path) -> String {
    let src = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("?");
    match front::parse(&src, &Limits::default()) {
        Ok(_) => panic!("{name} parsed and checked without error; a diagnostics case must fail"),
        Err(diags) => front::render(&diags, name, &src),
    }
}

/// What `texshade check` prints on standard error for a valid file: its warnings.
fn render_warnings(path: &Path) -> String {
    let src = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("?");
    match front::parse(&src, &Limits::default()) {
        Ok((_, info)) => front::render_warnings(&front::warnings(&info), name, &src),
        Err(diags) => panic!(
            "{name}: a warnings case must be valid\n{}",
            front::render(&diags, name, &src)
        ),
    }
}

#[test]
fn golden_diagnostics() {
    let all = cases();
    assert!(
        all.len() >= 20,
        "expected the diagnostics corpus, found {}",
        all.len()
    );
    compare_with_golden(&all, "error: ", render);
}

#[test]
fn golden_warnings() {
    let all = cases_in("tests/diagnostics/warnings");
    assert!(
        all.len() >= 2,
        "expected the warnings corpus, found {}",
        all.len()
    );
    compare_with_golden(&all, "warning: ", render_warnings);
}

/// Each of `paths` rendered by `render` must start with `head` and equal the `.stderr`
/// file beside it (or rewrite it under `BLESS=1`).
fn compare_with_golden(paths: &[PathBuf], head: &str, render: fn(&Path) -> String) {
    let mut failures = Vec::new();
    for path in paths {
        let got = render(path);
        assert!(
            got.starts_with(head),
            "{}: rendering does not start with `{head}`\n{got}",
            path.display()
        );
        if let Err(m) = texshade_golden::check_text(&path.with_extension("stderr"), &got) {
            failures.push(format!("--- {m}\n--- got:\n{got}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Each rendering names file:line:col, quotes the line and puts a caret under the span.
#[test]
fn renderings_locate_the_error() {
    for path in cases() {
        let got = render(&path);
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("?");
        assert!(
            got.contains(&format!("{name}:")),
            "{name}: no file:line:col\n{got}"
        );
        if name != "no_stages.tsh" {
            assert!(got.contains('^'), "{name}: no caret\n{got}");
        }
    }
}

/// No shader of the corpus or the examples has a warning: a constant that clamps there
/// would be a bug (bump-reflect.tsh once had one, a Newton step's 1.5 read as 1).
#[test]
fn the_shader_corpus_has_no_warnings() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    let mut dirs = vec![root.join("tests/shaders"), root.join("examples")];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().flatten() {
            let p = entry.path();
            if p.is_dir() {
                dirs.push(p);
            } else if matches!(
                p.extension().and_then(|x| x.to_str()),
                Some("tsh" | "paper")
            ) {
                files.push(p);
            }
        }
    }
    assert!(
        files.len() >= 20,
        "expected the shader corpus, found {}",
        files.len()
    );
    for p in files {
        let src = std::fs::read_to_string(&p).unwrap();
        // Corpus files that are meant to fail (stress cases beyond the default limits) say
        // nothing about warnings.
        let Ok((_, info)) = front::parse(&src, &Limits::default()) else {
            continue;
        };
        let name = p.display().to_string();
        let warnings = front::warnings(&info);
        assert!(
            warnings.is_empty(),
            "{}",
            front::render_warnings(&warnings, &name, &src)
        );
    }
}
