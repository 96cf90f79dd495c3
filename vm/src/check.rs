//! Static checks: everything that can be known about a program before it runs.
//!
//! [`check`] simulates the stack symbolically (depth and the kind of each entry), resolves
//! `base_light`/`base_param` to absolute indices, and collects every error it finds,
//! recovering after each so that one mistake does not hide the next. A program that
//! passes may be run by any engine: no underflow, no depth value outside a depth
//! comparison, every `texgen` reading a finished earlier stage, every result a colour.

use std::collections::HashSet;
use std::fmt;

use crate::ops::Op;
use crate::program::{Instr, Item, Program, Span, StageId, TexId, TextureKind};
use crate::warning::{warnings, CheckWarning};

/// Limits the checks enforce; the stack depth comes from the machine description.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Deepest stack a program may build (SPEC section 3: 16 entries by default).
    pub stack_depth: usize,
    /// Coordinate sets are numbered 0..coord_sets.
    pub coord_sets: u32,
    /// Lights are numbered 0..lights.
    pub lights: u32,
}

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            stack_depth: 16,
            coord_sets: 32,
            lights: 32,
        }
    }
}

/// One distinct input a stage reads over the machine's input bus (constants and params
/// are not inputs: they are loaded when the shader is bound). Indices are absolute.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Input {
    Texture { tex: TexId, set: u32 },
    TexCoord(u32),
    Depth(u32),
    Lighting(u32),
    Color,
}

#[derive(Clone, Debug, PartialEq)]
pub enum CheckErrorKind {
    NoStages,
    StackUnderflow {
        op: String,
        needed: usize,
        available: usize,
    },
    StackTooDeep {
        depth: usize,
        limit: usize,
    },
    DepthInArithmetic {
        op: String,
    },
    DepthComparedWithColor,
    IndexOutOfRange {
        what: &'static str,
        index: u64,
        limit: u32,
    },
    EmptyResult {
        stage: String,
    },
    DepthResult {
        stage: String,
    },
    TexGenCycle {
        stage: String,
    },
    TexGenUnderflow {
        stage: String,
        needed: u32,
        available: usize,
    },
    TexGenDepth {
        stage: String,
    },
}

impl fmt::Display for CheckErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use CheckErrorKind::*;
        match self {
            NoStages => write!(f, "the program has no shader stage"),
            StackUnderflow {
                op,
                needed,
                available,
            } => write!(
                f,
                "stack underflow: `{op}` needs {needed} entr{} but the stack holds {available}",
                if *needed == 1 { "y" } else { "ies" }
            ),
            StackTooDeep { depth, limit } => write!(
                f,
                "stack deeper than the machine allows: {depth} entries, the limit is {limit}"
            ),
            DepthInArithmetic { op } => write!(
                f,
                "depth value used in `{op}`: a depth may only be compared with another depth"
            ),
            DepthComparedWithColor => write!(
                f,
                "depth value compared with a colour: a depth may only be compared with another depth"
            ),
            IndexOutOfRange { what, index, limit } => {
                write!(f, "{what} {index} out of range: the limit is {limit}")
            }
            EmptyResult { stage } => {
                write!(f, "empty result stack: stage `{stage}` ends with nothing on the stack")
            }
            DepthResult { stage } => write!(
                f,
                "stage `{stage}` ends with a depth value on top: a result must be a colour"
            ),
            TexGenCycle { stage } => write!(
                f,
                "cycle of texgen: stage `{stage}` has not run yet here, so it would feed itself"
            ),
            TexGenUnderflow {
                stage,
                needed,
                available,
            } => write!(
                f,
                "texgen takes {needed} entr{} of stage `{stage}`, whose final stack holds {available}",
                if *needed == 1 { "y" } else { "ies" }
            ),
            TexGenDepth { stage } => write!(
                f,
                "texgen of a depth value: stage `{stage}` leaves a depth where a coordinate is taken"
            ),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct CheckError {
    pub span: Span,
    pub kind: CheckErrorKind,
}

impl fmt::Display for CheckError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.kind.fmt(f)
    }
}

impl std::error::Error for CheckError {}

/// What the checks learned about one stage.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct StageInfo {
    pub max_depth: usize,
    /// Kinds of the final stack, bottom first (`true` = depth).
    pub final_stack: Vec<bool>,
    /// Distinct inputs, in first-use order.
    pub inputs: Vec<Input>,
    pub instructions: usize,
}

/// What the checks learned about a program.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ProgramInfo {
    pub stages: Vec<StageInfo>,
    /// What the program does that is valid but probably unintended, in source order
    /// ([`crate::warning`]); the program means the same with or without them.
    pub warnings: Vec<CheckWarning>,
}

impl ProgramInfo {
    /// Distinct inputs over all stages (a texture sampled at the same coordinates in two
    /// stages counts in each, since the coordinates may differ after a `texgen`).
    pub fn input_count(&self) -> usize {
        self.stages.iter().map(|s| s.inputs.len()).sum()
    }
}

/// Check `program` against `limits`; all errors found, in source order. A program that
/// passes comes with its warnings in [`ProgramInfo::warnings`].
pub fn check(program: &Program, limits: &Limits) -> Result<ProgramInfo, Vec<CheckError>> {
    let mut errors = Vec::new();
    let mut info = ProgramInfo {
        stages: vec![StageInfo::default(); program.stages.len()],
        warnings: Vec::new(),
    };
    if program.stages.is_empty() {
        errors.push(CheckError {
            span: Span::default(),
            kind: CheckErrorKind::NoStages,
        });
        return Err(errors);
    }
    let mut finished = vec![false; program.stages.len()];
    for item in &program.items {
        match item {
            Item::Stage(id) => {
                info.stages[id.0 as usize] = check_stage(program, *id, limits, &mut errors);
                finished[id.0 as usize] = true;
            }
            Item::TexGen(tg) => {
                let idx = tg.stage.0 as usize;
                let stage = &program.stages[idx];
                if !finished[idx] {
                    errors.push(CheckError {
                        span: tg.span,
                        kind: CheckErrorKind::TexGenCycle {
                            stage: stage.name.clone(),
                        },
                    });
                    continue;
                }
                let fin = &info.stages[idx].final_stack;
                if tg.count as usize > fin.len() {
                    errors.push(CheckError {
                        span: tg.span,
                        kind: CheckErrorKind::TexGenUnderflow {
                            stage: stage.name.clone(),
                            needed: tg.count,
                            available: fin.len(),
                        },
                    });
                } else if fin.iter().rev().take(tg.count as usize).any(|&d| d) {
                    errors.push(CheckError {
                        span: tg.span,
                        kind: CheckErrorKind::TexGenDepth {
                            stage: stage.name.clone(),
                        },
                    });
                }
                let last = tg.set as u64 + tg.count as u64;
                if last > limits.coord_sets as u64 {
                    errors.push(CheckError {
                        span: tg.span,
                        kind: CheckErrorKind::IndexOutOfRange {
                            what: "coordinate set",
                            index: last - 1,
                            limit: limits.coord_sets,
                        },
                    });
                }
            }
        }
    }
    if let Some(out) = program.output_stage() {
        let stage = program.stage(out);
        let fin = &info.stages[out.0 as usize].final_stack;
        if fin.last() == Some(&true) {
            errors.push(CheckError {
                span: stage.span,
                kind: CheckErrorKind::DepthResult {
                    stage: stage.name.clone(),
                },
            });
        }
    }
    if errors.is_empty() {
        info.warnings = warnings(program);
        Ok(info)
    } else {
        Err(errors)
    }
}

fn check_stage(
    program: &Program,
    id: StageId,
    limits: &Limits,
    errors: &mut Vec<CheckError>,
) -> StageInfo {
    let stage = program.stage(id);
    // Kinds of the simulated stack, bottom first: true = depth.
    let mut stack: Vec<bool> = Vec::new();
    let mut info = StageInfo {
        instructions: stage.instrs.len(),
        ..StageInfo::default()
    };
    let mut base_light = 0u64;
    let mut base_param = 0u64;
    let mut too_deep_reported = false;
    // `info.inputs` as a set: a stage of 65,000 textures took 10 s searching the list.
    let mut seen_inputs: HashSet<Input> = HashSet::new();

    for (i, instr) in stage.instrs.iter().enumerate() {
        let span = stage.spans.get(i).copied().unwrap_or(stage.span);
        let mut err = |kind| errors.push(CheckError { span, kind });
        let name = || {
            crate::program::InstrDisplay { program, instr }
                .to_string()
                .split(' ')
                .next()
                .unwrap_or("")
                .to_string()
        };
        let set_index = |k: u32, errs: &mut dyn FnMut(CheckErrorKind)| -> u32 {
            let abs = base_param + k as u64;
            if abs >= limits.coord_sets as u64 {
                errs(CheckErrorKind::IndexOutOfRange {
                    what: "coordinate set",
                    index: abs,
                    limit: limits.coord_sets,
                });
            }
            abs.min(u32::MAX as u64) as u32
        };
        let mut add_input = |inp: Input| {
            if seen_inputs.insert(inp) {
                info.inputs.push(inp);
            }
        };
        match *instr {
            Instr::BaseLight(l) => base_light = l as u64,
            Instr::BaseParam(k) => base_param = k as u64,
            Instr::Texture { tex, set } => {
                let set = set_index(set, &mut err);
                add_input(Input::Texture { tex, set });
                stack.push(program.texture_kind(tex) == TextureKind::Depth);
            }
            Instr::TexCoord(k) => {
                let set = set_index(k, &mut err);
                add_input(Input::TexCoord(set));
                stack.push(false);
            }
            Instr::Depth(k) => {
                let set = set_index(k, &mut err);
                add_input(Input::Depth(set));
                stack.push(true);
            }
            Instr::Lighting(l) => {
                let abs = base_light + l as u64;
                if abs >= limits.lights as u64 {
                    err(CheckErrorKind::IndexOutOfRange {
                        what: "light",
                        index: abs,
                        limit: limits.lights,
                    });
                }
                add_input(Input::Lighting(abs.min(u32::MAX as u64) as u32));
                stack.push(false);
            }
            Instr::Color => {
                add_input(Input::Color);
                stack.push(false);
            }
            Instr::Param(_) | Instr::Constant { .. } => stack.push(false),
            Instr::Dup | Instr::Pick(_) => {
                let n = if let Instr::Pick(n) = *instr {
                    n as usize
                } else {
                    0
                };
                if stack.len() <= n {
                    err(underflow(name(), n + 1, stack.len()));
                    stack.push(false);
                } else {
                    let kind = stack[stack.len() - 1 - n];
                    stack.push(kind);
                }
            }
            Instr::Pop => {
                if stack.pop().is_none() {
                    err(underflow(name(), 1, 0));
                }
            }
            Instr::Swap => {
                if stack.len() < 2 {
                    err(underflow(name(), 2, stack.len()));
                    stack.clear();
                    stack.extend([false, false]);
                } else {
                    let n = stack.len();
                    stack.swap(n - 1, n - 2);
                }
            }
            Instr::Roll(n) => {
                let n = n as usize;
                if stack.len() <= n {
                    // A roll keeps the depth: growing the stack to n + 1 here made
                    // `roll 20` on a short stack also report a stack too deep.
                    err(underflow(name(), n + 1, stack.len()));
                } else {
                    let kind = stack.remove(stack.len() - 1 - n);
                    stack.push(kind);
                }
            }
            Instr::Shift(_) => {}
            Instr::Swizzle(_) => match stack.last_mut() {
                None => err(underflow(name(), 1, 0)),
                Some(d) => {
                    if *d {
                        err(CheckErrorKind::DepthInArithmetic { op: name() });
                        *d = false;
                    }
                }
            },
            Instr::Mask(_) => pop_operands(&mut stack, 2, &name, &mut err, false),
            Instr::Op(op) => {
                let compare = matches!(op, Op::Cmp(_));
                pop_operands(&mut stack, op.arity(), &name, &mut err, compare)
            }
        }
        info.max_depth = info.max_depth.max(stack.len());
        if stack.len() > limits.stack_depth && !too_deep_reported {
            too_deep_reported = true;
            errors.push(CheckError {
                span,
                kind: CheckErrorKind::StackTooDeep {
                    depth: stack.len(),
                    limit: limits.stack_depth,
                },
            });
        }
    }
    if stack.is_empty() {
        errors.push(CheckError {
            span: stage.span,
            kind: CheckErrorKind::EmptyResult {
                stage: stage.name.clone(),
            },
        });
    }
    info.final_stack = stack;
    info
}

fn underflow(op: String, needed: usize, available: usize) -> CheckErrorKind {
    CheckErrorKind::StackUnderflow {
        op,
        needed,
        available,
    }
}

/// Pop `arity` operands and push one colour result, reporting misuse of depths.
fn pop_operands(
    stack: &mut Vec<bool>,
    arity: usize,
    name: &dyn Fn() -> String,
    err: &mut dyn FnMut(CheckErrorKind),
    compare: bool,
) {
    if stack.len() < arity {
        err(underflow(name(), arity, stack.len()));
        stack.clear();
    } else {
        let operands = stack.split_off(stack.len() - arity);
        let depths = operands.iter().filter(|&&d| d).count();
        if compare {
            if depths == 1 {
                err(CheckErrorKind::DepthComparedWithColor);
            }
        } else if depths > 0 {
            err(CheckErrorKind::DepthInArithmetic { op: name() });
        }
    }
    stack.push(false);
}
