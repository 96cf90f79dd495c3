//! The scalar IR: one stage's work as per-component scalar operations, the unit the VLIW
//! machine issues (the paper's section 6.5: "separate specification of the operations on
//! each component").
//!
//! Produced by scalarising the optimised DAG ([`crate::dag`] -> [`crate::opt`] ->
//! [`crate::scalarise`]); consumed by the scheduler, the register allocator and the
//! bytecode emitter.
//!
//! # Invariants
//!
//! * `nodes` is in topological order: every [`Operand::Node`] names an earlier node.
//! * Every node is live: it reaches an output (dead code and dead components are gone).
//! * Each node performs exactly one [`ScalarOp`]; `shift: Some(s)` means its result goes
//!   through `clamp(x * 2^s)` (a finishing op), `None` means a raw intermediate (inside a
//!   scalarised `dot3`, `dot4` or `lerp`). Evaluating the nodes in order with
//!   [`ScalarOp::eval_finished`] gives, bit for bit, what the naive interpreter computes.
//! * Inputs are 4-vectors delivered once per fragment over the input bus; `used` says which
//!   components any node or output reads. Colour inputs arrive already clamped to [-1, 1];
//!   depth inputs arrive raw, in component 0.

use std::fmt;

use texshade_vm::program::COMPONENTS;
use texshade_vm::{Input, ParamId, ScalarOp, Shift, StageId};

#[cfg(test)]
pub(crate) mod fixtures;
pub mod values;

pub use values::{Value, Values};

/// Where a scalar operand comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Operand {
    /// The result of `nodes[i]`.
    Node(u32),
    /// Component `comp` of `inputs[input]`.
    Input { input: u16, comp: u8 },
    /// `consts[i]`, loaded into a register when the shader is bound.
    Const(u16),
    /// Component `comp` of a host-set param, loaded when the shader is bound.
    Param { param: ParamId, comp: u8 },
}

/// As messages name it: `node 3`, `input 2.r` (the timeline's `in 2`), `const 0`,
/// `param 1.g`.
impl fmt::Display for Operand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let letter = |c: u8| COMPONENTS[c as usize & 3];
        match *self {
            Operand::Node(i) => write!(f, "node {i}"),
            Operand::Input { input, comp } => write!(f, "input {input}.{}", letter(comp)),
            Operand::Const(i) => write!(f, "const {i}"),
            Operand::Param { param, comp } => write!(f, "param {}.{}", param.0, letter(comp)),
        }
    }
}

/// One scalar operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ScalarNode {
    pub op: ScalarOp,
    /// The first `op.arity()` entries are meaningful; the rest repeat the first.
    pub args: [Operand; 3],
    /// `Some(shift)`: the result rule applies; `None`: a raw intermediate.
    pub shift: Option<Shift>,
}

/// Where the coordinates of an input come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CoordSource {
    /// The interpolated coordinate set with this absolute index.
    Interpolated(u32),
    /// Result `index` (0 = top of the final stack) of an earlier stage, bound by `texgen`.
    Stage { stage: StageId, index: u32 },
}

/// One input of a stage: what it is, where its coordinates come from, which components
/// are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StageInput {
    pub input: Input,
    /// For texture samples, texture coordinates and depths: where the coordinates come
    /// from (after `texgen` rebinding). `None` for lights and the vertex colour.
    pub coords: Option<CoordSource>,
    /// Bit i set: component i is read.
    pub used: u8,
    /// Depth inputs deliver one raw f32 in component 0 and are never clamped.
    pub is_depth: bool,
}

/// A stage's results: the values it leaves for the output bus, each as four operands
/// (r, g, b, a). For the output stage this is the fragment colour (one value, before the
/// final [0, 1] clamp the output bus applies); for a stage feeding `texgen` it is the top
/// entries of its final stack, top first. A component nobody reads is `None`.
pub type ResultValue = [Option<Operand>; 4];

/// One stage in scalar form.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ScalarStage {
    pub name: String,
    pub id: Option<StageId>,
    pub inputs: Vec<StageInput>,
    pub consts: Vec<f32>,
    pub nodes: Vec<ScalarNode>,
    pub results: Vec<ResultValue>,
}

/// A whole program in scalar form: the stages that contribute to the fragment colour, in
/// the order they must run (a stage feeding `texgen` runs before its consumers).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ScalarProgram {
    pub stages: Vec<ScalarStage>,
    /// Index into `stages` of the stage whose result is the fragment colour.
    pub output: usize,
}

impl ScalarStage {
    /// Number of scalar operations.
    pub fn op_count(&self) -> usize {
        self.nodes.len()
    }

    /// Evaluate the stage on given input values (one 4-vector per input, in `inputs`
    /// order) and params: the reference semantics of the IR, used by tests of every pass
    /// after scalarisation. Returns the results, unread components as 0.
    pub fn eval(&self, inputs: &[[f32; 4]], params: &dyn Fn(ParamId) -> [f32; 4]) -> Vec<[f32; 4]> {
        let mut vals: Vec<f32> = Vec::with_capacity(self.nodes.len());
        let read = |vals: &[f32], o: Operand| -> f32 {
            match o {
                Operand::Node(i) => vals.get(i as usize).copied().unwrap_or(0.0),
                Operand::Input { input, comp } => inputs
                    .get(input as usize)
                    .map_or(0.0, |v| v[comp as usize & 3]),
                Operand::Const(i) => self.consts.get(i as usize).copied().unwrap_or(0.0),
                Operand::Param { param, comp } => {
                    texshade_vm::clamp(params(param)[comp as usize & 3])
                }
            }
        };
        for n in &self.nodes {
            let a = read(&vals, n.args[0]);
            let b = read(&vals, n.args[1]);
            let c = read(&vals, n.args[2]);
            vals.push(n.op.eval_finished(a, b, c, n.shift));
        }
        self.results
            .iter()
            .map(|r| r.map(|o| o.map_or(0.0, |o| read(&vals, o))))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operands_read_as_messages_name_them() {
        let shown = [
            Operand::Node(3),
            Operand::Input { input: 2, comp: 0 },
            Operand::Const(0),
            Operand::Param {
                param: ParamId(1),
                comp: 1,
            },
        ]
        .map(|o| o.to_string());
        assert_eq!(shown, ["node 3", "input 2.r", "const 0", "param 1.g"]);
    }
}
