//! texshade-compiler: from shader text to VLIW bytecode.
//!
//! # Quick start
//!
//! [`Shader::compile`] is the front door: text in, a checked program, its schedule and a
//! loaded VM out. Inputs are described one fragment at a time by implementing
//! [`texshade_vm::FragmentInputs`] (only `sample` and `coord_set` are required; lights,
//! the vertex colour, params and depths default to what an unbound input reads);
//! [`Shader::shade`] feeds them to the batched VM, [`Shader::interpret`] to the naive
//! interpreter, and the two agree bit for bit.
//!
//! ```
//! use texshade_compiler::{machine::Machine, Shader};
//! use texshade_vm::{FragmentInputs, TexId};
//!
//! let text = "shader lit\n  texture albedo 0\n  lighting 0\n  modulate\nend\n";
//! let shader = Shader::compile(text, &Machine::default())?;
//! println!("II {} cycles per fragment", shader.report().ii);
//!
//! /// Fragment `i` of a row of 64: coordinate set 0 runs along the row; texture
//! /// `albedo` (index 0, `shader.texture("albedo")`) is a gradient; light 0 is warm.
//! struct Fragment(usize);
//!
//! impl FragmentInputs for Fragment {
//!     fn sample(&self, _tex: TexId, c: [f32; 4]) -> [f32; 4] {
//!         [c[0], c[1], 0.5, 1.0]
//!     }
//!     fn coord_set(&self, _set: u32) -> [f32; 4] {
//!         [self.0 as f32 / 64.0, 0.5, 0.0, 1.0]
//!     }
//!     fn light(&self, _light: u32) -> [f32; 4] {
//!         [1.0, 0.8, 0.6, 1.0]
//!     }
//! }
//!
//! let colours = shader.shade(64, Fragment);
//! for (i, colour) in colours.iter().enumerate() {
//!     assert_eq!(*colour, shader.interpret(&Fragment(i))?.0);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # The stages
//!
//! The data flows through the modules in this order:
//!
//! * [`front`]: the front ends (concise text, the paper's listing, infix `expr`, the Rust
//!   builder) producing a checked [`texshade_vm::Program`].
//! * [`dag`]: symbolic execution of the stack program into a hash-consed petgraph DAG.
//! * [`opt`]: exact optimisation passes run to a fixed point.
//! * [`scalarise`]: the DAG split into per-component scalar ops, the [`scalar`] IR.
//! * [`machine`]: the VLIW machine description (SPEC section 3), embedded default + TOML.
//! * [`timing`]: where and when a fragment's values are ([`entity`]: the dense keys).
//! * [`sched`]: lower bounds, list scheduling and modulo scheduling onto the machine.
//! * [`regalloc`]: registers in banks, respecting the banks' ports.
//! * [`verify`]: an independent checker of every rule of SPEC section 3.
//! * [`exact`]: the exact mode, a branch and bound for the least II and length, the
//!   heuristic scheduler's yardstick (`docs/exact.md`).
//! * [`emit`]: the schedules as bytecode ([`texshade_vm::bytecode`]).
//! * [`split`]: a stage that does not fit rewritten into passes joined by `texgen`.
//! * [`compile()`]: the whole way, program to bytecode.
//! * [`Shader`]: the whole way from text, plus the loaded VM (the front door above).

pub mod compile;
pub mod dag;
pub mod emit;
pub mod entity;
pub mod exact;
pub mod front;
pub mod gpu;
pub mod lowp;
pub mod machine;
pub mod multipass;
pub mod opt;
pub mod regalloc;
pub mod scalar;
pub mod scalarise;
pub mod sched;
pub mod shader;
pub mod split;
pub mod timing;
pub mod verify;

pub use compile::{compile, CompileError, Compiled};
pub use shader::{Report, Shader, ShaderError};
