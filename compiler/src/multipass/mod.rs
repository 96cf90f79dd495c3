//! The multipass fallback (paper sections 6.4 and 2.2): a shader as a sequence of
//! fixed-function multitexture passes composited through off-screen buffers.
//!
//! * [`target`]: the multitexture hardware, TOML with embedded defaults (1999 unsigned
//!   8-bit, and a float variant with signed buffers).
//! * [`lower`]: the optimised DAG partitioned into passes ([`plan()`]).
//! * [`plan`](mod@plan): the pass plan, its totals and its text form.
//! * [`exec`]: the executor of the plan per fragment, for measuring error against the
//!   naive interpreter.
//!
//! The target, the plan and the executor are [`texshade_vm::multipass`]'s (a renderer runs
//! plans without the compiler), re-exported here under their old paths; the lowering is
//! this crate's.
//!
//! # Invariants
//!
//! * Every pass of a [`Plan`] fits its target: at most `texture_units` textures (buffers
//!   read back included), `colour_inputs` colours, `constants` constants and
//!   `combiner_stages` stages, each of an op the target has.
//! * A buffer is written before any pass reads it; a blend only targets a buffer whose
//!   value no other pass reads; on `unorm8`, blends only combine unsigned values.
//! * On `float32` the plan's result equals the naive interpreter bit for bit (every stage
//!   is one vm op, f32 buffers store exactly, split `mad` and split positive shifts are
//!   exact), except that a shift below the target's `min_shift` is applied in steps and
//!   may round a subnormal result twice (see [`lower`]).

pub mod lower;

pub use lower::{plan, Assumptions, Refusal};
pub use texshade_vm::multipass::{exec, plan, target};
pub use texshade_vm::multipass::{Plan, PlanStats, Target, TargetError};

use texshade_vm::Program;

/// Build, optimise and plan a checked program.
pub fn plan_program(
    program: &Program,
    target: &Target,
    assume: &Assumptions,
) -> Result<Plan, Refusal> {
    let dag = crate::dag::build(program).map_err(|e| Refusal {
        reason: e.to_string(),
    })?;
    let (dag, _) = crate::opt::optimise(&dag);
    plan(&dag, target, assume)
}
