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

/// The command line, one module per subcommand (feature `cli`, on by default).
#[cfg(feature = "cli")]
pub mod cli;
