//! The infix language of `expr "..."` (the paper's `ShaderExpr`). TO BE WRITTEN.

use texshade_vm::{Instr, Program, Shift, Span};

use super::diag::Diagnostic;

/// Compile the infix expression `src` into stack instructions appended to `out`, with one
/// span per instruction in `spans` (byte offsets into the whole file: `offset` is where
/// `src` starts). `shift` is the surrounding shift state: operations not wrapped by
/// `<<`/`>>` run at shift 0 and the surrounding state is restored afterwards. Texture
/// names are interned into `program`. The net effect is to push exactly one value.
pub fn compile(
    src: &str,
    offset: usize,
    shift: Shift,
    program: &mut Program,
    out: &mut Vec<Instr>,
    spans: &mut Vec<Span>,
) -> Result<(), Vec<Diagnostic>> {
    let _ = (src, offset, shift, program, out, spans);
    Err(vec![Diagnostic::new(
        Span::new(offset, offset + src.len()),
        "expr is not implemented yet",
        "here",
    )])
}
