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
//! * [`bytecode`]: the compiled form (a `.tsb` file), its decoder and text form.
//! * [`exec`]: the batched bytecode VM ([`exec::Vm`]), its fixed-point twin
//!   ([`exec::lowp`]), and [`exec::PerFragment`], which feeds them from [`FragmentInputs`].
//!
//! # Quick start
//!
//! A shader compiled once (`texshade compile FILE --emit bytecode -o FILE.tsb`, or the
//! compiler's `Shader::compile`) runs from its bytes with [`exec::Vm::from_bytes`]. The
//! embedder describes one fragment's inputs with [`FragmentInputs`] (only `sample` and
//! `coord_set` are required) and [`exec::PerFragment`] hands them to the VM a batch at a
//! time. Here the bytecode of `texture a 0`, `lighting 0`, `modulate`, in its text form:
//!
//! ```
//! use texshade_vm::bytecode::{encode, text::assemble};
//! use texshade_vm::exec::{PerFragment, Vm};
//! use texshade_vm::{FragmentInputs, TexId};
//!
//! let bytes = encode(&assemble(
//!     "texshade bytecode 1
//! machine banks 8 regs 8 latency 1 2 3 input 1
//! texture a
//! stage s ii 8 length 5
//!   input @0 texture a set 0 -> b0r0 b1r0 b2r0 b3r0
//!   input @1 lighting 0 -> b4r0 b5r0 b6r0 b7r0
//!   @2 mul.s0 b0r1, b0r0, b4r0 | mul.s0 b1r1, b1r0, b5r0 | mul.s0 b2r1, b2r0, b6r0 | mul.s0 b3r1, b3r0, b7r0
//!   result @4 -> b0r1 b1r1 b2r1 b3r1
//! end
//! output 0
//! ",
//! )?);
//! let vm = Vm::from_bytes(&bytes)?;
//!
//! /// Fragment `i` of a 16 x 16 image: texture 0 (`a`, the bytecode's first texture) is a
//! /// gradient over coordinate set 0, light 0 is white.
//! struct Pixel(usize);
//!
//! impl FragmentInputs for Pixel {
//!     fn sample(&self, _tex: TexId, c: [f32; 4]) -> [f32; 4] {
//!         [c[0], c[1], 0.0, 1.0]
//!     }
//!     fn coord_set(&self, _set: u32) -> [f32; 4] {
//!         [(self.0 % 16) as f32 / 16.0, (self.0 / 16) as f32 / 16.0, 0.0, 1.0]
//!     }
//!     fn light(&self, _light: u32) -> [f32; 4] {
//!         [1.0; 4]
//!     }
//! }
//!
//! let mut image = vec![[0.0f32; 4]; 256];
//! vm.run(&PerFragment(Pixel), 0..256, &mut image)?;
//! assert_eq!(image[17], [1.0 / 16.0, 1.0 / 16.0, 0.0, 1.0]);
//! // An output shorter than the fragments asked for is refused, not partly shaded.
//! assert!(vm.run(&PerFragment(Pixel), 0..256, &mut image[..100]).is_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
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
