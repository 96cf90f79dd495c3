//! Diagnostics shared by every front end: an error (or a warning) is a span, a one-line
//! reason and a short label, rendered against the source with codespan-reporting.
//!
//! Warnings come from [`texshade_vm::check()`] beside a valid program
//! ([`texshade_vm::ProgramInfo::warnings`]) and render the same way as errors, under
//! `warning:`; they never make a program invalid.

use codespan_reporting::diagnostic::{Diagnostic as CsDiagnostic, Label, Severity};
use codespan_reporting::files::SimpleFile;
use codespan_reporting::term;
use texshade_vm::{CheckError, CheckWarning, Span};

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

/// 1-based line and column of byte offset `offset` in `src` (columns count chars).
pub fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(src.len());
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
    let file = SimpleFile::new(file_name, src);
    let mut out = String::new();
    let config = term::Config {
        chars: term::Chars::ascii(),
        ..term::Config::default()
    };
    for d in diags {
        let start = floor_char_boundary(src, (d.span.start as usize).min(src.len()));
        let end = floor_char_boundary(src, (d.span.end as usize).clamp(start, src.len()));
        let diag = CsDiagnostic::new(severity)
            .with_message(&d.message)
            .with_labels(vec![Label::primary((), start..end).with_message(&d.label)]);
        // The span is clamped to the source above, so the only failure left would be
        // a formatting one, which cannot happen when writing into a String.
        let _ = term::emit_to_string(&mut out, &config, &file, &diag);
    }
    out
}
