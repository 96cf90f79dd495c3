//! Scheduling one [`ScalarStage`] onto a [`Machine`]: lower bounds, list scheduling of one
//! fragment, and modulo scheduling of successive fragments ("shader execution cycles can
//! be unrolled and overlapped", section 6.5 of the paper).
//!
//! # The timing model
//!
//! Everything is described on the timeline of **one processing element** (PE), with cycle
//! 0 the first cycle of a fragment. The PE starts a new fragment every II cycles, so
//! fragment `f` issues the bundle of cycle `t` at `f * II + t`. The PEs run the same
//! instruction stream out of step: PE `p` runs one cycle behind PE `p - 1`, i.e. its local
//! cycle `t` is global cycle `t + p`. Slots, register banks and ports are per PE; the
//! input and output buses are shared.
//!
//! * **Ops.** An op issued at cycle `t` reads its operands in cycle `t` (bank read ports
//!   of cycle `t`) and its result *lands* at cycle `t + latency`, using a write port of its
//!   bank in that cycle. A value that lands at cycle `c` can be read in cycle `c` (the
//!   write happens before the reads of a cycle).
//! * **Read-port broadcast.** A bank read port delivers one register per cycle to every
//!   consumer that wants it in that cycle: the port cost of a bank in a cycle is the number
//!   of *distinct registers* read from it, not the number of operand uses. So `mul x, x`
//!   costs one read, and two ops reading the same constant in one cycle cost one read.
//! * **Input bus.** Each distinct input is one bus transfer per fragment. The bus is
//!   shared by the PEs and no cycle belongs to one of them (SPEC section 3): a transfer
//!   at local cycle `t` of PE `p` is on the bus at global cycle `t + p`, so one PE's
//!   transfer at `t` is, over the PEs, a transfer in each of the global cycles `t, t +
//!   1, ..., t + PEs - 1`, modulo II in the steady state. The bus is valid when no
//!   global cycle carries more than `input_bus` transfers: with width 1 one PE's
//!   transfers are at least PEs cycles apart, circularly modulo II, and **II need not be
//!   a multiple of the PEs**. The II rows carry `inputs x PEs` transfers, so II >=
//!   `ceil(inputs x PEs / input_bus)` (SPEC: five inputs on the default machine give
//!   II >= 5 x 4 / 1 = 20). A transfer in cycle `t` lands its components (those the
//!   stage reads) in registers at cycle `t + 1`, each using a write port of its bank in
//!   that cycle.
//! * **Output bus.** Each result (a 4-vector) is one transfer, shared the same way
//!   (capacity `output_bus`), reading its components through the bank read ports of its
//!   cycle. The fragment's **length** is one more than its last cycle in use (normally
//!   the last output transfer).
//! * **Constants and params** are loaded into registers when the shader is bound
//!   ([`Preload`]); they live forever and are never written by the schedule.
//! * **Lifetimes.** A value occupies its register from the cycle it lands through the
//!   cycle of its last read. Under the modulo schedule the next fragment's copy lands II
//!   cycles later in the same register, so every lifetime must be at most II cycles; a
//!   longer one is handed on through a chain of scheduled copies (`copies`). When that
//!   does not fit, the kernel is unrolled instead (modulo variable expansion, `unroll`
//!   and [`crate::regalloc::mve`]): `k` copies of the schedule with their own registers,
//!   fragment `f` running copy `f mod k`, so that a value may live up to `k x II`
//!   cycles. Only when that does not fit either (the registers, or the read ports once
//!   each fragment's values are registers of their own) is the schedule retried at a
//!   higher II (at II >= length nothing overlaps), and the schedule says why
//!   ([`Schedule::expansion_refused`]).
//! * **Copies** ([`Origin::Copy`]) are raw `mov`s the scheduler adds; constants and params may be
//!   preloaded into more than one register.
//!
//! # The algorithm
//!
//! [`bounds`] computes the II lower bound (slots, aggregate read and write ports, the
//! input and output buses) and the length lower bound (critical path with the best
//! possible order of bus arrivals, the slots and read ports of late ops, the outputs from
//! their earliest ready cycles). [`modulo`] places inputs, ops and outputs one at a
//! time by critical-path height into a modulo reservation table (slots, each bank's read
//! and write ports, both buses), choosing each value's bank when it is placed (spreading
//! the operands of one op over banks, balancing live values). `rebalance` then moves
//! values between banks so that the banks' peaks of live values add up to little, and
//! [`crate::regalloc`] gives each value a register in its bank, seeing only lifetimes.
//! The search (`search.rs`) runs these steps in that order at II = bound, bound + 1,
//! ... (past the first eight the step doubles, and a schedule found so is brought down by
//! bisection) and falls back to the plain list schedule (II = its length, or more so that
//! no bus transfer meets the next fragment's) when no overlapped
//! schedule fits; if even that does not allocate, the stage does not fit
//! ([`SchedError::DoesNotFit`]). The vocabulary the steps share (registers, resources,
//! timings) is [`crate::timing`], below both the scheduler and the allocator.

pub mod bounds;
mod copies;
pub mod modulo;
mod rebalance;
mod search;
pub mod text;
mod unroll;

use std::fmt;

use serde::Serialize;

use texshade_vm::ScalarOp;

use crate::machine::Machine;
use crate::scalar::{Operand, ScalarStage};

pub use crate::timing::{Reg, Resource};
pub use bounds::Bounds;
pub use search::{placement, schedule, schedule_without_expansion, Placement};
pub use unroll::{CopyRegs, Expansion};

/// What a scheduled op does the work of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    /// `nodes[i]` of the stage.
    Node(u32),
    /// A `mov` (raw, `shift: None`, one source) the scheduler added to give a value a
    /// second register, in another bank (so that the operands of one op can be read
    /// through different banks' ports) or later in time (so that no register holds one
    /// value for more than II cycles).
    Copy,
}

impl Origin {
    /// The `node` field of the JSON form: the node's index, `u32::MAX` for a copy (the
    /// form the schedule goldens were written in).
    const COPY_INDEX: u32 = u32::MAX;
}

impl Serialize for Origin {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u32(match *self {
            Origin::Node(i) => i,
            Origin::Copy => Origin::COPY_INDEX,
        })
    }
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::Node(i) => write!(f, "node {i}"),
            Origin::Copy => f.write_str("a copy"),
        }
    }
}

fn serialize_op<S: serde::Serializer>(op: &ScalarOp, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(op.name())
}

/// One scheduled scalar op.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScheduledOp {
    pub slot: u32,
    /// The stage's node it computes, or a copy (`node` in the JSON form).
    #[serde(rename = "node")]
    pub origin: Origin,
    /// The op (its name in the JSON form).
    #[serde(serialize_with = "serialize_op")]
    pub op: ScalarOp,
    /// The result rule's shift, `None` for a raw intermediate.
    pub shift: Option<i8>,
    pub dst: Reg,
    /// One register per operand, `arity` of them, in operand order.
    pub srcs: Vec<Reg>,
}

impl ScheduledOp {
    /// The stage's node it computes (`None` for a copy).
    pub fn node(&self) -> Option<u32> {
        match self.origin {
            Origin::Node(i) => Some(i),
            Origin::Copy => None,
        }
    }
}

/// The ops issued in one cycle of a fragment.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Bundle {
    pub cycle: u32,
    pub ops: Vec<ScheduledOp>,
}

/// One input bus transfer: in `cycle`, landing in the registers at `cycle + 1`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Arrival {
    pub cycle: u32,
    /// Index into the stage's `inputs`.
    pub input: u16,
    /// (component, register) for each component the stage reads.
    pub components: Vec<(u8, Reg)>,
}

/// One output bus transfer of a result, reading its components in `cycle`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OutputTransfer {
    pub cycle: u32,
    /// Index into the stage's `results`.
    pub result: u32,
    /// The register of each component; `None` for an unread component (sent as 0).
    pub components: [Option<Reg>; 4],
}

/// What a preloaded register holds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PreloadValue {
    Const { index: u16, value: f32 },
    Param { param: u16, comp: u8 },
}

/// A register loaded when the shader is bound.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Preload {
    pub reg: Reg,
    pub value: PreloadValue,
}

/// One part of the II lower bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct BoundPart {
    pub resource: Resource,
    pub cycles: u32,
}

/// A stage scheduled on a machine. See the module doc for the timing model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Schedule {
    pub stage: String,
    pub machine: Machine,
    /// Cycles per fragment per processing element.
    pub ii: u32,
    pub ii_lower_bound: u32,
    /// The resource whose bound is `ii_lower_bound`.
    pub ii_binding: Resource,
    /// What raised II above the bound (`None` when II = bound).
    pub ii_raised_by: Option<Resource>,
    pub ii_bounds: Vec<BoundPart>,
    /// Cycles of one fragment.
    pub length: u32,
    pub length_lower_bound: u32,
    /// What delayed the critical path beyond the bound (`None` when length = bound).
    pub length_held_by: Option<Resource>,
    /// Peak live scalars in the steady state (MaxLive), preloads included.
    pub registers: u32,
    /// Distinct physical registers the schedule names.
    pub registers_used: u32,
    /// Why more registers are named than MaxLive + 1 (`None` when within it).
    pub registers_held_by: Option<Resource>,
    pub passes: u32,
    /// Issued ops / (II x issue slots).
    pub slot_utilisation: f64,
    /// Fragments per cycle of the whole machine: PEs / II.
    pub fragments_per_cycle: f64,
    /// Non-empty bundles in cycle order.
    pub bundles: Vec<Bundle>,
    pub arrivals: Vec<Arrival>,
    pub outputs: Vec<OutputTransfer>,
    pub preloads: Vec<Preload>,
    /// Modulo variable expansion: the registers of the other copies of the kernel
    /// (`unroll`), `None` when one copy serves every fragment.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expansion: Option<Expansion>,
    /// Why expansion was not used at a lower II than this one (II was raised instead).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expansion_refused: Option<String>,
}

/// Why a stage could not be scheduled.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SchedError {
    /// The stage breaks an invariant of the scalar IR.
    InvalidStage(String),
    /// No valid single-pass schedule exists on this machine (as far as the scheduler can
    /// tell); the reason says what does not fit.
    DoesNotFit { reason: String },
}

impl fmt::Display for SchedError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SchedError::InvalidStage(r) => write!(f, "invalid scalar stage: {r}"),
            SchedError::DoesNotFit { reason } => {
                write!(f, "stage does not fit in one pass: {reason}")
            }
        }
    }
}

impl std::error::Error for SchedError {}

/// Check the operand indices of a stage (the scalar IR's invariants the scheduler relies
/// on), so that later code may index without checks.
pub fn validate(stage: &ScalarStage) -> Result<(), SchedError> {
    // `what` names the reader, formatted only for the error.
    let check = |o: Operand, before: usize, what: &dyn Fn() -> String| -> Result<(), SchedError> {
        let ok = match o {
            Operand::Node(i) => (i as usize) < before,
            Operand::Input { input, comp } => (input as usize) < stage.inputs.len() && comp < 4,
            Operand::Const(i) => (i as usize) < stage.consts.len(),
            Operand::Param { comp, .. } => comp < 4,
        };
        if ok {
            Ok(())
        } else {
            Err(SchedError::InvalidStage(format!(
                "{} reads {o}, which does not exist",
                what()
            )))
        }
    };
    if stage.inputs.len() > usize::from(u16::MAX) || stage.nodes.len() > u32::MAX as usize / 2 {
        return Err(SchedError::InvalidStage("stage too large".into()));
    }
    for (i, n) in stage.nodes.iter().enumerate() {
        for &a in &n.args[..n.op.arity()] {
            check(a, i, &|| format!("node {i}"))?;
        }
    }
    for (r, res) in stage.results.iter().enumerate() {
        for o in res.iter().flatten() {
            check(*o, stage.nodes.len(), &|| format!("result {r}"))?;
        }
    }
    Ok(())
}

/// [`validate`], then whether the machine reads the stage's inputs in one pass: what the
/// heuristic search and the exact mode both check before they schedule.
pub fn check_stage(stage: &ScalarStage, machine: &Machine) -> Result<(), SchedError> {
    validate(stage)?;
    if let Some(max) = machine.max_inputs_per_pass {
        if stage.inputs.len() as u64 > u64::from(max) {
            return Err(SchedError::DoesNotFit {
                reason: format!(
                    "{} inputs, the machine reads at most {max} per pass",
                    stage.inputs.len()
                ),
            });
        }
    }
    Ok(())
}

/// The distinct operands of a list, in first-use order.
pub(crate) fn distinct(ops: impl IntoIterator<Item = Operand>) -> Vec<Operand> {
    let mut v: Vec<Operand> = Vec::new();
    for o in ops {
        if !v.contains(&o) {
            v.push(o);
        }
    }
    v
}

/// True for values loaded when the shader is bound.
pub(crate) fn is_preload(o: Operand) -> bool {
    matches!(o, Operand::Const(_) | Operand::Param { .. })
}
