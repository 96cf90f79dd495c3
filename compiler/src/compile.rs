//! The whole way from a checked program to bytecode: lower (DAG, optimise, scalarise),
//! schedule and allocate each stage, verify every schedule independently, emit.
//!
//! When a stage does not fit the machine in one pass ([`SchedError::DoesNotFit`]), the
//! program is split into passes by [`crate::split`] (a stage at a time, until everything
//! fits) and compiled again; [`Compiled::split`] then holds the program that was actually
//! compiled and the values carried between its passes. A program that fits is compiled
//! exactly as before.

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
use crate::split::{splittable, Split, Splitter};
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
    /// `Some` when the program did not fit in its own stages and was split into passes:
    /// `scalar`, `schedules` and `bytecode` are then those of `split.program`.
    pub split: Option<Split>,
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

/// Compile a program that passed [`texshade_vm::check()`] for `machine`, split into passes
/// when a stage does not fit (see the module doc).
pub fn compile(program: &Program, machine: &Machine) -> Result<Compiled, CompileError> {
    let first = match compile_unsplit(program, machine) {
        Err(CompileError::Schedule { stage, error }) if splittable(&error) => (stage, error),
        other => return other,
    };
    let mut splitter = Splitter::new(program);
    let mut refused = first;
    loop {
        let (stage, error) = refused;
        if let Err(why) = splitter.split_stage(&stage, machine) {
            let error = match error {
                SchedError::DoesNotFit { reason } => SchedError::DoesNotFit {
                    reason: format!("{reason}; {why}"),
                },
                e => e,
            };
            return Err(CompileError::Schedule { stage, error });
        }
        match compile_unsplit(&splitter.split.program, machine) {
            Ok(mut c) => {
                c.split = Some(splitter.split);
                return Ok(c);
            }
            Err(CompileError::Schedule { stage, error }) if splittable(&error) => {
                refused = (stage, error);
            }
            Err(e) => return Err(e),
        }
    }
}

/// Compile with the program's own stages, refusing a stage that does not fit.
pub fn compile_unsplit(program: &Program, machine: &Machine) -> Result<Compiled, CompileError> {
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
        split: None,
    })
}
