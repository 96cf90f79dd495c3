//! The [`Assembler`]: "an instruction named M with these argument tokens" into typed
//! [`Instr`]s appended to the open stage, with every mistake collected as a diagnostic.
//! The statements between stages are in [`super::stages`], the end of the file in
//! [`super::resolve`].
//!
//! # Invariants
//!
//! * Instructions are appended only while a stage is open, each with exactly one span.
//! * An instruction with any bad argument is not appended; its diagnostics are.
//! * `OpenStage::shift` is the shift state at the end of the open stage so far, which is
//!   the surrounding state an `expr` compiles under.

use std::collections::HashMap;

use texshade_vm::{Instr, Program, Shift, Span, Stage, StageId};

use super::args::{build, parse_arg, signature, stage_mnemonics, Dialect, TOP_LEVEL};
use super::lex::Arg;
use super::suggest::suggest;
use crate::front::diag::Diagnostic;

/// A stage being read.
pub(super) struct OpenStage {
    pub(super) stage: Stage,
    pub(super) shift: Shift,
    /// Whether the stage is kept (a duplicate or badly named stage is read and dropped).
    pub(super) keep: bool,
}

pub(super) enum PendingItem {
    Stage(StageId),
    TexGen {
        name: String,
        name_span: Span,
        set: u32,
        count: u32,
        span: Span,
    },
}

/// Builds a [`Program`] from instructions named by text, collecting diagnostics.
pub(crate) struct Assembler {
    pub(super) dialect: Dialect,
    pub(super) program: Program,
    pub(super) items: Vec<PendingItem>,
    pub(super) open: Option<OpenStage>,
    pub(super) output: Option<(String, Span)>,
    pub(super) diags: Vec<Diagnostic>,
    /// The program's stages by name, so a file of many stages is read in linear time.
    pub(super) stage_ids: HashMap<String, StageId>,
    /// Stages past the program's limit: the first is an error (`too_many_stages_at` in
    /// `diags`), the rest only counted in its label.
    pub(super) stages_over: usize,
    pub(super) too_many_stages_at: usize,
}

impl Assembler {
    pub(crate) fn new(dialect: Dialect) -> Assembler {
        Assembler {
            dialect,
            program: Program::new(),
            items: Vec::new(),
            open: None,
            output: None,
            diags: Vec::new(),
            stage_ids: HashMap::new(),
            stages_over: 0,
            too_many_stages_at: 0,
        }
    }

    pub(crate) fn error(&mut self, d: Diagnostic) {
        self.diags.push(d);
    }

    /// How the current form spells an instruction (for messages).
    pub(super) fn spell(&self, mnemonic: &str) -> String {
        match self.dialect {
            Dialect::Concise => mnemonic.to_string(),
            Dialect::Paper => crate::front::paper::call_name(mnemonic),
        }
    }

    pub(crate) fn bad_arg(&mut self, mnemonic: &str, arg: &Arg<'_>, expected: &str) {
        let shown = if arg.quoted {
            format!("\"{}\"", arg.text)
        } else {
            format!("`{}`", arg.text)
        };
        let msg = format!(
            "bad argument {shown} to `{}`: expected {expected}",
            self.spell(mnemonic)
        );
        self.error(Diagnostic::new(
            arg.span,
            msg,
            format!("expected {expected}"),
        ));
    }

    pub(crate) fn too_many(&mut self, mnemonic: &str, wanted: usize, extra: &Arg<'_>) {
        let msg = format!(
            "too many arguments: `{}` takes {}",
            self.spell(mnemonic),
            count_text(wanted)
        );
        self.error(Diagnostic::new(extra.span, msg, "unexpected argument"));
    }

    fn too_few(&mut self, mnemonic: &str, wanted: usize, found: usize, span: Span) {
        let msg = format!(
            "too few arguments: `{}` takes {}, found {found}",
            self.spell(mnemonic),
            count_text(wanted)
        );
        self.error(Diagnostic::new(
            span,
            msg,
            format!("expected {}", count_text(wanted)),
        ));
    }

    /// Exactly `N` arguments, or a diagnostic.
    pub(crate) fn n_args<'a, const N: usize>(
        &mut self,
        mnemonic: &str,
        span: Span,
        args: &[Arg<'a>],
    ) -> Option<[Arg<'a>; N]> {
        if args.len() > N {
            self.too_many(mnemonic, N, &args[N]);
            return None;
        }
        match <[Arg<'a>; N]>::try_from(args) {
            Ok(a) => Some(a),
            Err(_) => {
                self.too_few(mnemonic, N, args.len(), span);
                None
            }
        }
    }

    pub(crate) fn one_arg<'a>(
        &mut self,
        mnemonic: &str,
        span: Span,
        args: &[Arg<'a>],
    ) -> Option<Arg<'a>> {
        self.n_args::<1>(mnemonic, span, args).map(|[a]| a)
    }

    /// A stage instruction named `mnemonic` (never `expr`), or an error saying why not.
    pub(crate) fn instr(&mut self, mnemonic: &str, head: &Arg<'_>, args: &[Arg<'_>], span: Span) {
        let Some(sig) = signature(mnemonic) else {
            return self.unknown(mnemonic, head);
        };
        if self.open.is_none() {
            let msg = format!("`{}` outside a shader", self.spell(mnemonic));
            let label = format!(
                "instructions go between `{}` and `{}`",
                self.spell("shader"),
                self.spell("end")
            );
            return self.error(Diagnostic::new(span, msg, label));
        }
        if args.len() > sig.len() {
            return self.too_many(mnemonic, sig.len(), &args[sig.len()]);
        }
        if args.len() < sig.len() {
            return self.too_few(mnemonic, sig.len(), args.len(), span);
        }
        let mut values = Vec::with_capacity(sig.len());
        for (kind, arg) in sig.iter().zip(args) {
            match parse_arg(*kind, arg, self.dialect) {
                Some(v) => values.push(v),
                None => self.bad_arg(mnemonic, arg, kind.expected(self.dialect)),
            }
        }
        if values.len() != sig.len() {
            return;
        }
        if let Some(instr) = build(mnemonic, values, &mut self.program) {
            self.push(instr, span);
        }
    }

    fn push(&mut self, instr: Instr, span: Span) {
        if let Some(open) = &mut self.open {
            if let Instr::Shift(s) = instr {
                open.shift = s;
            }
            open.stage.instrs.push(instr);
            open.stage.spans.push(span);
        }
    }

    fn unknown(&mut self, mnemonic: &str, head: &Arg<'_>) {
        let msg = format!("unknown instruction `{}`", head.text);
        let label = match self.dialect {
            Dialect::Concise => suggest(mnemonic, stage_mnemonics().chain(TOP_LEVEL)),
            Dialect::Paper => None,
        }
        .map_or_else(
            || "not an instruction".to_string(),
            |s| format!("did you mean `{s}`?"),
        );
        self.error(Diagnostic::new(head.span, msg, label));
    }

    /// `expr "..."`: `inner` is the text between the quotes, starting at byte `offset`.
    pub(crate) fn expr(&mut self, inner: &str, offset: usize, span: Span) {
        let Some(open) = &mut self.open else {
            let msg = format!("`{}` outside a shader", self.spell("expr"));
            return self.error(Diagnostic::new(span, msg, "not in a stage"));
        };
        let mut instrs = Vec::new();
        let mut spans = Vec::new();
        match crate::front::expr::compile(
            inner,
            offset,
            open.shift,
            &mut self.program,
            &mut instrs,
            &mut spans,
        ) {
            Ok(()) => {
                // Keep one span per instruction whatever the infix compiler returned.
                spans.resize(instrs.len(), span);
                open.stage.instrs.extend(instrs);
                open.stage.spans.extend(spans);
            }
            Err(diags) => self.diags.extend(diags),
        }
    }
}

pub(super) fn count_text(n: usize) -> String {
    match n {
        0 => "no arguments".to_string(),
        1 => "1 argument".to_string(),
        n => format!("{n} arguments"),
    }
}
