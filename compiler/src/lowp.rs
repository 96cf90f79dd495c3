//! lowp eligibility: whether a program may run on the fixed-point engine
//! ([`texshade_vm::exec::lowp`]) and how far its fragment colour may then be from the
//! highp one.
//!
//! The bound is propagated through the scalar IR node by node with the vm's per-op rule
//! ([`Tracked::of_op`], whose proof is in that module's doc), so the compiler and the
//! engine cannot disagree on what an op costs. Extra moves the schedule may add are exact
//! in lowp (a move, raw or at shift 0, copies a value on the grid), so the bound of the IR
//! bounds the bytecode too.
//!
//! A program is refused when no useful bound exists:
//!
//! * a depth value (unbounded, no Q2.13 form);
//! * a comparison or `select` on anything but constants: they are discontinuous, so an
//!   error of one ulp in an operand can flip the result from 0 to 1 (or `a` to `b`).
//!   The bound would hold only away from the decision boundary, which no static check can
//!   promise for arbitrary inputs; we refuse rather than give a conditional bound;
//! * a texture sampled at coordinates an earlier stage computed (a dependent lookup): a
//!   texture is not Lipschitz, so a coordinate error has no bounded effect;
//! * a raw intermediate that might not fit the format's headroom (|x| < 4).

use std::fmt;

use texshade_vm::exec::lowp::Tracked;
use texshade_vm::{Input, ScalarOp};

use crate::scalar::{CoordSource, Operand, ScalarProgram};

/// The guaranteed distance between the lowp and the highp fragment colour, per component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowpBound {
    /// In units of the output colour ([0, 1]); at most 1.
    pub max_abs_error: f32,
}

/// Why a program has no lowp bound.
#[derive(Clone, Debug, PartialEq)]
pub enum Ineligible {
    Depth {
        stage: String,
    },
    Decision {
        stage: String,
        node: u32,
        op: ScalarOp,
    },
    DependentLookup {
        stage: String,
        input: u16,
    },
    Headroom {
        stage: String,
        node: u32,
    },
}

impl fmt::Display for Ineligible {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Ineligible::Depth { stage } => write!(f, "stage `{stage}` reads a depth value"),
            Ineligible::Decision { stage, node, op } => write!(
                f,
                "stage `{stage}` node {node}: `{}` on a rounded value can flip",
                op.name()
            ),
            Ineligible::DependentLookup { stage, input } => write!(
                f,
                "stage `{stage}` input {input}: a texture sampled at computed coordinates"
            ),
            Ineligible::Headroom { stage, node } => write!(
                f,
                "stage `{stage}` node {node}: a raw intermediate may exceed the format"
            ),
        }
    }
}

impl std::error::Error for Ineligible {}

/// The lowp error bound of `scalar`, or why it has none.
pub fn eligible(scalar: &ScalarProgram) -> Result<LowpBound, Ineligible> {
    // Results of the stages run so far, as (stage id, per result per component).
    let mut done: Vec<(Option<texshade_vm::StageId>, Vec<[Tracked; 4]>)> = Vec::new();
    for stage in &scalar.stages {
        let name = || stage.name.clone();
        let mut inputs = Vec::with_capacity(stage.inputs.len());
        for (i, si) in stage.inputs.iter().enumerate() {
            if si.is_depth || matches!(si.input, Input::Depth(_)) {
                return Err(Ineligible::Depth { stage: name() });
            }
            let from_stage = match si.coords {
                Some(CoordSource::Stage { stage: s, index }) => Some(
                    done.iter()
                        .find(|(id, _)| *id == Some(s))
                        .and_then(|(_, r)| r.get(index as usize).copied())
                        .unwrap_or([Tracked::ZERO; 4]),
                ),
                _ => None,
            };
            let t = match (si.input, from_stage) {
                (Input::Texture { .. }, Some(_)) => {
                    return Err(Ineligible::DependentLookup {
                        stage: name(),
                        input: i as u16,
                    })
                }
                // The coordinates themselves, clamped (1-Lipschitz) on the way in.
                (Input::TexCoord(_), Some(r)) => r.map(|t| Tracked {
                    mag: t.mag.min(1.0),
                    err: t.err,
                }),
                _ => [Tracked::INPUT; 4],
            };
            inputs.push(t);
        }
        let mut nodes: Vec<Tracked> = Vec::with_capacity(stage.nodes.len());
        let read = |nodes: &[Tracked], o: Operand| -> Tracked {
            match o {
                Operand::Node(n) => nodes.get(n as usize).copied().unwrap_or(Tracked::ZERO),
                Operand::Input { input, comp } => inputs
                    .get(input as usize)
                    .map_or(Tracked::ZERO, |v| v[comp as usize & 3]),
                Operand::Const(c) => {
                    Tracked::constant(stage.consts.get(c as usize).copied().unwrap_or(0.0))
                }
                Operand::Param { .. } => Tracked::INPUT,
            }
        };
        for (n, node) in stage.nodes.iter().enumerate() {
            let args = node.args.map(|o| read(&nodes, o));
            let arity = node.op.arity();
            let decides = matches!(node.op, ScalarOp::Cmp(_) | ScalarOp::Select);
            if decides && args[..arity].iter().any(|a| a.err > 0.0) {
                return Err(Ineligible::Decision {
                    stage: name(),
                    node: n as u32,
                    op: node.op,
                });
            }
            let t = Tracked::of_op(node.op, node.shift, args);
            if node.shift.is_none() && !t.fits_raw() {
                return Err(Ineligible::Headroom {
                    stage: name(),
                    node: n as u32,
                });
            }
            nodes.push(t);
        }
        let results = stage
            .results
            .iter()
            .map(|r| r.map(|o| o.map_or(Tracked::ZERO, |o| read(&nodes, o))))
            .collect();
        done.push((stage.id, results));
    }
    let colour = done
        .get(scalar.output)
        .and_then(|(_, r)| r.first())
        .copied()
        .unwrap_or([Tracked::ZERO; 4]);
    // The output rule max(clamp(x), 0) is 1-Lipschitz and maps into [0, 1].
    let worst = colour.iter().map(|t| t.err).fold(0.0f64, f64::max).min(1.0);
    Ok(LowpBound {
        max_abs_error: round_up(worst),
    })
}

/// The smallest f32 at least `x` (a bound must not shrink in the conversion).
fn round_up(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) < x {
        f32::from_bits(f.to_bits() + 1)
    } else {
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front;
    use crate::scalarise::lower;
    use texshade_vm::Limits;

    fn bound_of(src: &str) -> Result<LowpBound, Ineligible> {
        let (p, _) = front::parse(src, &Limits::default()).expect("parses");
        let (sp, _) = lower(&p).expect("lowers");
        eligible(&sp)
    }

    #[test]
    fn figure_2_has_a_small_bound() {
        let b = bound_of(include_str!("../../tests/shaders/fig2.tsh")).expect("eligible");
        assert!(b.max_abs_error > 0.0 && b.max_abs_error < 0.01, "{b:?}");
    }

    #[test]
    fn decisions_depths_and_dependent_lookups_are_refused() {
        let cmp = "shader s\n texture a 0\n constant1 0.3\n lt\nend\n";
        assert!(matches!(bound_of(cmp), Err(Ineligible::Decision { .. })));
        let sel = "shader s\n texture a 0\n texture b 0\n texture c 0\n select\nend\n";
        assert!(matches!(bound_of(sel), Err(Ineligible::Decision { .. })));
        let depth = "shader s\n depth 0\n depth 1\n lt\nend\n";
        assert!(matches!(bound_of(depth), Err(Ineligible::Depth { .. })));
        let dep = "shader A\n texture a 0\nend\ntexgen A 1 1\nshader B\n texture b 1\nend\n";
        assert!(matches!(
            bound_of(dep),
            Err(Ineligible::DependentLookup { .. })
        ));
    }

    #[test]
    fn exact_programs_have_zero_bound() {
        // A pass-through of constants on the grid: nothing rounds.
        let b = bound_of("shader s\n constant1 0.5\n constant1 0.25\n add\nend\n");
        assert_eq!(b.map(|b| b.max_abs_error), Ok(0.0));
    }
}
