//! The concise text form of SPEC section 2, and the assembler both text front ends share.
//!
//! ```text
//! depth_texture shadow      # our extension: `texture shadow K` pushes a depth
//! shader fig2
//!   texture a 0
//!   constant1 -0.5
//!   expr "a(0) * E0"
//! end
//! texgen fig2 2 1           # may name a stage defined later (then `check` reports it)
//! output fig2
//! ```
//!
//! One instruction per line, whitespace-separated tokens, `#` to the end of the line
//! outside a string. Every error is collected and parsing resumes at the next line, so
//! one file shows all its mistakes at once.
//!
//! The `Assembler` turns "an instruction named M with these argument tokens" into
//! typed [`Instr`](texshade_vm::Instr)s and stages; the paper's listing
//! ([`super::paper`]) lexes its own syntax and drives the same assembler, so both forms
//! share one instruction table, one set of argument rules and one set of messages.
//!
//! The parts, in the order the text flows through them:
//!
//! * `lex`: a line into word and string tokens.
//! * this file: the concise statements, each handed to the assembler.
//! * `args`: the instruction table, argument rules and the `Instr` each builds.
//! * `assemble`: the `Assembler` and the instructions of a stage (`expr` included).
//! * `stages`: `shader`/`end` and the statements between stages.
//! * `resolve`: the end of the file, where names are resolved and textures numbered.
//! * `suggest`: "did you mean" for a misspelt instruction.
//!
//! # Invariants of a returned program
//!
//! * Texture ids are numbered depth textures first (in declaration order), then the rest
//!   in order of first use, which is exactly the numbering that parsing the program's
//!   `Display` text gives: `parse(&p.to_string())` equals `p` up to spans.
//! * Every `texgen` and `output` names a stage of the program (it may come later in the
//!   file; [`texshade_vm::check()`] reports a `texgen` that reads a stage not yet run).

mod args;
mod assemble;
mod lex;
mod resolve;
mod stages;
mod suggest;

// What the paper's listing shares with this form.
pub(crate) use args::{stage_mnemonics, Dialect};
pub(crate) use assemble::Assembler;
pub(crate) use lex::Arg;
pub(crate) use suggest::suggest;

use texshade_vm::{Program, Span};

use super::diag::Diagnostic;
use lex::{is_name, tokenize};

/// Parse `src` (no static checks: see [`super::parse`]).
pub fn parse(src: &str) -> Result<Program, Vec<Diagnostic>> {
    let src = &*super::text::lexable(src);
    let mut asm = Assembler::new(Dialect::Concise);
    let mut offset = 0;
    for line in src.split('\n') {
        parse_line(&mut asm, src, line, offset);
        offset += line.len() + 1;
    }
    asm.finish()
}

fn parse_line(asm: &mut Assembler, src: &str, line: &str, base: usize) {
    let toks = match tokenize(line, base) {
        Ok(t) => t,
        Err(d) => return asm.error(d),
    };
    let Some((head, args)) = toks.split_first() else {
        return;
    };
    let span = Span::new(
        head.span.start as usize,
        toks[toks.len() - 1].span.end as usize,
    );
    if head.quoted {
        let msg = format!(
            "expected an instruction, found the string \"{}\"",
            head.text
        );
        return asm.error(Diagnostic::new(head.span, msg, "not an instruction"));
    }
    match head.text {
        "shader" => {
            if let Some(name) = asm.one_arg("shader", span, args) {
                if is_name(name.text) && !name.quoted {
                    asm.begin(name.text.to_string(), span);
                } else {
                    asm.bad_arg(
                        "shader",
                        &name,
                        "a stage name (an identifier or an unsigned integer)",
                    );
                    // Still open a stage so that its body and `end` do not cascade.
                    asm.begin(String::new(), span);
                }
            }
        }
        "end" => {
            if let Some(extra) = args.first() {
                asm.too_many("end", 0, extra);
            }
            asm.end(span);
        }
        "texgen" => {
            if let Some([stage, set, count]) = asm.n_args::<3>("texgen", span, args) {
                asm.texgen(&stage, &set, &count, span);
            }
        }
        "depth_texture" => {
            if let Some(name) = asm.one_arg("depth_texture", span, args) {
                asm.depth_texture(&name);
            }
        }
        "output" => {
            if let Some(name) = asm.one_arg("output", span, args) {
                asm.output(&name, span);
            }
        }
        "expr" => {
            if let Some(text) = asm.one_arg("expr", span, args) {
                if text.quoted {
                    // The token's text is the inside of the quotes; it starts one byte
                    // after the opening quote.
                    let inner = text.span.start as usize + 1;
                    let inner_text = src.get(inner..inner + text.text.len()).unwrap_or("");
                    asm.expr(inner_text, inner, span);
                } else {
                    asm.bad_arg("expr", &text, "a quoted expression such as \"a(0) * E0\"");
                }
            }
        }
        name => {
            asm.instr(name, head, args, span);
        }
    }
}
