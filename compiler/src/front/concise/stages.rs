//! Stage structure and the statements between stages: `shader` / `end` (`BeginShader` /
//! `EndShader` in the paper's form), `texgen`, `depth_texture` and `output`.
//!
//! # Invariants
//!
//! * At most one stage is open; a `shader` inside an open stage closes it (after the
//!   error), so one missing `end` does not cascade.
//! * A stage whose name is bad or already taken is read (its body is checked) but never
//!   added to the program.
//! * `texgen` and `output` keep the stage's name: it is resolved when the whole file has
//!   been read, so either may name a stage defined later.

use texshade_vm::{Shift, Span, Stage, StageId};

use super::args::{parse_arg, parse_unsigned, ArgKind, ArgValue, Dialect};
use super::assemble::{Assembler, OpenStage, PendingItem};
use super::lex::{is_name, Arg};
use crate::front::diag::Diagnostic;

impl Assembler {
    /// `shader NAME` / `BeginShader(NAME)`; `span` is the whole statement.
    pub(crate) fn begin(&mut self, name: String, span: Span) {
        if let Some(open) = self.open.take() {
            let msg = format!(
                "`{}` inside shader `{}`: a stage must be closed with `{}` first",
                self.spell("shader"),
                open.stage.name,
                self.spell("end")
            );
            self.error(Diagnostic::new(span, msg, "previous stage still open"));
            self.close(open);
        }
        let mut keep = !name.is_empty();
        if keep && self.stage_named(&name) {
            let msg = format!("duplicate stage name `{name}`: it is defined twice");
            self.error(Diagnostic::new(span, msg, "defined again here"));
            keep = false;
        }
        self.open = Some(OpenStage {
            stage: Stage {
                name,
                span,
                instrs: Vec::new(),
                spans: Vec::new(),
            },
            shift: Shift::ZERO,
            keep,
        });
    }

    fn stage_named(&self, name: &str) -> bool {
        self.stage_ids.contains_key(name)
            || self
                .open
                .as_ref()
                .is_some_and(|o| o.keep && o.stage.name == name)
    }

    /// `end` / `EndShader()`.
    pub(crate) fn end(&mut self, span: Span) {
        match self.open.take() {
            Some(open) => self.close(open),
            None => {
                let msg = format!("`{}` outside a shader", self.spell("end"));
                self.error(Diagnostic::new(span, msg, "no stage is open"));
            }
        }
    }

    pub(super) fn close(&mut self, open: OpenStage) {
        if !open.keep {
            return;
        }
        if self.program.stages.len() > u16::MAX as usize {
            // One error for all of them: 70,000 stages are not 4,464 mistakes.
            self.stages_over += 1;
            if self.stages_over == 1 {
                self.too_many_stages_at = self.diags.len();
                let msg = "too many stages: a program holds at most 65536";
                self.error(Diagnostic::new(open.stage.span, msg, "one stage too many"));
            } else {
                let label = format!("{} stages too many, from here on", self.stages_over);
                self.diags[self.too_many_stages_at].label = label;
            }
            return;
        }
        let id = StageId(self.program.stages.len() as u16);
        self.stage_ids.insert(open.stage.name.clone(), id);
        self.program.stages.push(open.stage);
        self.items.push(PendingItem::Stage(id));
    }

    /// Reports a top-level statement met inside a stage; true if it was one.
    fn refuse_inside_stage(&mut self, mnemonic: &str, span: Span) -> bool {
        let Some(open) = &self.open else {
            return false;
        };
        let msg = format!(
            "`{}` inside shader `{}`: it belongs between stages",
            self.spell(mnemonic),
            open.stage.name
        );
        self.error(Diagnostic::new(span, msg, "not allowed in a stage"));
        true
    }

    /// `texgen STAGE K N`; the stage name is resolved when the whole file is read.
    pub(crate) fn texgen(&mut self, stage: &Arg<'_>, set: &Arg<'_>, count: &Arg<'_>, span: Span) {
        if self.refuse_inside_stage("texgen", span) {
            return;
        }
        let name = self.stage_name_arg("texgen", stage);
        let set_v = parse_arg(ArgKind::Set, set, self.dialect);
        let count_v = parse_unsigned(count.text).filter(|_| !count.quoted);
        if set_v.is_none() {
            self.bad_arg("texgen", set, ArgKind::Set.expected(self.dialect));
        }
        if count_v.is_none() {
            self.bad_arg("texgen", count, "a count (an unsigned 32-bit integer)");
        }
        if let (Some(name), Some(ArgValue::Index(set)), Some(count)) = (name, set_v, count_v) {
            self.items.push(PendingItem::TexGen {
                name,
                name_span: stage.span,
                set,
                count,
                span,
            });
        }
    }

    /// A stage name argument; the paper's numeric ids are normalised ("01" is "1").
    pub(crate) fn stage_name_arg(&mut self, mnemonic: &str, arg: &Arg<'_>) -> Option<String> {
        let name = if arg.quoted || !is_name(arg.text) {
            None
        } else if self.dialect == Dialect::Paper
            && arg.text.starts_with(|c: char| c.is_ascii_digit())
        {
            parse_unsigned(arg.text).map(|n| n.to_string())
        } else {
            Some(arg.text.to_string())
        };
        if name.is_none() {
            self.bad_arg(
                mnemonic,
                arg,
                "a stage name (an identifier or an unsigned integer)",
            );
        }
        name
    }

    /// `depth_texture NAME`: a declaration for the whole program.
    pub(crate) fn depth_texture(&mut self, name: &Arg<'_>) {
        if self.refuse_inside_stage("depth_texture", name.span) {
            return;
        }
        match parse_arg(ArgKind::Texture, name, self.dialect) {
            Some(ArgValue::Name(n)) => {
                self.program.declare_depth_texture(&n);
            }
            _ => self.bad_arg(
                "depth_texture",
                name,
                ArgKind::Texture.expected(self.dialect),
            ),
        }
    }

    /// `output NAME`: the stage whose result is the fragment colour.
    pub(crate) fn output(&mut self, name: &Arg<'_>, span: Span) {
        if self.refuse_inside_stage("output", span) {
            return;
        }
        if self.output.is_some() {
            let msg = format!(
                "`{}` given twice: a program has one output",
                self.spell("output")
            );
            self.error(Diagnostic::new(span, msg, "second output"));
            return;
        }
        if let Some(n) = self.stage_name_arg("output", name) {
            self.output = Some((n, name.span));
        }
    }
}
