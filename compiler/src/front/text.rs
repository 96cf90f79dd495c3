//! The source text as the front ends read it, and as diagnostics show it.
//!
//! Editors write a UTF-8 byte-order mark, old Macintosh line endings (a lone `\r`) and,
//! by accident, control bytes. The lexers see a same-length copy ([`lexable`]): the mark
//! becomes three spaces and a lone `\r` a `\n`, so every span found in the copy is a span
//! of the caller's text too, and a program's spans need no translation. Diagnostics show
//! the text without the mark (`shown`), with the line endings the lexers saw.
//!
//! # Invariants
//!
//! * `lexable(src).len() == src.len()`, and the two agree on every char boundary.
//! * `\r\n` stays as it is (the `\r` is trailing whitespace to both lexers).

use std::borrow::Cow;

const BOM: char = '\u{feff}';

/// `src` with a leading byte-order mark as three spaces and each lone `\r` as `\n`: the
/// text both lexers read, byte for byte as long as `src`.
pub fn lexable(src: &str) -> Cow<'_, str> {
    let bom = src.starts_with(BOM);
    if !bom && !has_lone_cr(src) {
        return Cow::Borrowed(src);
    }
    let mut out = String::with_capacity(src.len());
    let body = if bom {
        out.push_str("   ");
        &src[BOM.len_utf8()..]
    } else {
        src
    };
    let mut chars = body.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\r' && chars.peek() != Some(&'\n') {
            out.push('\n');
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}

/// The text diagnostics show for `src`, and how many bytes were taken off its front (a
/// byte-order mark): a span of `src` is a span of the shown text less that many bytes.
pub(crate) fn shown(src: &str) -> (Cow<'_, str>, usize) {
    match src.strip_prefix(BOM) {
        Some(rest) => (Cow::Owned(lexable(rest).into_owned()), BOM.len_utf8()),
        None => (lexable(src), 0),
    }
}

fn has_lone_cr(src: &str) -> bool {
    let b = src.as_bytes();
    b.iter()
        .enumerate()
        .any(|(i, &c)| c == b'\r' && b.get(i + 1) != Some(&b'\n'))
}

/// The first word of `src` after white space and comments of either form (`#`, `//`,
/// `/* */`): the paper's listing starts with one of its calls, the concise form never does.
pub(crate) fn first_word(src: &str) -> &str {
    let mut rest = src.trim_start_matches(BOM);
    loop {
        rest = rest.trim_start();
        if rest.starts_with('#') || rest.starts_with("//") {
            rest = rest.find(['\n', '\r']).map_or("", |n| &rest[n..]);
        } else if let Some(after) = rest.strip_prefix("/*") {
            rest = after.find("*/").map_or("", |n| &after[n + 2..]);
        } else {
            break;
        }
    }
    let end = rest
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(rest.len());
    &rest[..end]
}

/// `s` with each control character but tab written as an escape (`\u{1b}`), so that a
/// diagnostic quoting a source cannot move the terminal's cursor or change its colours.
pub(crate) fn escape_controls(s: &str) -> Cow<'_, str> {
    if !s.chars().any(needs_escape) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        push_escaped(&mut out, c);
    }
    Cow::Owned(out)
}

/// Whether a diagnostic shows `c` as an escape rather than as itself.
pub(crate) fn needs_escape(c: char) -> bool {
    c.is_control() && c != '\t'
}

/// Push `c`, escaped if [`needs_escape`] says so.
pub(crate) fn push_escaped(out: &mut String, c: char) {
    if needs_escape(c) {
        out.push_str(&c.escape_unicode().to_string());
    } else {
        out.push(c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lexable_text_keeps_every_offset() {
        for src in ["\u{feff}shader s\nend\n", "a\rb\r\nc\r", "plain\n"] {
            let t = lexable(src);
            assert_eq!(t.len(), src.len(), "{src:?}");
        }
        assert_eq!(lexable("\u{feff}x"), "   x");
        assert_eq!(lexable("a\rb\r\nc\r"), "a\nb\r\nc\n");
        assert!(matches!(lexable("plain\r\n"), Cow::Borrowed(_)));
    }

    #[test]
    fn the_shown_text_drops_the_mark() {
        assert_eq!(shown("\u{feff}a\rb"), (Cow::Owned("a\nb".to_string()), 3));
        assert_eq!(shown("ab").1, 0);
    }

    #[test]
    fn the_first_word_skips_comments_of_both_forms() {
        assert_eq!(
            first_word("# BeginShader in a comment\nshader s\n"),
            "shader"
        );
        assert_eq!(
            first_word("// the paper\n/* BeginShader */ BeginShader(1);"),
            "BeginShader"
        );
        assert_eq!(first_word("\u{feff}  BeginShader(1);"), "BeginShader");
        assert_eq!(first_word("# c\rshader s"), "shader");
        assert_eq!(first_word("/* open"), "");
    }

    #[test]
    fn control_characters_are_escaped_but_tabs_are_not() {
        assert_eq!(escape_controls("a\u{1b}[31mb\tc"), "a\\u{1b}[31mb\tc");
        assert!(matches!(escape_controls("plain"), Cow::Borrowed(_)));
    }
}
