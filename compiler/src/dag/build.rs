//! Symbolic execution of a checked stack program into DAG stages.

use std::collections::HashMap;
use std::fmt;

use texshade_vm::{Input, Instr, Item, Op, Program, Shift, TextureKind, Value};

use super::{CoordSource, Dag, DagStage, Node, NodeId};

/// A misuse that [`texshade_vm::check()`] rules out; building never panics on it.
#[derive(Clone, Debug, PartialEq)]
pub enum DagError {
    NoStages,
    StackUnderflow { stage: String, instr: usize },
    DepthMisuse { stage: String, instr: usize },
    EmptyResult { stage: String },
    TexGenUnderflow { stage: String },
}

impl fmt::Display for DagError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DagError::NoStages => write!(f, "the program has no stage"),
            DagError::StackUnderflow { stage, instr } => {
                write!(f, "stack underflow in stage `{stage}` at instruction {instr}")
            }
            DagError::DepthMisuse { stage, instr } => write!(
                f,
                "depth value used outside a depth comparison in stage `{stage}` at instruction {instr}"
            ),
            DagError::EmptyResult { stage } => write!(f, "stage `{stage}` leaves an empty stack"),
            DagError::TexGenUnderflow { stage } => {
                write!(f, "texgen takes more entries than stage `{stage}` leaves")
            }
        }
    }
}

impl std::error::Error for DagError {}

/// Build the DAG of a program that passed [`texshade_vm::check()`]. Stages that do not
/// reach the output are dropped; dead nodes inside a stage are left for the optimiser.
pub fn build(program: &Program) -> Result<Dag, DagError> {
    let output = program.output_stage().ok_or(DagError::NoStages)?;
    let mut stages: Vec<DagStage> = Vec::new();
    // Final stack depth of each built stage, for checking texgen counts.
    let mut depths: HashMap<u16, usize> = HashMap::new();
    // Coordinate sets rebound by texgen so far.
    let mut bound: HashMap<u32, CoordSource> = HashMap::new();
    for item in &program.items {
        match item {
            Item::Stage(id) => {
                let stage = build_stage(program, *id, &bound)?;
                depths.insert(id.0, stage.results.len());
                stages.push(stage);
            }
            Item::TexGen(tg) => {
                let name = || DagError::TexGenUnderflow {
                    stage: program
                        .stages
                        .get(tg.stage.0 as usize)
                        .map_or(String::new(), |s| s.name.clone()),
                };
                let depth = *depths.get(&tg.stage.0).ok_or_else(name)?;
                if tg.count as usize > depth {
                    return Err(name());
                }
                for i in 0..tg.count {
                    bound.insert(
                        tg.set.saturating_add(i),
                        CoordSource::Stage {
                            stage: tg.stage,
                            index: i,
                        },
                    );
                }
            }
        }
    }
    let mut dag = Dag {
        output: stages
            .iter()
            .position(|s| s.id == output)
            .ok_or(DagError::NoStages)?,
        stages,
        textures: program.textures.clone(),
        params: program.params.clone(),
    };
    dag.prune_stages();
    Ok(dag)
}

fn build_stage(
    program: &Program,
    id: texshade_vm::StageId,
    bound: &HashMap<u32, CoordSource>,
) -> Result<DagStage, DagError> {
    let src = program
        .stages
        .get(id.0 as usize)
        .ok_or(DagError::NoStages)?;
    let mut dag = DagStage::new(id, &src.name);
    let mut stack: Vec<NodeId> = Vec::with_capacity(16);
    let mut shift = Shift::ZERO;
    let mut base_light = 0u32;
    let mut base_param = 0u32;
    let coords = |set: u32| {
        Some(
            bound
                .get(&set)
                .copied()
                .unwrap_or(CoordSource::Interpolated(set)),
        )
    };

    for (i, instr) in src.instrs.iter().enumerate() {
        let underflow = || DagError::StackUnderflow {
            stage: src.name.clone(),
            instr: i,
        };
        let misuse = || DagError::DepthMisuse {
            stage: src.name.clone(),
            instr: i,
        };
        let pushed = match *instr {
            Instr::BaseLight(l) => {
                base_light = l;
                None
            }
            Instr::BaseParam(k) => {
                base_param = k;
                None
            }
            Instr::Shift(s) => {
                shift = s;
                None
            }
            Instr::Texture { tex, set } => {
                let set = base_param.saturating_add(set);
                Some(dag.add(Node::Input {
                    input: Input::Texture { tex, set },
                    coords: coords(set),
                    depth: program.texture_kind(tex) == TextureKind::Depth,
                }))
            }
            Instr::TexCoord(k) => {
                let set = base_param.saturating_add(k);
                Some(dag.add(Node::Input {
                    input: Input::TexCoord(set),
                    coords: coords(set),
                    depth: false,
                }))
            }
            Instr::Depth(k) => {
                let set = base_param.saturating_add(k);
                Some(dag.add(Node::Input {
                    input: Input::Depth(set),
                    coords: coords(set),
                    depth: true,
                }))
            }
            Instr::Lighting(l) => Some(dag.add(Node::Input {
                input: Input::Lighting(base_light.saturating_add(l)),
                coords: None,
                depth: false,
            })),
            Instr::Color => Some(dag.add(Node::Input {
                input: Input::Color,
                coords: None,
                depth: false,
            })),
            Instr::Param(p) => Some(dag.add(Node::Param(p))),
            Instr::Constant { value, .. } => Some(dag.add(Node::constant(Value(value).clamped()))),
            Instr::Dup => Some(*stack.last().ok_or_else(underflow)?),
            Instr::Pop => {
                stack.pop().ok_or_else(underflow)?;
                None
            }
            Instr::Swap => {
                let n = stack.len();
                if n < 2 {
                    return Err(underflow());
                }
                stack.swap(n - 1, n - 2);
                None
            }
            Instr::Pick(n) => {
                let j = stack
                    .len()
                    .checked_sub(1 + n as usize)
                    .ok_or_else(underflow)?;
                Some(stack[j])
            }
            Instr::Roll(n) => {
                let j = stack
                    .len()
                    .checked_sub(1 + n as usize)
                    .ok_or_else(underflow)?;
                Some(stack.remove(j))
            }
            Instr::Swizzle(pattern) => {
                let arg = stack.pop().ok_or_else(underflow)?;
                if dag.node(arg).is_depth() {
                    return Err(misuse());
                }
                Some(dag.add(Node::Swizzle { pattern, arg }))
            }
            Instr::Mask(mask) => {
                let b = stack.pop().ok_or_else(underflow)?;
                let a = stack.pop().ok_or_else(underflow)?;
                if dag.node(a).is_depth() || dag.node(b).is_depth() {
                    return Err(misuse());
                }
                Some(dag.add(Node::Mask { mask, args: [a, b] }))
            }
            Instr::Op(op) => {
                let n = op.arity();
                let at = stack.len().checked_sub(n).ok_or_else(underflow)?;
                let operands = stack.split_off(at);
                let depths = operands.iter().filter(|&&a| dag.node(a).is_depth()).count();
                let ok = match op {
                    Op::Cmp(_) => depths == 0 || depths == 2,
                    _ => depths == 0,
                };
                if !ok {
                    return Err(misuse());
                }
                let mut args = [operands[0]; 3];
                args[..n].copy_from_slice(&operands);
                Some(dag.add(Node::Op { op, shift, args }))
            }
        };
        stack.extend(pushed);
    }
    if stack.is_empty() {
        return Err(DagError::EmptyResult {
            stage: src.name.clone(),
        });
    }
    dag.results = stack.iter().rev().map(|&n| Some(n)).collect();
    Ok(dag)
}
