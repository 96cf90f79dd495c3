//! texshade-compiler: from shader text to VLIW bytecode.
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
//! * [`emit`]: the schedules as bytecode ([`texshade_vm::bytecode`]).
//! * [`split`]: a stage that does not fit rewritten into passes joined by `texgen`.
//! * [`compile()`]: the whole way, program to bytecode.

pub mod compile;
pub mod dag;
pub mod emit;
pub mod entity;
pub mod front;
pub mod lowp;
pub mod machine;
pub mod multipass;
pub mod opt;
pub mod regalloc;
pub mod scalar;
pub mod scalarise;
pub mod sched;
pub mod split;
pub mod timing;
pub mod verify;

pub use compile::{compile, CompileError, Compiled};
