//! The whole way from a checked program to bytecode: lower (DAG, optimise, scalarise),
//! schedule and allocate each stage, verify every schedule independently, emit.

use std::fmt;
use std::time::{Duration, Instant};

use texshade_vm::bytecode::Bytecode;
use texshade_vm::Program;

use crate::emit::{emit, EmitError};
use crate::machine::Machine;
use crate::opt::PassStats;
use crate::scalar::ScalarProgram;
use crate::scalarise::{lower, LowerError};
use crate::sched::{schedule, SchedError, Schedule};
use crate::verify::{verify, Violation};

/// Everything the compiler produced for one program.
#[derive(Clone, Debug)]
pub struct Compiled {
    pub scalar: ScalarProgram,
    pub stats: Vec<PassStats>,
    /// One per stage of `scalar`, in the same order.
    pub schedules: Vec<Schedule>,
    pub bytecode: Bytecode,
    pub timing: Timing,
}

/// Wall time of each phase of one compilation.
#[derive(Clone, Copy, Debug, Default)]
pub struct Timing {
    pub lower: Duration,
    pub schedule: Duration,
    pub verify: Duration,
    pub emit: Duration,
}

#[derive(Clone, Debug)]
pub enum CompileError {
    Lower(LowerError),
    Schedule {
        stage: String,
        error: SchedError,
    },
    /// The verifier rejected a schedule: a compiler bug, reported rather than emitted.
    Invalid {
        stage: String,
        violation: Violation,
    },
    Emit(EmitError),
}

impl fmt::Display for CompileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CompileError::Lower(e) => write!(f, "{e}"),
            CompileError::Schedule { stage, error } => write!(f, "stage `{stage}`: {error}"),
            CompileError::Invalid { stage, violation } => write!(
                f,
                "internal error: the schedule of stage `{stage}` failed verification: {violation}"
            ),
            CompileError::Emit(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CompileError {}

/// Compile a program that passed [`texshade_vm::check`] for `machine`.
pub fn compile(program: &Program, machine: &Machine) -> Result<Compiled, CompileError> {
    let t0 = Instant::now();
    let (scalar, stats) = lower(program).map_err(CompileError::Lower)?;
    let t1 = Instant::now();
    let mut schedules = Vec::with_capacity(scalar.stages.len());
    for stage in &scalar.stages {
        let s = schedule(stage, machine).map_err(|error| CompileError::Schedule {
            stage: stage.name.clone(),
            error,
        })?;
        schedules.push(s);
    }
    let t2 = Instant::now();
    for (stage, s) in scalar.stages.iter().zip(&schedules) {
        verify(stage, machine, s).map_err(|violation| CompileError::Invalid {
            stage: stage.name.clone(),
            violation,
        })?;
    }
    let t3 = Instant::now();
    let bytecode = emit(program, &scalar, &schedules, machine).map_err(CompileError::Emit)?;
    let t4 = Instant::now();
    Ok(Compiled {
        scalar,
        stats,
        schedules,
        bytecode,
        timing: Timing {
            lower: t1 - t0,
            schedule: t2 - t1,
            verify: t3 - t2,
            emit: t4 - t3,
        },
    })
}
