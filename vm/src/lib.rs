//! texshade-vm: what a texture shader *means*, and the engines that run it.
//!
//! This crate is the semantic core of texshade, an implementation of the texture shaders
//! of McCool and Heidrich (1999). It depends on nothing else of ours, so an embedder who
//! only runs shaders needs only this crate.
//!
//! * [`value`]: stack values, the clamp (NaN -> 0), x86-style min/max and the shift state.
//! * [`ops`]: the semantics of every computing op, once, at vector and scalar level.
//!   Every engine and every constant folder calls these functions and nothing else.
//! * [`isa`]: the instruction set, one table of scalar ops (byte, mnemonic, arity, latency
//!   class, lowp properties, meaning on lane vectors) from which [`ScalarOp`], the
//!   opcodes, the decoder and every executor's dispatch are generated.
//! * [`program`]: the typed stack program: stages, `texgen` links, interned names.
//! * [`check`](mod@check): static checks (stack discipline, depth values, `texgen` order), collected.
//! * [`warning`]: what a valid program does that is probably unintended (a constant
//!   outside [-1, 1]), reported by [`check`](check::check) beside the program.
//! * [`interp`]: the naive stack interpreter, the oracle and the baseline.
//! * [`multipass`]: multitexture pass plans, their targets and the combiner executor.
//!
//! # Invariants
//!
//! * Every value on the stack except a depth has components in [-1, 1] and none is NaN.
//! * A program that passed [`check::check`] runs on every engine without error, and the
//!   highp engines agree with [`interp::run`] bit for bit.

pub mod bytecode;
pub mod check;
pub mod exec;
pub mod interp;
pub mod isa;
pub mod multipass;
pub mod ops;
pub mod program;
pub mod toml_error;
pub mod value;
pub mod warning;

pub use check::{check, CheckError, CheckErrorKind, Input, Limits, ProgramInfo};
pub use interp::{run, ConstantInputs, FragmentInputs, RunError};
pub use isa::LatencyClass;
pub use ops::{Cmp, Op, ScalarOp};
pub use program::{
    Instr, Item, ParamId, Program, Span, Stage, StageId, TexGen, TexId, TextureKind,
};
pub use value::{clamp, Entry, Shift, Value};
pub use warning::{CheckWarning, CheckWarningKind};
