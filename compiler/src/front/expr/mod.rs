//! The infix language of `expr "..."` (the paper's `ShaderExpr`), compiled to the same
//! stack instructions the postfix form would use.
//!
//! ```text
//! expr    := sum (('<<' | '>>') INT)*          shifts bind looser than + and -
//! sum     := product (('+' | '-') product)*
//! product := unary ('*' unary)*
//! unary   := '-' unary | postfix
//! postfix := primary ('.' SWIZZLE)*
//! primary := NUMBER | NAME '(' args ')' | NAME | '(' expr ')'
//! ```
//!
//! Leaves: `a(0)` is `texture a 0` (any name that is not a function, followed by one
//! integer coordinate-set index), `E0` is `lighting 0`, `t0` is `texcoord 0`, `color` is
//! the vertex colour and a number is `constant1`. Functions: `dot3 dot4 lerp min max abs
//! select`. `a + b` is `add`, `a - b` is `sub`, `a * b` is `modulate`, `-x` is `negate`
//! except that minus a number literal is the negative constant (`-0.5` is `constant1
//! -0.5`, which pushes the same bits as `constant1 0.5` `negate` would).
//!
//! # Shifts
//!
//! `x << n` and `x >> n` do not compute anything themselves: they set the shift state of
//! the operation `x` ends with (shifts through swizzles, which commute with the per-component
//! scale and clamp). Nested shifts add up. Every operation not wrapped runs at shift 0,
//! whatever the surrounding state; a `shift` instruction is emitted only where the state
//! must change, and the surrounding state is restored at the end if it was changed.
//!
//! # Implementation
//!
//! The parser appends nodes to an arena in post-order, which is exactly the order the stack
//! program evaluates them, so code generation is one linear walk and nothing but the
//! syntactic nesting (parentheses, unary minus, call arguments) recurses; that nesting is
//! limited to [`MAX_NESTING`] levels so no input can overflow the native stack.
//!
//! Spans: every instruction carries the span of the smallest piece of source that denotes
//! the value it computes, including the parentheses and shift wrappers around it.
//!
//! The parts, in the order the text flows through them: `lex` (tokens), `parse`
//! (precedence and nesting) with `shift` (`<<`/`>>`) and `names` (leaves, calls and
//! texture lookups) building the arena of `tree`, then `emit` (instructions).
//! This file holds the entry point and the diagnostics `Sink` every part writes to.

mod emit;
mod lex;
mod names;
mod parse;
mod shift;
mod tree;

use texshade_vm::{Instr, Program, Shift, Span};

use super::diag::Diagnostic;
use emit::emit;
use lex::lex;
use parse::Parser;

/// Deepest syntactic nesting accepted (parentheses, unary minus, call arguments).
pub const MAX_NESTING: usize = 128;

/// Compile the infix expression `src` into stack instructions appended to `out`, with one
/// span per instruction in `spans` (byte offsets into the whole file: `offset` is where
/// `src` starts). `shift` is the surrounding shift state: operations not wrapped by
/// `<<`/`>>` run at shift 0 and the surrounding state is restored afterwards. Texture
/// names are interned into `program`. The net effect is to push exactly one value.
///
/// On error nothing is appended and `program` is left unchanged.
pub fn compile(
    src: &str,
    offset: usize,
    shift: Shift,
    program: &mut Program,
    out: &mut Vec<Instr>,
    spans: &mut Vec<Span>,
) -> Result<(), Vec<Diagnostic>> {
    let mut sink = Sink {
        offset,
        errors: Vec::new(),
    };
    let tokens = lex(src, &mut sink);
    if !sink.errors.is_empty() {
        return Err(sink.errors);
    }
    if tokens.is_empty() {
        sink.error(
            0,
            src.len(),
            "empty expression",
            "expected an expression here",
        );
        return Err(sink.errors);
    }
    let mut parser = Parser {
        src,
        tokens,
        pos: 0,
        depth: 0,
        nodes: Vec::new(),
        sink,
    };
    // A syntax error aborts the parse; its diagnostic is already in the sink.
    let parsed = parser.parse_all();
    if parsed.is_err() || !parser.sink.errors.is_empty() {
        if parser.sink.errors.is_empty() {
            parser
                .sink
                .error(0, src.len(), "malformed expression", "in this expression");
        }
        return Err(parser.sink.errors);
    }
    emit(&parser.nodes, shift, offset, program, out, spans);
    Ok(())
}

/// Collects diagnostics, turning positions in `src` into positions in the whole file.
pub(super) struct Sink {
    offset: usize,
    pub(super) errors: Vec<Diagnostic>,
}

impl Sink {
    fn span(&self, start: usize, end: usize) -> Span {
        Span::new(
            self.offset.saturating_add(start),
            self.offset.saturating_add(end),
        )
    }

    pub(super) fn error(
        &mut self,
        start: usize,
        end: usize,
        message: impl Into<String>,
        label: &str,
    ) {
        let span = self.span(start, end);
        self.errors.push(Diagnostic::new(span, message, label));
    }
}

/// A syntax error has been recorded and the parse cannot go on.
pub(super) struct Abort;

pub(super) type Parsed<T> = Result<T, Abort>;
