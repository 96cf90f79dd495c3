//! Golden files for texshade's tests: an output is compared with a file checked into the
//! repository, and `BLESS=1` rewrites the file from the output, so that an intended change
//! shows up as a git diff and an unintended one as a failing test.
//!
//! Every golden test of the workspace goes through here (the compiler's DAG, schedule and
//! diagnostics goldens, the renders' PNGs), so they agree on what blessing means:
//!
//! - `BLESS` set to anything but empty or `0` writes the output to the file (creating its
//!   folder) and the comparison passes;
//! - otherwise the file must exist (a missing golden is an error naming the file and how to
//!   bless it, never silently created) and equal the output.
//!
//! [`check_text`] and [`check_bytes`] return the failure as a message, for a test that
//! checks a whole corpus before failing once; [`assert_text`] and [`assert_bytes`] panic
//! with it. [`check_with`] takes the comparison for outputs whose bytes may differ while
//! they mean the same (a PNG compared by its pixels).

use std::fmt::Write as _;
use std::path::Path;

/// Whether this run rewrites golden files (`BLESS` set, and not empty or `0`).
pub fn blessing() -> bool {
    std::env::var_os("BLESS").is_some_and(|v| !v.is_empty() && v != "0")
}

/// Compare `got` with the text file at `path` (or rewrite it under `BLESS=1`); on a
/// difference, the message names the file, the first differing line and how to bless.
pub fn check_text(path: &Path, got: &str) -> Result<(), String> {
    check_with(path, got.as_bytes(), |want, got| {
        match (std::str::from_utf8(want), std::str::from_utf8(got)) {
            (Ok(want), Ok(got)) if want != got => Err(first_difference(want, got)),
            (Ok(_), Ok(_)) => Ok(()),
            _ if want != got => Err("the bytes differ (not UTF-8 text)".into()),
            _ => Ok(()),
        }
    })
}

/// Compare `got` with the file at `path` byte for byte (or rewrite it under `BLESS=1`).
pub fn check_bytes(path: &Path, got: &[u8]) -> Result<(), String> {
    check_with(path, got, |want, got| {
        if want == got {
            return Ok(());
        }
        let at = want.iter().zip(got).take_while(|(a, b)| a == b).count();
        Err(format!(
            "{} bytes expected, {} got, first difference at byte {at}",
            want.len(),
            got.len()
        ))
    })
}

/// Compare `got` with the file at `path` by `same(want, got)`, which says how they differ;
/// under `BLESS=1` write `got` to the file instead, unless `same` finds them equal (a PNG
/// whose pixels are unchanged keeps its bytes). A missing file is an error unless
/// blessing.
pub fn check_with(
    path: &Path,
    got: &[u8],
    same: impl FnOnce(&[u8], &[u8]) -> Result<(), String>,
) -> Result<(), String> {
    let want = match std::fs::read(path) {
        Ok(want) => Some(want),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(format!("golden file {}: {e}", path.display())),
    };
    if blessing() {
        if want.is_some_and(|want| same(&want, got).is_ok()) {
            return Ok(());
        }
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        return std::fs::write(path, got).map_err(|e| format!("{}: {e}", path.display()));
    }
    let Some(want) = want else {
        return Err(format!(
            "golden file {} is missing; run the test with BLESS=1 to create it",
            path.display()
        ));
    };
    same(&want, got).map_err(|why| {
        format!(
            "output differs from golden file {}: {why}\n(run the test with BLESS=1 to accept the new output)",
            path.display()
        )
    })
}

/// [`check_text`], panicking with its message.
#[track_caller]
pub fn assert_text(path: &Path, got: &str) {
    if let Err(m) = check_text(path, got) {
        panic!("{m}");
    }
}

/// [`check_bytes`], panicking with its message.
#[track_caller]
pub fn assert_bytes(path: &Path, got: &[u8]) {
    if let Err(m) = check_bytes(path, got) {
        panic!("{m}");
    }
}

/// The first line where `want` and `got` differ, both quoted, and the line counts.
fn first_difference(want: &str, got: &str) -> String {
    let (w, g): (Vec<&str>, Vec<&str>) = (want.lines().collect(), got.lines().collect());
    let at = w.iter().zip(&g).take_while(|(a, b)| a == b).count();
    let mut out = format!(
        "{} lines expected, {} got, first difference at line {}",
        w.len(),
        g.len(),
        at + 1
    );
    let line = |v: &[&str]| {
        v.get(at)
            .map_or("<end of file>".to_string(), |l| format!("{l:?}"))
    };
    let _ = write!(out, "\n  expected: {}\n  got:      {}", line(&w), line(&g));
    if at == w.len().min(g.len()) && w.len() == g.len() {
        // Same lines: only the line endings or a final newline differ.
        out.push_str("\n  (the texts differ only in line endings or the final newline)");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_differing_line_is_named() {
        let m = first_difference("a\nb\nc\n", "a\nB\nc\n");
        assert!(m.contains("first difference at line 2"), "{m}");
        assert!(m.contains("expected: \"b\""), "{m}");
        assert!(m.contains("got:      \"B\""), "{m}");
    }

    #[test]
    fn a_shorter_output_shows_the_end_of_file() {
        let m = first_difference("a\nb\n", "a\n");
        assert!(m.contains("got:      <end of file>"), "{m}");
    }

    #[test]
    fn a_missing_final_newline_is_told() {
        let m = first_difference("a\n", "a");
        assert!(m.contains("line endings or the final newline"), "{m}");
    }

    #[test]
    fn a_missing_golden_is_an_error_naming_it_and_how_to_bless() {
        if blessing() {
            return; // under BLESS a missing golden is created, which is not this test
        }
        let path = std::env::temp_dir().join(format!("texshade-golden-{}.txt", std::process::id()));
        let m = check_text(&path, "x").unwrap_err();
        assert!(m.contains(&path.display().to_string()), "{m}");
        assert!(m.contains("BLESS=1"), "{m}");
        assert!(
            !path.exists(),
            "a missing golden must not be created without BLESS"
        );
    }

    #[test]
    fn equal_outputs_pass_and_different_ones_name_the_file() {
        if blessing() {
            return;
        }
        let path = std::env::temp_dir().join(format!("texshade-golden-{}.bin", std::process::id()));
        std::fs::write(&path, b"abc\n").unwrap();
        assert_eq!(check_text(&path, "abc\n"), Ok(()));
        assert_eq!(check_bytes(&path, b"abc\n"), Ok(()));
        let m = check_bytes(&path, b"abd\n").unwrap_err();
        assert!(m.contains("first difference at byte 2"), "{m}");
        assert!(m.contains(&path.display().to_string()), "{m}");
        std::fs::remove_file(&path).unwrap();
    }
}
