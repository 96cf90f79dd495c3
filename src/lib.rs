//! texshade: texture shaders after McCool and Heidrich (1999), on a CPU.
//!
//! This crate is the command-line tool and a thin facade over the libraries:
//!
//! * [`vm`] (texshade-vm): values, the stack program, the naive interpreter.
//! * [`compiler`] (texshade-compiler): front ends, DAG, optimisation, VLIW scheduling.
//! * [`pipeline`] (texshade-pipeline): the CPU rendering pipeline.

pub use texshade_compiler as compiler;
pub use texshade_pipeline as pipeline;
pub use texshade_vm as vm;

pub mod cli;

/// The allocator of every binary built on this crate (the CLI, its tests and benches).
/// The scheduler's search makes and drops many small vectors; under glibc's malloc the
/// allocator was a sixth of its instructions (callgrind, `schedule` of shadow4).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;
