//! The end of the file: close what is open, resolve the stage names of `texgen` and
//! `output`, and number the textures the way reading the program's `Display` text would.
//!
//! # Invariants of a returned program
//!
//! * Texture ids are numbered depth textures first (in declaration order), then the rest
//!   in order of first use, which is exactly the numbering that parsing the program's
//!   `Display` text gives: `parse(&p.to_string())` equals `p` up to spans.
//! * Every `texgen` and `output` names a stage of the program.
//! * Diagnostics come out sorted by where they start in the source.

use texshade_vm::{Instr, Item, Program, Span, TexGen, TextureKind};

use super::assemble::{Assembler, PendingItem};
use crate::front::diag::Diagnostic;

impl Assembler {
    /// Resolve names and return the program, or every diagnostic in source order.
    pub(crate) fn finish(mut self) -> Result<Program, Vec<Diagnostic>> {
        if let Some(open) = self.open.take() {
            let msg = format!(
                "missing `{}`: shader `{}` is never closed",
                self.spell("end"),
                open.stage.name
            );
            self.error(Diagnostic::new(
                open.stage.span,
                msg,
                "this stage has no end",
            ));
            self.close(open);
        }
        let items = std::mem::take(&mut self.items);
        for item in items {
            match item {
                PendingItem::Stage(id) => self.program.items.push(Item::Stage(id)),
                PendingItem::TexGen {
                    name,
                    name_span,
                    set,
                    count,
                    span,
                } => match self.stage_ids.get(&name).copied() {
                    Some(stage) => self.program.items.push(Item::TexGen(TexGen {
                        stage,
                        set,
                        count,
                        span,
                    })),
                    None => {
                        let msg = format!("texgen of a missing stage `{name}`");
                        self.error(Diagnostic::new(name_span, msg, "no stage has this name"));
                    }
                },
            }
        }
        if let Some((name, span)) = self.output.take() {
            match self.stage_ids.get(&name).copied() {
                Some(id) => self.program.output = Some(id),
                None => {
                    let msg = format!("output of a missing stage `{name}`");
                    self.error(Diagnostic::new(span, msg, "no stage has this name"));
                }
            }
        }
        for (what, n) in [
            ("texture names", self.program.textures.len()),
            ("param names", self.program.params.len()),
        ] {
            if n > u16::MAX as usize + 1 {
                let msg = format!("too many {what}: a program holds at most 65536");
                self.error(Diagnostic::new(Span::default(), msg, "here"));
            }
        }
        if !self.diags.is_empty() {
            self.diags.sort_by_key(|d| d.span.start);
            return Err(self.diags);
        }
        number_depth_textures_first(&mut self.program);
        Ok(self.program)
    }
}

/// Renumber textures as the program's `Display` text would number them on reading:
/// declared depth textures first, then the others in order of first use.
pub(super) fn number_depth_textures_first(program: &mut Program) {
    let n = program.textures.len();
    let kind = |i: usize| program.texture_kinds.get(i).copied().unwrap_or_default();
    let order: Vec<usize> = (0..n)
        .filter(|&i| kind(i) == TextureKind::Depth)
        .chain((0..n).filter(|&i| kind(i) != TextureKind::Depth))
        .collect();
    if order.iter().enumerate().all(|(new, &old)| new == old) {
        return;
    }
    let mut new_of_old = vec![0u16; n];
    for (new, &old) in order.iter().enumerate() {
        new_of_old[old] = new as u16;
    }
    program.textures = order.iter().map(|&i| program.textures[i].clone()).collect();
    program.texture_kinds = order.iter().map(|&i| kind(i)).collect();
    for stage in &mut program.stages {
        for instr in &mut stage.instrs {
            if let Instr::Texture { tex, .. } = instr {
                tex.0 = new_of_old.get(tex.0 as usize).copied().unwrap_or(tex.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::parse;

    #[test]
    fn depth_textures_are_numbered_first() {
        let p = parse("shader s\n texture a 0\n texture d 0\n lt\nend\ndepth_texture d\n").unwrap();
        assert_eq!(p.textures, ["d", "a"]);
        let again = parse(&p.to_string()).unwrap();
        assert_eq!(again.textures, p.textures);
        assert_eq!(again.stages[0].instrs, p.stages[0].instrs);
    }
}
