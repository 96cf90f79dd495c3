//! Golden diagnostics: every `tests/diagnostics/NAME.tsh` (and `NAME.paper`) is a shader
//! with at least one static error; `front::parse` under the default limits must refuse
//! it, and the rendered diagnostics must equal `NAME.stderr` beside it.
//!
//! `BLESS=1 cargo test -p texshade-compiler --test diagnostics` rewrites the `.stderr`
//! files from the current output, so a change of wording shows up as a git diff.

use std::path::{Path, PathBuf};

use texshade_compiler::front;
use texshade_vm::Limits;

fn cases() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/diagnostics");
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

#[test]
fn golden_diagnostics() {
    let bless = std::env::var_os("BLESS").is_some_and(|v| v != "0");
    let mut failures = Vec::new();
    let all = cases();
    assert!(
        all.len() >= 20,
        "expected the diagnostics corpus, found {}",
        all.len()
    );
    for path in all {
        let got = render(&path);
        assert!(
            got.starts_with("error: "),
            "{}: rendering does not start with `error:`\n{got}",
            path.display()
        );
        let golden = path.with_extension("stderr");
        if bless {
            std::fs::write(&golden, &got).unwrap_or_else(|e| panic!("{}: {e}", golden.display()));
            continue;
        }
        let want = std::fs::read_to_string(&golden).unwrap_or_default();
        if want != got {
            failures.push(format!(
                "--- {} (run with BLESS=1 to accept)\n--- expected:\n{want}\n--- got:\n{got}",
                golden.display()
            ));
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
