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
//!   shared round-robin: PE `p` owns the global cycles `g` with `g mod PEs == p`, which in
//!   its own timeline are the cycles `t` with `t mod PEs == 0`, whatever `p` is. In each
//!   owned cycle a PE may start up to `input_bus` transfers. A transfer in cycle `t` lands
//!   its components (those the stage reads) in registers at cycle `t + 1`, each using a
//!   write port of its bank in that cycle. Because fragment `f`'s transfers must also fall
//!   on owned cycles, **II is a multiple of the number of PEs** whenever the stage has an
//!   input or a result: a stage with `k` inputs needs `ceil(k / input_bus)` owned cycles,
//!   so II >= `ceil(k / input_bus) * PEs` (SPEC: five inputs on the default machine give
//!   II >= 5 x 4 / 1 = 20).
//! * **Output bus.** Each result (a 4-vector) is one transfer, started on an owned cycle
//!   (same rule, capacity `output_bus`), reading its components through the bank read
//!   ports of that cycle. The fragment's **length** is one more than its last cycle in use
//!   (normally the last output transfer).
//! * **Constants and params** are loaded into registers when the shader is bound
//!   ([`Preload`]); they live forever and are never written by the schedule.
//! * **Lifetimes.** A value occupies its register from the cycle it lands through the
//!   cycle of its last read. Under the modulo schedule the next fragment's copy lands II
//!   cycles later in the same register, so every lifetime must be at most II cycles; a
//!   longer one is handed on through a chain of scheduled copies (`copies`), and when
//!   that does not fit either the schedule is retried at a higher II (at II >= length
//!   nothing overlaps).
//! * **Copies** ([`COPY`]) are raw `mov`s the scheduler adds; constants and params may be
//!   preloaded into more than one register.
//!
//! # The algorithm
//!
//! [`bounds`] computes the II lower bound (slots, aggregate read and write ports, the
//! input and output buses) and the length lower bound (critical path with the best
//! possible order of bus arrivals). [`modulo`] places inputs, ops and outputs one at a
//! time by critical-path height into a modulo reservation table (slots, each bank's read
//! and write ports, both buses), choosing each value's bank when it is placed (spreading
//! the operands of one op over banks, balancing live values). [`crate::regalloc`] then
//! gives each value a register in its bank. The driver tries II = bound, bound + PEs, ...
//! and falls back to the plain list schedule (II = its length) when no overlapped schedule
//! fits; if even that does not allocate, the stage does not fit ([`SchedError::DoesNotFit`]).

pub mod bounds;
mod copies;
pub mod modulo;
pub mod text;

use std::collections::BTreeMap;
use std::fmt;

use serde::Serialize;

use texshade_vm::ScalarOp;

use crate::machine::Machine;
use crate::regalloc;
use crate::scalar::{Operand, ScalarStage};
use crate::timing::Timing;
use copies::{Augmented, Plan};

pub use crate::timing::{Reg, Resource};
pub use bounds::Bounds;

/// The `node` of a scheduled copy: a `mov` (raw, `shift: None`, one source) the
/// scheduler added to give a value a second register, in another bank (so that the
/// operands of one op can be read through different banks' ports) or later in time (so
/// that no register holds one value for more than II cycles).
pub const COPY: u32 = u32::MAX;

/// One scheduled scalar op.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScheduledOp {
    pub slot: u32,
    /// Index into the stage's `nodes`, or [`COPY`].
    pub node: u32,
    /// The op's name (`ScalarOp::name`).
    pub op: &'static str,
    /// The result rule's shift, `None` for a raw intermediate.
    pub shift: Option<i8>,
    pub dst: Reg,
    /// One register per operand, `arity` of them, in operand order.
    pub srcs: Vec<Reg>,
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

/// The II step: a multiple of the PEs when a bus is used (see the module doc).
pub(crate) fn ii_step(stage: &ScalarStage, machine: &Machine) -> u32 {
    if stage.inputs.is_empty() && stage.results.is_empty() {
        1
    } else {
        machine.processing_elements
    }
}

/// Schedule a stage: the best overlapped schedule the heuristics find, allocated and
/// ready for the verifier.
pub fn schedule(stage: &ScalarStage, machine: &Machine) -> Result<Schedule, SchedError> {
    search(stage, machine, None)
}

/// Where [`schedule`] settles before its final register allocation: the stage with the
/// copies it added, the placer's timing (before [`regalloc::rebalance`] moves values
/// between banks) and II. For timing placement and allocation apart (`benches/stages.rs`,
/// `allocate/`).
#[derive(Clone)]
pub struct Placement {
    aug: Augmented,
    timing: Timing,
    ii: u32,
}

impl Placement {
    pub fn ii(&self) -> u32 {
        self.ii
    }

    /// The allocation [`schedule`] ends with: rebalance the banks (which moves values in
    /// the timing, hence by value: clone a placement to allocate it again), then a
    /// register for every value.
    pub fn allocate(
        mut self,
        machine: &Machine,
    ) -> Result<regalloc::Allocation, regalloc::AllocError> {
        allocate(&self.aug.stage, machine, &mut self.timing, self.ii).map(|(regs, _)| regs)
    }
}

/// [`schedule`]'s search, keeping the placement it ends with.
pub fn placement(stage: &ScalarStage, machine: &Machine) -> Result<Placement, SchedError> {
    let mut kept = None;
    search(stage, machine, Some(&mut kept))?;
    kept.ok_or_else(|| SchedError::DoesNotFit {
        reason: "the search ended without a placement".into(),
    })
}

/// Try II = bound, bound + step, ... below the list schedule's length, then the list
/// schedule itself. With `keep`, each placement is copied there before it is allocated,
/// so it holds the one the schedule was built from.
fn search(
    stage: &ScalarStage,
    machine: &Machine,
    mut keep: Option<&mut Option<Placement>>,
) -> Result<Schedule, SchedError> {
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
    let bounds = bounds::compute(stage, machine);
    let preloads = modulo::preload_values(stage);
    if preloads.len() as u64 > u64::from(machine.registers()) {
        return Err(SchedError::DoesNotFit {
            reason: format!(
                "{} constants and params need a register each, the machine has {} registers",
                preloads.len(),
                machine.registers()
            ),
        });
    }
    let step = ii_step(stage, machine);
    // Clash fixes found for the list schedule hold at every II; lifetime splits are
    // made per II.
    let mut base = Plan::default();
    let memo = modulo::PreloadMemo::default();
    let (list_aug, list) = attempt(stage, machine, None, &bounds, &mut base, &memo)
        .map_err(|f| SchedError::DoesNotFit { reason: f.reason })?;
    let cap = list.length.div_ceil(step).max(1) * step;
    let cap = cap.max(bounds.ii);
    let mut raised_by = None;
    let mut ii = bounds.ii;
    while ii < cap {
        let mut plan = base.clone();
        match attempt(stage, machine, Some(ii), &bounds, &mut plan, &memo) {
            Ok((aug, mut timing)) => {
                keep_placement(&mut keep, &aug, &timing, ii);
                match allocate(&aug.stage, machine, &mut timing, ii) {
                    Ok(regs) => {
                        return Ok(build(
                            stage, &aug, machine, &bounds, &timing, &regs, ii, raised_by,
                        ))
                    }
                    Err(_) => raised_by = raised_by.or(Some(Resource::Registers)),
                }
            }
            Err(f) => raised_by = raised_by.or(Some(f.resource)),
        }
        ii += step;
    }
    if cap > bounds.ii && raised_by.is_none() {
        raised_by = Some(Resource::Slots);
    }
    let mut list = list;
    keep_placement(&mut keep, &list_aug, &list, cap);
    match allocate(&list_aug.stage, machine, &mut list, cap) {
        Ok(regs) => Ok(build(
            stage, &list_aug, machine, &bounds, &list, &regs, cap, raised_by,
        )),
        Err(e) => Err(SchedError::DoesNotFit {
            reason: e.to_string(),
        }),
    }
}

fn keep_placement(
    keep: &mut Option<&mut Option<Placement>>,
    aug: &Augmented,
    timing: &Timing,
    ii: u32,
) {
    if let Some(k) = keep {
        **k = Some(Placement {
            aug: aug.clone(),
            timing: timing.clone(),
            ii,
        });
    }
}

/// Bank clashes fixed per placement attempt, at most.
const MAX_CLASH_FIXES: u32 = 16;
/// Rounds of lifetime splitting per II, at most.
const MAX_SPLIT_ROUNDS: u32 = 8;

/// Place the stage at `ii` (`None`: list schedule), adding copies and duplicated
/// preloads to `plan` where a bank clash or a lifetime longer than II calls for them.
/// `memo` carries the preloads' banks from one placement of a stage to the next.
fn attempt(
    stage: &ScalarStage,
    machine: &Machine,
    ii: Option<u32>,
    bounds: &Bounds,
    plan: &mut Plan,
    memo: &modulo::PreloadMemo,
) -> Result<(Augmented, Timing), modulo::Failure> {
    let (mut clash_fixes, mut splits) = (0, 0);
    loop {
        let aug = plan.materialise(stage);
        let b = if plan.is_empty() {
            bounds.clone()
        } else {
            let (node_height, input_height) = bounds::heights(&aug.stage, machine);
            Bounds {
                node_height,
                input_height,
                ..bounds.clone()
            }
        };
        let opts = modulo::Options {
            not_before: &aug.not_before,
            long_lifetimes: false,
            preloads: Some(memo),
        };
        let failure = match modulo::place(&aug.stage, machine, ii, &b, opts) {
            Ok(t) => return Ok((aug, t)),
            Err(f) => f,
        };
        if let Some(v) = failure.clash {
            if clash_fixes < MAX_CLASH_FIXES && plan.fix_clash(stage, &aug, v) {
                clash_fixes += 1;
                continue;
            }
            return Err(failure);
        }
        if let (Some(ii), Resource::Registers) = (ii, failure.resource) {
            if splits < MAX_SPLIT_ROUNDS {
                let trial = modulo::Options {
                    long_lifetimes: true,
                    ..opts
                };
                match modulo::place(&aug.stage, machine, Some(ii), &b, trial) {
                    Ok(t) => {
                        let lat = machine.latency(ScalarOp::Mov);
                        if plan.split_lifetimes(stage, &aug, &t, ii, lat) {
                            splits += 1;
                            continue;
                        }
                    }
                    Err(modulo::Failure { clash: Some(v), .. })
                        if clash_fixes < MAX_CLASH_FIXES && plan.fix_clash(stage, &aug, v) =>
                    {
                        clash_fixes += 1;
                        continue;
                    }
                    Err(_) => {}
                }
            }
        }
        return Err(failure);
    }
}

/// Rebalance the banks for registers, then allocate; the allocation knows what kept it
/// above MaxLive + 1.
fn allocate(
    stage: &ScalarStage,
    machine: &Machine,
    timing: &mut Timing,
    ii: u32,
) -> Result<(regalloc::Allocation, Option<Resource>), regalloc::AllocError> {
    let blocked = regalloc::rebalance(stage, machine, timing, ii);
    let regs = regalloc::allocate(stage, machine, timing, ii)?;
    let held = if regs.used <= regs.max_live + 1 {
        None
    } else if regs.bank_peaks > regs.max_live + 1 {
        // The banks' peaks do not line up: the ports kept values where they are.
        Some(blocked.unwrap_or(Resource::ReadPorts))
    } else {
        // Lifetimes wrap around the II circle and do not pack into that many registers.
        Some(Resource::Registers)
    };
    Ok((regs, held))
}

#[allow(clippy::too_many_arguments)]
fn build(
    stage: &ScalarStage,
    aug: &Augmented,
    machine: &Machine,
    bounds: &Bounds,
    timing: &Timing,
    (regs, registers_held_by): &(regalloc::Allocation, Option<Resource>),
    ii: u32,
    ii_raised_by: Option<Resource>,
) -> Schedule {
    let reg = |o: Operand| regs.reg[&o];
    let mut by_cycle: BTreeMap<u32, Vec<ScheduledOp>> = BTreeMap::new();
    for (i, n) in aug.stage.nodes.iter().enumerate() {
        let cycle = timing.issue[i];
        let ops = by_cycle.entry(cycle).or_default();
        ops.push(ScheduledOp {
            slot: 0,
            node: aug.origin[i].unwrap_or(COPY),
            op: n.op.name(),
            shift: n.shift.map(|s| s.get()),
            dst: reg(Operand::Node(i as u32)),
            srcs: n.args[..n.op.arity()].iter().map(|&a| reg(a)).collect(),
        });
    }
    let bundles: Vec<Bundle> = by_cycle
        .into_iter()
        .map(|(cycle, mut ops)| {
            for (s, op) in ops.iter_mut().enumerate() {
                op.slot = s as u32;
            }
            Bundle { cycle, ops }
        })
        .collect();
    let arrivals = timing
        .arrival
        .iter()
        .enumerate()
        .map(|(i, &cycle)| Arrival {
            cycle,
            input: i as u16,
            components: (0..4u8)
                .filter_map(|comp| {
                    let o = Operand::Input {
                        input: i as u16,
                        comp,
                    };
                    regs.reg.get(&o).map(|&r| (comp, r))
                })
                .collect(),
        })
        .collect();
    let outputs = aug
        .stage
        .results
        .iter()
        .enumerate()
        .map(|(r, res)| OutputTransfer {
            cycle: timing.output[r],
            result: r as u32,
            components: res.map(|c| c.map(reg)),
        })
        .collect();
    let preloads = modulo::preload_values(&aug.stage)
        .into_iter()
        .map(|o| Preload {
            reg: reg(o),
            value: match aug.original_preload(o) {
                Operand::Const(index) => PreloadValue::Const {
                    index,
                    value: stage.consts[index as usize],
                },
                Operand::Param { param, comp } => PreloadValue::Param {
                    param: param.0,
                    comp,
                },
                _ => unreachable!("preload_values yields only consts and params"),
            },
        })
        .collect();
    let slots = f64::from(ii) * f64::from(machine.issue_slots);
    Schedule {
        stage: stage.name.clone(),
        machine: machine.clone(),
        ii,
        ii_lower_bound: bounds.ii,
        ii_binding: bounds.binding,
        ii_raised_by: if ii > bounds.ii { ii_raised_by } else { None },
        ii_bounds: bounds.parts.clone(),
        length: timing.length,
        length_lower_bound: bounds.length,
        length_held_by: timing.length_held_by,
        registers: regs.max_live,
        registers_used: regs.used,
        registers_held_by: *registers_held_by,
        passes: 1,
        slot_utilisation: aug.stage.nodes.len() as f64 / slots,
        fragments_per_cycle: f64::from(machine.processing_elements) / f64::from(ii),
        bundles,
        arrivals,
        outputs,
        preloads,
    }
}
