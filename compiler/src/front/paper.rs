//! The paper text form. TO BE WRITTEN.

use texshade_vm::{Program, Span};

use super::diag::Diagnostic;

/// Parse `src` (no static checks: see [`super::parse`]).
pub fn parse(src: &str) -> Result<Program, Vec<Diagnostic>> {
    let _ = src;
    Err(vec![Diagnostic::new(Span::default(), "not implemented yet", "here")])
}
