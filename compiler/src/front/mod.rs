//! Front ends: every way of writing a shader, all producing the same [`Program`].
//!
//! * [`concise`]: the concise text form of SPEC section 2 (`shader fig2` ... `end`).
//! * [`paper`]: the paper's own listing, verbatim (`BeginShader(1);` ... `EndShader();`).
//! * [`expr`]: the infix language of `expr "..."`, compiled to stack instructions.
//! * [`builder`]: a Rust API mirroring the paper's calls; subroutines are Rust functions.
//!
//! [`parse`] picks the form by looking at the text and runs the static checks of
//! [`texshade_vm::check()`], so a program it returns may be run by any engine; the
//! program's warnings (valid, probably unintended: a constant outside [-1, 1]) come in
//! its [`ProgramInfo::warnings`], for [`render_warnings`] or [`warnings`].

pub mod builder;
pub mod concise;
pub mod diag;
pub mod expr;
pub mod paper;

pub use diag::{line_col, render, render_warnings, Diagnostic};

use texshade_vm::{check, Limits, Program, ProgramInfo};

/// The text forms a shader file may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    Concise,
    Paper,
}

/// The paper's listing form is recognised by its `BeginShader(` call; everything else is
/// read as the concise form.
pub fn detect_form(src: &str) -> Form {
    if src.contains("BeginShader") {
        Form::Paper
    } else {
        Form::Concise
    }
}

/// Parse `src` in whichever form it is written, without the static checks.
pub fn parse_unchecked(src: &str) -> Result<Program, Vec<Diagnostic>> {
    match detect_form(src) {
        Form::Concise => concise::parse(src),
        Form::Paper => paper::parse(src),
    }
}

/// The warnings of a checked program as diagnostics, in source order.
pub fn warnings(info: &ProgramInfo) -> Vec<Diagnostic> {
    info.warnings.iter().map(Diagnostic::from).collect()
}

/// Parse `src` and run the static checks under `limits`.
pub fn parse(src: &str, limits: &Limits) -> Result<(Program, ProgramInfo), Vec<Diagnostic>> {
    let program = parse_unchecked(src)?;
    match check(&program, limits) {
        Ok(info) => Ok((program, info)),
        Err(errors) => Err(errors.iter().map(Diagnostic::from).collect()),
    }
}
