//! `texshade check` on text an editor, a generator or an attacker might write: byte-order
//! marks, old line endings, control bytes, huge files of one kind of mistake, very long
//! lines and very many names. The output stays readable and bounded, the time linear.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

mod binary;
use binary::{stderr, stdout, texshade, Scratch};

/// `text` written to a file named `name` in `tmp`; its path.
fn file(tmp: &Scratch, name: &str, text: &[u8]) -> PathBuf {
    let path = tmp.file(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn check(path: &Path) -> std::process::Output {
    texshade(&["check", path.to_str().unwrap()])
}

/// The standard error of `texshade check` on `text`, which must fail with exit status 1.
fn refused(name: &str, text: &[u8]) -> String {
    let o = check(&file(&Scratch::new(), name, text));
    assert_eq!(o.status.code(), Some(1), "{name}: {}", stderr(&o));
    stderr(&o)
}

#[test]
fn a_byte_order_mark_and_cr_only_line_endings_are_read() {
    for (name, text) in [
        ("bom.tsh", "\u{feff}shader s\n  texture a 0\nend\n"),
        (
            "cr.tsh",
            "shader s # old Mac\r  texture a 0\r  texture b 1\r  add\rend\r",
        ),
        (
            "bom.paper",
            "\u{feff}BeginShader(1);\rShaderTexture(a,0);\rEndShader();\r",
        ),
    ] {
        let o = check(&file(&Scratch::new(), name, text.as_bytes()));
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        assert!(stdout(&o).contains("ok: 1 stage"), "{name}: {}", stdout(&o));
    }
    let o = check(&file(
        &Scratch::new(),
        "cr-error.tsh",
        b"shader s\r  modulat\rend\r",
    ));
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("cr-error.tsh:2:3"), "{}", stderr(&o));
}

#[test]
fn a_comment_mentioning_begin_shader_does_not_make_a_paper_listing() {
    let text = "# The paper's Figure 2 starts with BeginShader(1);\nshader s\n  texture a 0\nend\n";
    let o = check(&file(&Scratch::new(), "mention.tsh", text.as_bytes()));
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn control_bytes_are_escaped_in_diagnostics() {
    let err = refused("esc.tsh", b"shader s\n  \x1b[2J\x07oops\nend\n");
    assert!(!err.contains(['\u{1b}', '\u{7}']), "{err:?}");
    assert!(err.contains("\\u{1b}[2J\\u{7}oops"), "{err}");
}

/// `expr "a(0) * 1e39"` is refused as `constant1 1e39` is (it clamped infinity to 1);
/// `roll 20` on a short stack is an underflow and only that (it also said the stack was
/// deeper than the machine allows).
#[test]
fn one_error_that_says_what_is_wrong() {
    let cases: [(&str, &[u8], &str); 2] = [
        (
            "inf.tsh",
            b"shader s\n  expr \"a(0) * 1e39\"\nend\n",
            "bad number `1e39`: expected a finite number",
        ),
        (
            "roll.tsh",
            b"shader s\n  texture a 0\n  roll 20\nend\n",
            "`roll` needs 21 entries but the stack holds 1",
        ),
    ];
    for (name, text, message) in cases {
        let err = refused(name, text);
        assert!(err.contains(message), "{err}");
        assert!(err.contains("has 1 error\n"), "{err}");
    }
}

/// 70,000 stages printed 4,464 identical errors (728 KB) and took 10 s.
#[test]
fn too_many_stages_is_one_error() {
    let text: String = (0..70_000)
        .map(|i| format!("shader s{i}\n  texture a 0\nend\n"))
        .collect();
    let err = refused("stages.tsh", text.as_bytes());
    assert_eq!(err.matches("error: too many stages").count(), 1, "{err}");
    assert!(err.contains("4464 stages too many, from here on"), "{err}");
    assert!(err.len() < 1_000, "{} bytes", err.len());
}

/// 100 errors on one long line printed 163 KB: now 20 of them, each line a window.
#[test]
fn many_errors_are_capped_and_long_lines_cut() {
    let mut e = "a(0)".to_string();
    for _ in 0..100 {
        e = format!("nope(1, {e})");
    }
    let err = refused(
        "nested.tsh",
        format!("shader s\n  expr \"{e}\"\nend\n").as_bytes(),
    );
    assert_eq!(err.matches("error: unknown function").count(), 20, "{err}");
    assert!(err.contains("... and 80 more errors\n"), "{err}");
    assert!(err.ends_with("has 100 errors\n"), "{err}");
    assert!(err.len() < 12_000, "{} bytes", err.len());

    let line = format!("shader s\n  texture a 0 {}\nend\n", "x".repeat(100_000));
    let err = refused("long.tsh", line.as_bytes());
    assert!(err.contains("long.tsh:2:15"), "{err}");
    assert!(err.len() < 1_000, "{} bytes", err.len());
}

/// 65,000 texture names took 10 s (release) in linear searches of the names and inputs.
#[test]
fn many_texture_names_check_in_linear_time() {
    let mut text = String::from("shader s\n  texture t0 0\n");
    for i in 1..65_000 {
        text.push_str(&format!("  texture t{i} 0\n  add\n"));
    }
    text.push_str("end\n");
    let tmp = Scratch::new();
    let path = file(&tmp, "names.tsh", text.as_bytes());
    let start = Instant::now();
    let o = check(&path);
    let took = start.elapsed();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("65000 inputs"),
        "{}",
        &stdout(&o)[..200]
    );
    // Debug build, shared machine: about 1 s now, 50 s before.
    assert!(took < Duration::from_secs(20), "{took:?}");
}
