//! Diagnostics shared by every front end: an error (or a warning) is a span, a one-line
//! reason and a short label, rendered against the source with codespan-reporting.
//!
//! Warnings come from [`texshade_vm::check()`] beside a valid program
//! ([`texshade_vm::ProgramInfo::warnings`]) and render the same way as errors, under
//! `warning:`; they never make a program invalid.
//!
//! The rendering is bounded by the number of diagnostics shown, not by the input: at most
//! [`MAX_SHOWN`] are rendered and the rest counted in one line, and a source line longer
//! than [`MAX_LINE_CHARS`] is shown as a window around the caret. Control characters in
//! the source and in messages are shown escaped (`\u{1b}`), never sent to the terminal.

use std::ops::Range;

use codespan_reporting::diagnostic::{Diagnostic as CsDiagnostic, Label, Severity};
use codespan_reporting::files::{Error as FilesError, Files, SimpleFile};
use codespan_reporting::term;
use texshade_vm::{CheckError, CheckWarning, Span};

use super::text::{escape_controls, needs_escape, push_escaped, shown};

/// The most diagnostics [`render`] renders; the rest are counted in a closing line.
pub const MAX_SHOWN: usize = 20;
/// The longest source line shown whole, in characters; a longer one is cut to a window.
pub const MAX_LINE_CHARS: usize = 160;
/// Characters kept before the caret when a long line is cut.
const CONTEXT_CHARS: usize = 40;

/// One error (or warning) found in a shader source.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostic {
    pub span: Span,
    /// The one-line reason, e.g. "unknown instruction `modulat`".
    pub message: String,
    /// A short label shown under the caret, e.g. "not an instruction".
    pub label: String,
}

impl Diagnostic {
    pub fn new(span: Span, message: impl Into<String>, label: impl Into<String>) -> Diagnostic {
        Diagnostic {
            span,
            message: message.into(),
            label: label.into(),
        }
    }
}

impl std::fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl From<&CheckError> for Diagnostic {
    fn from(e: &CheckError) -> Diagnostic {
        use texshade_vm::CheckErrorKind::*;
        let label = match &e.kind {
            NoStages => "expected `shader NAME`",
            StackUnderflow { .. } => "not enough operands",
            StackTooDeep { .. } => "stack too deep here",
            DepthInArithmetic { .. } | DepthComparedWithColor => "depth used here",
            IndexOutOfRange { .. } => "index out of range",
            EmptyResult { .. } => "this stage",
            DepthResult { .. } => "this stage",
            TexGenCycle { .. } => "stage not yet run",
            TexGenUnderflow { .. } => "too many entries",
            TexGenDepth { .. } => "depth fed back",
        };
        Diagnostic::new(e.span, e.kind.to_string(), label)
    }
}

impl From<&CheckWarning> for Diagnostic {
    fn from(w: &CheckWarning) -> Diagnostic {
        Diagnostic::new(w.span, w.kind.to_string(), w.kind.label())
    }
}

/// 1-based line and column of byte offset `offset` in `src` (columns count chars; a lone
/// `\r` ends a line, and a byte-order mark is not a column).
pub fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let (src, cut) = shown(src);
    let src = &*src;
    let offset = offset.saturating_sub(cut).min(src.len());
    let before = &src[..floor_char_boundary(src, offset)];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// Render diagnostics as plain text (no colour), the form golden tests hold:
///
/// ```text
/// error: unknown instruction `modulat`
///   --> fig2.tsh:4:3
///   |
/// 4 |   modulat
///   |   ^^^^^^^ not an instruction
/// ```
pub fn render(diags: &[Diagnostic], file_name: &str, src: &str) -> String {
    render_as(Severity::Error, diags, file_name, src)
}

/// Render warnings as [`render`] renders errors, under `warning:`:
///
/// ```text
/// warning: constant 1.5 is outside [-1, 1] and clamps to 1
///   --> bump.tsh:9:3
///   |
/// 9 |   constant1 1.5
///   |   ^^^^^^^^^^^^^ clamped when pushed
/// ```
pub fn render_warnings(warnings: &[Diagnostic], file_name: &str, src: &str) -> String {
    render_as(Severity::Warning, warnings, file_name, src)
}

fn render_as(severity: Severity, diags: &[Diagnostic], file_name: &str, src: &str) -> String {
    let (src, cut) = shown(src);
    let src = &*src;
    // A file name comes from the command line or a scene and may hold control characters too.
    let file_name = &*escape_controls(file_name);
    let file = SimpleFile::new(file_name, src);
    let mut out = String::new();
    let config = term::Config {
        chars: term::Chars::ascii(),
        ..term::Config::default()
    };
    for d in diags.iter().take(MAX_SHOWN) {
        let at = |offset: u32| (offset as usize).saturating_sub(cut).min(src.len());
        let start = floor_char_boundary(src, at(d.span.start));
        let end = floor_char_boundary(src, at(d.span.end).max(start));
        let excerpt = Excerpt::of(file_name, src, start..end);
        let range = excerpt.as_ref().map_or(start..end, |e| e.label.clone());
        let diag = CsDiagnostic::new(severity)
            .with_message(escape_controls(&d.message))
            .with_labels(vec![
                Label::primary((), range).with_message(escape_controls(&d.label))
            ]);
        // The span is clamped to the source above, so the only failure left would be
        // a formatting one, which cannot happen when writing into a String.
        let _ = match &excerpt {
            Some(excerpt) => term::emit_to_string(&mut out, &config, excerpt, &diag),
            None => term::emit_to_string(&mut out, &config, &file, &diag),
        };
    }
    if diags.len() > MAX_SHOWN {
        let kind = match severity {
            Severity::Warning => "warning",
            _ => "error",
        };
        let n = diags.len() - MAX_SHOWN;
        out.push_str(&format!(
            "... and {n} more {kind}{}\n",
            if n == 1 { "" } else { "s" }
        ));
    }
    out
}

/// The one line a diagnostic shows when its line cannot be shown as it stands (longer than
/// [`MAX_LINE_CHARS`], or holding a control character): the line escaped and, if long, cut
/// to a window around the label, numbered and columned as in the whole file.
struct Excerpt<'a> {
    name: &'a str,
    text: String,
    /// The label's bytes in `text`.
    label: Range<usize>,
    line_number: usize,
    column_number: usize,
}

impl<'a> Excerpt<'a> {
    /// The excerpt for a label at `span` of `src`, or `None` if its line is shown whole.
    fn of(name: &'a str, src: &str, span: Range<usize>) -> Option<Excerpt<'a>> {
        let line_start = src[..span.start].rfind('\n').map_or(0, |i| i + 1);
        let line_end = src[span.start..]
            .find('\n')
            .map_or(src.len(), |i| span.start + i);
        let line = &src[line_start..line_end];
        let line = line.strip_suffix('\r').unwrap_or(line);
        let chars = line.chars().count();
        if chars <= MAX_LINE_CHARS && !line.chars().any(needs_escape) {
            return None;
        }
        // A label running past its line (none does today) shows on its first line, and
        // one on a line's `\r\n` at its end.
        let from = (span.start - line_start).min(line.len());
        let label = from..(span.end.min(line_start + line.len()) - line_start).max(from);
        let before = line[..label.start].chars().count();
        let (first, last) = if chars <= MAX_LINE_CHARS {
            (0, chars)
        } else {
            let first = before.saturating_sub(CONTEXT_CHARS);
            (first, (first + MAX_LINE_CHARS).min(chars))
        };
        let mut text = String::new();
        if first > 0 {
            text.push_str("...");
        }
        let (mut from, mut to) = (None, None);
        for (i, c) in line.char_indices().skip(first).take(last - first) {
            if i >= label.start && from.is_none() {
                from = Some(text.len());
            }
            if i >= label.end && to.is_none() {
                to = Some(text.len());
            }
            push_escaped(&mut text, c);
        }
        let end_of_window = text.len();
        if last < chars {
            text.push_str("...");
        }
        let from = from.unwrap_or(end_of_window);
        let to = to.unwrap_or(end_of_window).max(from);
        Some(Excerpt {
            name,
            text,
            label: from..to,
            line_number: src[..line_start].matches('\n').count() + 1,
            column_number: before + 1,
        })
    }
}

impl<'a> Files<'a> for Excerpt<'_> {
    type FileId = ();
    type Name = &'a str;
    type Source = &'a str;

    fn name(&'a self, (): ()) -> Result<&'a str, FilesError> {
        Ok(self.name)
    }

    fn source(&'a self, (): ()) -> Result<&'a str, FilesError> {
        Ok(&self.text)
    }

    fn line_index(&'a self, (): (), _byte_index: usize) -> Result<usize, FilesError> {
        Ok(0)
    }

    fn line_number(&'a self, (): (), _line_index: usize) -> Result<usize, FilesError> {
        Ok(self.line_number)
    }

    /// The only location asked for is the label's start: its column in the whole line.
    fn column_number(&'a self, (): (), _line: usize, _byte: usize) -> Result<usize, FilesError> {
        Ok(self.column_number)
    }

    fn line_range(&'a self, (): (), _line_index: usize) -> Result<Range<usize>, FilesError> {
        Ok(0..self.text.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error_at(src: &str, needle: &str) -> Diagnostic {
        let start = src.find(needle).expect("needle in source");
        Diagnostic::new(Span::new(start, start + needle.len()), "bad", "here")
    }

    /// The quoted line 2 of `out`, after checking that the caret stands under `text` in it.
    fn assert_caret_under<'o>(out: &'o str, text: &str) -> &'o str {
        let line = out.lines().find(|l| l.starts_with("2 |"));
        let line = line.expect("the source line");
        let caret = out
            .lines()
            .find(|l| l.contains('^'))
            .expect("the caret line");
        let at = line.find(text).expect("the label's text is shown");
        assert_eq!(caret.find('^'), Some(at), "{out}");
        line
    }

    #[test]
    fn diagnostics_past_the_cap_are_counted_not_rendered() {
        let src = "x\n".repeat(30);
        let diags: Vec<Diagnostic> = (0..30)
            .map(|i| Diagnostic::new(Span::new(2 * i, 2 * i + 1), "bad", "here"))
            .collect();
        let out = render(&diags, "f.tsh", &src);
        assert_eq!(out.matches("error: bad").count(), MAX_SHOWN, "{out}");
        assert!(out.ends_with("... and 10 more errors\n"), "{out}");
        let one_more = render(&diags[..MAX_SHOWN + 1], "f.tsh", &src);
        assert!(one_more.ends_with("... and 1 more error\n"), "{one_more}");
        let warnings = render_warnings(&diags, "f.tsh", &src);
        assert!(
            warnings.ends_with("... and 10 more warnings\n"),
            "{warnings}"
        );
    }

    #[test]
    fn a_long_line_is_cut_around_the_caret_with_its_true_column() {
        let src = format!(
            "shader s\n  {}oops{}\nend\n",
            "x".repeat(50_000),
            "y".repeat(50_000)
        );
        let out = render(&[error_at(&src, "oops")], "f.tsh", &src);
        assert!(out.len() < 1_000, "{} bytes rendered", out.len());
        assert!(out.contains("--> f.tsh:2:50003"), "{out}");
        let line = assert_caret_under(&out, "oops");
        assert!(line.contains("...x") && line.ends_with("y..."), "{line}");
    }

    #[test]
    fn control_characters_are_shown_escaped() {
        let src = "shader s\n  \u{1b}[31mred\nend\n";
        let mut d = error_at(src, "red");
        d.message = "unknown instruction `\u{1b}[31mred`".into();
        let out = render(&[d], "f\u{1b}.tsh", src);
        assert!(out.contains("--> f\\u{1b}.tsh:"), "{out}");
        assert!(!out.contains('\u{1b}'), "{out:?}");
        assert!(out.contains("`\\u{1b}[31mred`"), "{out}");
        assert_caret_under(&out, "red");
        assert!(out.contains(".tsh:2:8"), "{out}");
    }

    /// Every span of a source with a long line, control characters, CRLF, a BOM and
    /// multibyte characters renders without a panic.
    #[test]
    fn every_span_renders() {
        let src = format!("\u{feff}shader é\r\n  {}\u{7}ü\r\nend\r\n", "x".repeat(200));
        let n = src.len() as u32;
        for start in 0..=n + 1 {
            for end in [start, start + 1, start + 7, n + 3] {
                let d = Diagnostic::new(Span { start, end }, "m", "l");
                let out = render(&[d], "f.tsh", &src);
                assert!(out.starts_with("error: m"), "{start}..{end}: {out}");
            }
        }
    }

    #[test]
    fn a_byte_order_mark_and_lone_carriage_returns_are_not_shown() {
        let src = "\u{feff}shader s\r  oops\rend\r";
        let out = render(&[error_at(src, "oops")], "f.tsh", src);
        assert!(out.contains("--> f.tsh:2:3"), "{out}");
        assert!(out.contains("2 |   oops\n"), "{out}");
        assert!(!out.contains('\u{feff}') && !out.contains('\r'), "{out:?}");
        assert_eq!(line_col(src, src.find("oops").unwrap()), (2, 3));
        assert_eq!(line_col(src, 3), (1, 1));
    }
}
