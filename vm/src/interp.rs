//! The naive stack interpreter: the literal sequential machine of the paper, one fragment
//! at a time, on a real stack of 4-vectors.
//!
//! It is the oracle every other engine is compared against bit for bit, and the baseline
//! every benchmark is measured from, so it is written to be obviously right rather than
//! fast: one `match` per instruction, every value through [`Op::apply`] and the clamp.
//!
//! It never panics, even on a program that did not pass [`crate::check()`]: a misuse the
//! checks would have caught comes back as a [`RunError`].

use std::fmt;

use crate::ops::{self, compare_depth, Op};
use crate::program::{Instr, Item, ParamId, Program, StageId, TexId, TextureKind};
use crate::value::{fragment_component, Entry, Shift, Value};

/// Everything one fragment reads from outside the shader: the input trait an embedder
/// implements. The naive interpreter ([`run`]) takes it for one fragment; for the batched
/// engines, [`PerFragment`](crate::exec::PerFragment) turns a function from a fragment's
/// index to its inputs into [`BatchInputs`](crate::exec::BatchInputs), so one description
/// of a fragment feeds every engine. The pipeline implements it for real fragments; tests
/// implement it with constants and procedural textures.
///
/// Only [`sample`](FragmentInputs::sample) and [`coord_set`](FragmentInputs::coord_set)
/// must be written. The rest default to what an unbound input is everywhere in texshade
/// (`texshade eval` included): (0, 0, 0, 0) for a light, the vertex colour and a param,
/// and a depth texture's depth is the red component of [`sample`](FragmentInputs::sample).
/// A program that never reads them needs nothing more.
///
/// Indices: a texture `tex` is its position in [`Program::textures`]: the text front ends
/// number declared depth textures first, then the others in order of first use
/// ([`Program::find_texture`] maps a name to it; the bytecode's texture table keeps the
/// same order, so the batched engines' `tex: u16` is the same number). A param is its position in
/// [`Program::params`] ([`Program::find_param`]). Coordinate sets and lights are
/// absolute: `texture a 1` after `base_param 2` reads set 3.
///
/// Coordinates handed to [`FragmentInputs::sample`] are whatever the coordinate set holds
/// at that point: the interpolated set, or after a `texgen` the values an earlier stage
/// produced (a dependent lookup). Every value returned is clamped to [-1, 1] by the
/// engine (a depth is not).
pub trait FragmentInputs {
    /// Sample colour texture `tex` (an index into [`Program::textures`]) at `coord`.
    /// The engine clamps the result to [-1, 1].
    fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4];
    /// The stored depth of depth texture `tex` at `coord`; unclamped. By default the red
    /// component of [`FragmentInputs::sample`].
    fn sample_depth(&self, tex: TexId, coord: [f32; 4]) -> f32 {
        self.sample(tex, coord)[0]
    }
    /// Interpolated coordinate set `set` (absolute index), (s, t, r, q).
    fn coord_set(&self, set: u32) -> [f32; 4];
    /// Primary colour of light `light` (absolute index): its irradiance E_l. By default
    /// (0, 0, 0, 0).
    fn light(&self, light: u32) -> [f32; 4] {
        let _ = light;
        [0.0; 4]
    }
    /// Interpolated vertex colour. By default (0, 0, 0, 0).
    fn color(&self) -> [f32; 4] {
        [0.0; 4]
    }
    /// Host-set param `param` (an index into [`Program::params`]). By default
    /// (0, 0, 0, 0). The batched engines read params once per run, not per fragment.
    fn param(&self, param: ParamId) -> [f32; 4] {
        let _ = param;
        [0.0; 4]
    }
}

/// A misuse of the stack found while running; [`crate::check()`] rules all of these out.
#[derive(Clone, Debug, PartialEq)]
pub enum RunError {
    StackUnderflow { stage: String, instr: usize },
    DepthMisuse { stage: String, instr: usize },
    EmptyResult { stage: String },
    NoStages,
    TexGenNotReady { stage: String },
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::StackUnderflow { stage, instr } => {
                write!(f, "stack underflow in stage `{stage}` at instruction {instr}")
            }
            RunError::DepthMisuse { stage, instr } => write!(
                f,
                "depth value used outside a depth comparison in stage `{stage}` at instruction {instr}"
            ),
            RunError::EmptyResult { stage } => write!(f, "stage `{stage}` left an empty stack"),
            RunError::NoStages => write!(f, "the program has no stage"),
            RunError::TexGenNotReady { stage } => {
                write!(f, "texgen of stage `{stage}` before it ran")
            }
        }
    }
}

impl std::error::Error for RunError {}

/// The fragment colour: the output stage's result with each component clamped to [0, 1].
pub fn run(program: &Program, inputs: &dyn FragmentInputs) -> Result<Value, RunError> {
    let finals = run_stages(program, inputs)?;
    let out = program.output_stage().ok_or(RunError::NoStages)?;
    match finals[out.0 as usize].as_ref().and_then(|s| s.last()) {
        Some(Entry::Color(v)) => Ok(v.map(fragment_component)),
        Some(Entry::Depth(_)) => Err(RunError::DepthMisuse {
            stage: program.stage(out).name.clone(),
            instr: program.stage(out).instrs.len(),
        }),
        None => Err(RunError::EmptyResult {
            stage: program.stage(out).name.clone(),
        }),
    }
}

/// Run every stage in order; the final stack of each (bottom first), `None` for a stage
/// that never ran (there is none in a program built by the front ends).
pub fn run_stages(
    program: &Program,
    inputs: &dyn FragmentInputs,
) -> Result<Vec<Option<Vec<Entry>>>, RunError> {
    if program.stages.is_empty() {
        return Err(RunError::NoStages);
    }
    let mut finals: Vec<Option<Vec<Entry>>> = vec![None; program.stages.len()];
    // Coordinate sets rebound by `texgen`; unbound sets come from `inputs`.
    let mut bound: Vec<Option<[f32; 4]>> = Vec::new();
    for item in &program.items {
        match item {
            Item::Stage(id) => {
                let coords = Coords {
                    bound: &bound,
                    inputs,
                };
                let stack = run_stage(program, *id, &coords)?;
                finals[id.0 as usize] = Some(stack);
            }
            Item::TexGen(tg) => {
                let stage = program.stage(tg.stage);
                let stack = finals[tg.stage.0 as usize].as_ref().ok_or_else(|| {
                    RunError::TexGenNotReady {
                        stage: stage.name.clone(),
                    }
                })?;
                for i in 0..tg.count {
                    let entry = stack
                        .len()
                        .checked_sub(1 + i as usize)
                        .and_then(|j| stack.get(j))
                        .ok_or_else(|| RunError::StackUnderflow {
                            stage: stage.name.clone(),
                            instr: stage.instrs.len(),
                        })?;
                    let Entry::Color(v) = *entry else {
                        return Err(RunError::DepthMisuse {
                            stage: stage.name.clone(),
                            instr: stage.instrs.len(),
                        });
                    };
                    let set = (tg.set as usize).saturating_add(i as usize);
                    if bound.len() <= set {
                        bound.resize(set + 1, None);
                    }
                    bound[set] = Some(v.0);
                }
            }
        }
    }
    Ok(finals)
}

struct Coords<'a> {
    bound: &'a [Option<[f32; 4]>],
    inputs: &'a dyn FragmentInputs,
}

impl Coords<'_> {
    fn get(&self, set: u32) -> [f32; 4] {
        match self.bound.get(set as usize) {
            Some(Some(v)) => *v,
            _ => self.inputs.coord_set(set),
        }
    }
}

fn run_stage(program: &Program, id: StageId, coords: &Coords) -> Result<Vec<Entry>, RunError> {
    let stage = program.stage(id);
    let inputs = coords.inputs;
    let mut stack: Vec<Entry> = Vec::with_capacity(16);
    let mut shift = Shift::ZERO;
    let mut base_light = 0u32;
    let mut base_param = 0u32;

    for (i, instr) in stage.instrs.iter().enumerate() {
        let underflow = || RunError::StackUnderflow {
            stage: stage.name.clone(),
            instr: i,
        };
        let misuse = || RunError::DepthMisuse {
            stage: stage.name.clone(),
            instr: i,
        };
        let color = |e: Entry| match e {
            Entry::Color(v) => Ok(v),
            Entry::Depth(_) => Err(misuse()),
        };
        match *instr {
            Instr::BaseLight(l) => base_light = l,
            Instr::BaseParam(k) => base_param = k,
            Instr::Texture { tex, set } => {
                let c = coords.get(base_param.saturating_add(set));
                stack.push(match program.texture_kind(tex) {
                    TextureKind::Color => Entry::Color(Value(inputs.sample(tex, c)).clamped()),
                    TextureKind::Depth => Entry::Depth(inputs.sample_depth(tex, c)),
                });
            }
            Instr::TexCoord(k) => {
                let c = coords.get(base_param.saturating_add(k));
                stack.push(Entry::Color(Value(c).clamped()));
            }
            Instr::Depth(k) => {
                let c = coords.get(base_param.saturating_add(k));
                stack.push(Entry::Depth(c[2] / c[3]));
            }
            Instr::Lighting(l) => {
                let e = inputs.light(base_light.saturating_add(l));
                stack.push(Entry::Color(Value(e).clamped()));
            }
            Instr::Color => stack.push(Entry::Color(Value(inputs.color()).clamped())),
            Instr::Param(p) => stack.push(Entry::Color(Value(inputs.param(p)).clamped())),
            Instr::Constant { value, .. } => stack.push(Entry::Color(Value(value).clamped())),
            Instr::Dup => {
                let top = *stack.last().ok_or_else(underflow)?;
                stack.push(top);
            }
            Instr::Pop => {
                stack.pop().ok_or_else(underflow)?;
            }
            Instr::Swap => {
                let n = stack.len();
                if n < 2 {
                    return Err(underflow());
                }
                stack.swap(n - 1, n - 2);
            }
            Instr::Pick(n) => {
                let j = stack
                    .len()
                    .checked_sub(1 + n as usize)
                    .ok_or_else(underflow)?;
                stack.push(stack[j]);
            }
            Instr::Roll(n) => {
                let j = stack
                    .len()
                    .checked_sub(1 + n as usize)
                    .ok_or_else(underflow)?;
                let e = stack.remove(j);
                stack.push(e);
            }
            Instr::Shift(s) => shift = s,
            Instr::Swizzle(p) => {
                let v = color(stack.pop().ok_or_else(underflow)?)?;
                stack.push(Entry::Color(ops::swizzle(v, p)));
            }
            Instr::Mask(m) => {
                let b = color(stack.pop().ok_or_else(underflow)?)?;
                let a = color(stack.pop().ok_or_else(underflow)?)?;
                stack.push(Entry::Color(ops::mask(a, b, m)));
            }
            Instr::Op(op) => {
                let n = op.arity();
                let at = stack.len().checked_sub(n).ok_or_else(underflow)?;
                let operands: Vec<Entry> = stack.split_off(at);
                let result = match (op, operands.as_slice()) {
                    (Op::Cmp(cmp), [Entry::Depth(a), Entry::Depth(b)]) => {
                        compare_depth(cmp, *a, *b, shift)
                    }
                    _ => {
                        let mut args = [Value::ZERO; 3];
                        for (slot, e) in args.iter_mut().zip(&operands) {
                            *slot = color(*e)?;
                        }
                        op.apply(args, shift)
                    }
                };
                stack.push(Entry::Color(result));
            }
        }
    }
    if stack.is_empty() {
        return Err(RunError::EmptyResult {
            stage: stage.name.clone(),
        });
    }
    Ok(stack)
}

/// Inputs that are the same everywhere: a fixed sample per texture, fixed coordinate
/// sets, lights, colour and params. Missing entries read as (0, 0, 0, 0). This is what
/// `texshade eval` feeds a shader.
#[derive(Clone, Debug, Default)]
pub struct ConstantInputs {
    pub textures: Vec<[f32; 4]>,
    pub coord_sets: Vec<[f32; 4]>,
    pub lights: Vec<[f32; 4]>,
    pub color: [f32; 4],
    pub params: Vec<[f32; 4]>,
}

fn lookup(v: &[[f32; 4]], i: usize) -> [f32; 4] {
    v.get(i).copied().unwrap_or([0.0; 4])
}

impl FragmentInputs for ConstantInputs {
    fn sample(&self, tex: TexId, _coord: [f32; 4]) -> [f32; 4] {
        lookup(&self.textures, tex.0 as usize)
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        lookup(&self.coord_sets, set as usize)
    }
    fn light(&self, light: u32) -> [f32; 4] {
        lookup(&self.lights, light as usize)
    }
    fn color(&self) -> [f32; 4] {
        self.color
    }
    fn param(&self, param: ParamId) -> [f32; 4] {
        lookup(&self.params, param.0 as usize)
    }
}
