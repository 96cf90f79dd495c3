//! Warnings: things a valid program does that are probably not what its author meant.
//!
//! A warning never changes what a program means or whether it is valid: [`check`] returns
//! them in [`ProgramInfo::warnings`] beside a program that passed, and every engine runs it
//! exactly as it would without them.
//!
//! The one warning today is a constant outside [-1, 1]. SPEC section 1 makes every access
//! op push `clamp(v)`, so `constant1 1.5` pushes 1: well defined, and silent until this
//! warning. It once hid a real bug (a Newton step of `bump-reflect.tsh` written with 1.5
//! reflected about n'/2 and came out ten times further from the reference).
//!
//! [`check`]: crate::check::check
//! [`ProgramInfo::warnings`]: crate::check::ProgramInfo::warnings

use std::fmt;

use crate::program::{Instr, Item, Program, Span, COMPONENTS};
use crate::value::clamp;

/// One warning, at the span of the instruction it is about.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckWarning {
    pub span: Span,
    pub kind: CheckWarningKind,
}

#[derive(Clone, Debug, PartialEq)]
pub enum CheckWarningKind {
    /// A `constant1/3/4` with components outside [-1, 1], which the push clamps.
    ConstantOutOfRange {
        /// 1, 3 or 4: how the constant was written.
        arity: u8,
        /// The components outside [-1, 1]: index (0 = r) and the written value.
        components: Vec<(usize, f32)>,
    },
}

impl CheckWarningKind {
    /// A short label for under the caret.
    pub fn label(&self) -> &'static str {
        match self {
            CheckWarningKind::ConstantOutOfRange { components, .. } if components.len() > 1 => {
                "these components are clamped when pushed"
            }
            CheckWarningKind::ConstantOutOfRange { .. } => "clamped when pushed",
        }
    }
}

/// A number as a reader would write it: `1.5`, `2`, `-3`, `1e30`.
struct Shown(f32);

impl fmt::Display for Shown {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.abs() >= 1e6 {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

impl fmt::Display for CheckWarningKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckWarningKind::ConstantOutOfRange { arity, components } => {
                let name = |i: usize| COMPONENTS.get(i).copied().unwrap_or('?');
                match components.as_slice() {
                    [(_, v)] if *arity == 1 => write!(
                        f,
                        "constant {} is outside [-1, 1] and clamps to {}",
                        Shown(*v),
                        Shown(clamp(*v))
                    ),
                    [(i, v)] => write!(
                        f,
                        "constant{arity} component {} = {} is outside [-1, 1] and clamps to {}",
                        name(*i),
                        Shown(*v),
                        Shown(clamp(*v))
                    ),
                    many => {
                        let written: Vec<String> = many
                            .iter()
                            .map(|(i, v)| format!("{} = {}", name(*i), Shown(*v)))
                            .collect();
                        let clamped: Vec<String> = many
                            .iter()
                            .map(|(_, v)| Shown(clamp(*v)).to_string())
                            .collect();
                        write!(
                            f,
                            "constant{arity} components {} are outside [-1, 1] and clamp to {}",
                            written.join(", "),
                            clamped.join(", ")
                        )
                    }
                }
            }
        }
    }
}

impl fmt::Display for CheckWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.kind.fmt(f)
    }
}

/// Every warning of `program`, in source order.
pub(crate) fn warnings(program: &Program) -> Vec<CheckWarning> {
    let mut out = Vec::new();
    for item in &program.items {
        let Item::Stage(id) = item else { continue };
        let stage = program.stage(*id);
        for (i, instr) in stage.instrs.iter().enumerate() {
            let Instr::Constant { value, arity } = instr else {
                continue;
            };
            // constant1 repeats its one value and constant3's alpha is the 1 it adds.
            let written = match arity {
                1 => 1,
                3 => 3,
                _ => 4,
            };
            let components: Vec<(usize, f32)> = value[..written]
                .iter()
                .copied()
                .enumerate()
                .filter(|&(_, v)| !(-1.0..=1.0).contains(&v))
                .collect();
            if components.is_empty() {
                continue;
            }
            out.push(CheckWarning {
                span: stage.spans.get(i).copied().unwrap_or(stage.span),
                kind: CheckWarningKind::ConstantOutOfRange {
                    arity: *arity,
                    components,
                },
            });
        }
    }
    out.sort_by_key(|w| w.span.start);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::program::Stage;

    fn program(instrs: Vec<Instr>) -> Program {
        let mut p = Program::new();
        let n = instrs.len();
        p.stages.push(Stage {
            name: "s".into(),
            span: Span::new(0, 1),
            instrs,
            spans: (0..n).map(|i| Span::new(10 * i, 10 * i + 5)).collect(),
        });
        p.items.push(Item::Stage(crate::program::StageId(0)));
        p
    }

    fn messages(instrs: Vec<Instr>) -> Vec<(Span, String)> {
        warnings(&program(instrs))
            .iter()
            .map(|w| (w.span, w.to_string()))
            .collect()
    }

    #[test]
    fn in_range_constants_are_quiet() {
        let quiet = vec![
            Instr::constant1(1.0),
            Instr::constant1(-1.0),
            Instr::constant3(0.5, -0.25, 1.0),
            Instr::constant4(-1.0, 0.0, 1.0, 0.75),
        ];
        assert!(messages(quiet).is_empty());
    }

    #[test]
    fn each_form_names_what_clamps() {
        let got = messages(vec![
            Instr::Color,
            Instr::constant1(1.5),
            Instr::constant3(0.5, 2.0, 0.0),
            Instr::constant4(-3.0, 0.0, 0.0, 1e30),
            Instr::constant1(f32::NAN),
        ]);
        let want = [
            (10, "constant 1.5 is outside [-1, 1] and clamps to 1"),
            (
                20,
                "constant3 component g = 2 is outside [-1, 1] and clamps to 1",
            ),
            (
                30,
                "constant4 components r = -3, a = 1e30 are outside [-1, 1] and clamp to -1, 1",
            ),
            (40, "constant NaN is outside [-1, 1] and clamps to 0"),
        ];
        assert_eq!(got.len(), want.len(), "{got:?}");
        for ((span, msg), (start, text)) in got.iter().zip(want) {
            assert_eq!((span.start as usize, msg.as_str()), (start, text));
        }
    }
}
