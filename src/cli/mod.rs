//! The command line: one module per subcommand, each thin over the libraries.

pub mod args;
pub mod bench;
pub mod bench_engines;
pub mod bench_inputs;
pub mod bench_scene;
pub mod bench_tape;
pub mod check;
pub mod clock;
pub mod compile;
pub mod compile_exact;
pub mod compile_gpu;
pub mod eval;
pub mod eval_batch;
pub mod explore;
pub mod explore_chart;
pub mod factor;
pub mod output;
pub mod progress;
pub mod reference;
pub mod render;
pub mod source;
pub mod tradeoff;
pub mod tradeoff_chart;
pub mod tradeoff_table;

use std::fmt;

/// Why a command failed, and so which exit status it ends with (SPEC section 4).
#[derive(Debug)]
pub enum Failure {
    /// A usage error: exit status 2.
    Usage(String),
    /// Anything else (bad input file, shader errors, I/O): exit status 1. The message is
    /// printed as it stands (diagnostics come pre-rendered).
    Error(String),
}

impl Failure {
    pub fn exit_code(&self) -> i32 {
        match self {
            Failure::Usage(_) => 2,
            Failure::Error(_) => 1,
        }
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Failure::Usage(m) | Failure::Error(m) => f.write_str(m),
        }
    }
}

pub type CmdResult = Result<(), Failure>;

impl From<&texshade_pipeline::SceneError> for Failure {
    /// A scene error, shown against the scene text (`error:`, `--> file:line:col`, the
    /// line and a caret; a shader's diagnostics below): exit status 1.
    fn from(e: &texshade_pipeline::SceneError) -> Failure {
        Failure::Error(e.render())
    }
}
