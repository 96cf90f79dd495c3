//! Multipass plans (paper sections 6.4 and 2.2): a shader as a sequence of fixed-function
//! multitexture passes composited through off-screen buffers, and what runs them.
//!
//! * [`target`]: the multitexture hardware, TOML with embedded defaults (1999 unsigned
//!   8-bit, and a float variant with signed buffers).
//! * [`plan`](mod@plan): the pass plan, its totals and its text form.
//! * [`exec`]: the combiner executor, per fragment: a pass's combiner chain, its
//!   composite into the destination buffer, the whole plan for one fragment.
//!
//! The plans are made by the compiler (`texshade_compiler::multipass`, which lowers the
//! optimised DAG); they live here, beside the bytecode, so that whoever draws with them
//! needs only this crate.
//!
//! # Invariants
//!
//! * Every pass of a [`Plan`] fits its target: at most `texture_units` textures (buffers
//!   read back included), `colour_inputs` colours, `constants` constants and
//!   `combiner_stages` stages, each of an op the target has.
//! * A buffer is written before any pass reads it; a blend only targets a buffer whose
//!   value no other pass reads; on `unorm8`, blends only combine unsigned values.

pub mod exec;
pub mod plan;
pub mod target;
mod text;

pub use plan::{Plan, PlanStats};
pub use target::{Target, TargetError};
pub use text::{PassView, PlanView, StageView};
