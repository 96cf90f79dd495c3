//! Bytecode emission: scheduled, allocated stages -> [`texshade_vm::bytecode::Bytecode`].
//!
//! A direct transcription: the schedule already names every register, cycle and transfer;
//! the emitter only renumbers registers (`bank * regs_per_bank + index`), stages (the
//! scalar program's execution order) and maps ops to opcodes. The timing conventions are
//! the same on both sides (see [`crate::sched`] and [`texshade_vm::bytecode`]): an op's
//! result is readable `latency` cycles after issue, an input transfer one cycle after it
//! starts.
//!
//! A schedule with modulo variable expansion ([`Schedule::expansion`]) emits copy 0 as
//! the stage and copies `1..k` as its [`StageCopy`] list, each emitted like copy 0 and
//! kept by its registers alone (the rest is copy 0's, which the verifier checked).

use std::fmt;

use texshade_vm::bytecode::{
    self, Bundle, Bytecode, Coords, Input, InputSource, Latencies, Opcode, Output, Reg, SlotOp,
    StageCopy, MAX_REGISTERS,
};
use texshade_vm::{Program, Shift};

use crate::machine::Machine;
use crate::scalar::{CoordSource, ScalarProgram, ScalarStage};
use crate::sched::{self, PreloadValue, Schedule};

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EmitError(pub String);

impl fmt::Display for EmitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot emit bytecode: {}", self.0)
    }
}

impl std::error::Error for EmitError {}

fn small<T: TryFrom<u32>>(v: u32, what: &str) -> Result<T, EmitError> {
    T::try_from(v).map_err(|_| EmitError(format!("{what} {v} does not fit the bytecode")))
}

/// Emit bytecode for `scalar` (lowered from `program`) with one schedule per stage.
pub fn emit(
    program: &Program,
    scalar: &ScalarProgram,
    schedules: &[Schedule],
    machine: &Machine,
) -> Result<Bytecode, EmitError> {
    if schedules.len() != scalar.stages.len() {
        return Err(EmitError(format!(
            "{} schedules for {} stages",
            schedules.len(),
            scalar.stages.len()
        )));
    }
    let banks: u8 = small(machine.register_banks, "bank count")?;
    let per: u8 = small(machine.registers_per_bank, "registers per bank")?;
    // Machine::from_toml refuses such a machine; a Machine built by hand may still be one.
    if banks as usize * per as usize > MAX_REGISTERS {
        return Err(EmitError(format!(
            "more than {MAX_REGISTERS} registers per processing element"
        )));
    }
    let reg = |r: sched::Reg| Reg(r.bank * per + r.index);
    let latencies = Latencies {
        simple: small(machine.latency.simple, "latency")?,
        multiply: small(machine.latency.multiply, "latency")?,
        multiply_add: small(machine.latency.multiply_add, "latency")?,
        input: 1,
    };
    let mut stages = Vec::with_capacity(scalar.stages.len());
    for (stage, sched) in scalar.stages.iter().zip(schedules) {
        let mut st = emit_stage(scalar, stage, &sched.copy(0), &reg)?;
        for j in 1..sched.unroll() {
            let c = emit_stage(scalar, stage, &sched.copy(j), &reg)?;
            st.copies.push(StageCopy {
                inputs: c.inputs.iter().map(|i| i.regs).collect(),
                ops: c
                    .bundles
                    .iter()
                    .map(|b| b.ops.iter().map(|o| (o.dst, o.src)).collect())
                    .collect(),
                results: c.results.iter().map(|o| o.regs).collect(),
            });
        }
        stages.push(st);
    }
    Ok(Bytecode {
        banks,
        regs_per_bank: per,
        latencies,
        textures: program
            .textures
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let depth = program.texture_kind(texshade_vm::TexId(i as u16))
                    == texshade_vm::TextureKind::Depth;
                (name.clone(), depth)
            })
            .collect(),
        params: program.params.clone(),
        stages,
        output: small(scalar.output as u32, "output stage")?,
    })
}

fn emit_stage(
    scalar: &ScalarProgram,
    stage: &ScalarStage,
    sched: &Schedule,
    reg: &dyn Fn(sched::Reg) -> Reg,
) -> Result<bytecode::Stage, EmitError> {
    let coords = |c: Option<CoordSource>| -> Result<Coords, EmitError> {
        match c {
            Some(CoordSource::Interpolated(k)) => Ok(Coords::Set(k)),
            Some(CoordSource::Stage { stage: id, index }) => {
                let pos = scalar
                    .stages
                    .iter()
                    .position(|s| s.id == Some(id))
                    .ok_or_else(|| EmitError(format!("texgen from stage {} not lowered", id.0)))?;
                Ok(Coords::Stage {
                    stage: pos as u16,
                    index,
                })
            }
            None => Err(EmitError("a coordinate input without coordinates".into())),
        }
    };
    let mut inputs = Vec::with_capacity(sched.arrivals.len());
    for a in &sched.arrivals {
        let inp = stage
            .inputs
            .get(a.input as usize)
            .ok_or_else(|| EmitError(format!("arrival of unknown input {}", a.input)))?;
        let source = match inp.input {
            texshade_vm::Input::Texture { tex, .. } => InputSource::Texture {
                tex: tex.0,
                coords: coords(inp.coords)?,
            },
            texshade_vm::Input::TexCoord(_) => InputSource::TexCoord(coords(inp.coords)?),
            texshade_vm::Input::Depth(_) => InputSource::Depth(coords(inp.coords)?),
            texshade_vm::Input::Lighting(l) => InputSource::Lighting(l),
            texshade_vm::Input::Color => InputSource::Color,
        };
        let mut regs = [None; 4];
        for &(c, r) in &a.components {
            if let Some(slot) = regs.get_mut(c as usize) {
                *slot = Some(reg(r));
            }
        }
        inputs.push(Input {
            source,
            arrival: small(a.cycle, "arrival cycle")?,
            regs,
        });
    }
    let mut consts = Vec::new();
    let mut params = Vec::new();
    for p in &sched.preloads {
        match p.value {
            PreloadValue::Const { value, .. } => consts.push((reg(p.reg), value)),
            PreloadValue::Param { param, comp } => params.push((reg(p.reg), param, comp)),
        }
    }
    let mut bundles = Vec::with_capacity(sched.bundles.len());
    for b in &sched.bundles {
        let mut ops = Vec::with_capacity(b.ops.len());
        for op in &b.ops {
            // A copy is a raw mov (shift None: exact); every other op is its node's.
            let (opcode, shift) = match op.origin {
                sched::Origin::Copy => (Opcode::from_scalar_op(texshade_vm::ScalarOp::Mov), None),
                sched::Origin::Node(i) => {
                    let node = stage
                        .nodes
                        .get(i as usize)
                        .ok_or_else(|| EmitError(format!("scheduled op of unknown node {i}")))?;
                    (Opcode::from_scalar_op(node.op), node.shift)
                }
            };
            if op.srcs.len() != opcode.arity() {
                return Err(EmitError(format!(
                    "op `{}` with {} sources",
                    op.op.name(),
                    op.srcs.len()
                )));
            }
            let mut src = [Reg(0); 3];
            for (i, r) in op.srcs.iter().enumerate() {
                src[i] = reg(*r);
            }
            for i in opcode.arity()..3 {
                src[i] = src[0];
            }
            ops.push(SlotOp {
                opcode,
                shift: shift.map(|s: Shift| s),
                dst: reg(op.dst),
                src,
            });
        }
        bundles.push(Bundle {
            cycle: small(b.cycle, "cycle")?,
            ops,
        });
    }
    let mut outs: Vec<(u32, Output)> = Vec::with_capacity(sched.outputs.len());
    for o in &sched.outputs {
        outs.push((
            o.result,
            Output {
                cycle: small(o.cycle, "output cycle")?,
                regs: o.components.map(|c| c.map(reg)),
            },
        ));
    }
    outs.sort_by_key(|(r, _)| *r);
    if outs.iter().enumerate().any(|(i, (r, _))| *r as usize != i)
        || outs.len() != stage.results.len()
    {
        return Err(EmitError(format!(
            "stage `{}`: {} output transfers for {} results",
            stage.name,
            outs.len(),
            stage.results.len()
        )));
    }
    Ok(bytecode::Stage {
        name: stage.name.clone(),
        ii: small(sched.ii, "II")?,
        length: small(sched.length, "length")?,
        inputs,
        consts,
        params,
        bundles,
        results: outs.into_iter().map(|(_, o)| o).collect(),
        copies: Vec::new(),
    })
}
