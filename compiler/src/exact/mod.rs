//! The exact mode (`texshade compile --exact`): the least II, then the least length at
//! that II, by a branch and bound of its own on the machine model of SPEC section 3, as
//! the yardstick the heuristic scheduler ([`crate::sched`]) is measured against.
//!
//! # What is searched
//!
//! Every schedule of the model in which each value the schedule writes (an op's result,
//! a landed input component) has one register for its whole lifetime, and constants and
//! params are preloaded into one register or more (any banks): the *copy-free*
//! schedules. The model is the verifier's ([`crate::verify`]): issue slots; each bank's
//! read ports (distinct registers per cycle, the port broadcasts) and write ports;
//! registers per bank, lifetimes from landing through the last read on the II circle
//! (at most II cycles, no modulo variable expansion); an input or output transfer at
//! local cycle `t` occupies the shared bus at `t .. t + PEs - 1` modulo II, at most the
//! bus width per cycle; II need not be a multiple of the PEs.
//!
//! Copies (`mov`s that hand a value to a second register) are outside the search. The
//! heuristic schedule, which may have them, is the fallback: the better of the two is
//! returned, and [`Report::source`] says which. "Optimal" in a [`Report`] means that no
//! copy-free schedule is better (the search was exhaustive), and the lower bounds are
//! bounds over copy-free schedules; [`Report::ii_resource_bound`] and
//! [`Report::length_resource_bound`] are valid for every schedule of the model, copies
//! included.
//!
//! # How
//!
//! II from the resource bound upward; at each II a depth-first search (`search`) over
//! the items (transfers and ops) in a topological order by estimated start, each given
//! a cycle and banks, booked in modulo reservation tables, with windows from difference
//! constraints (a copy-free value is read within II - 1 cycles of landing, so every
//! data edge spans at most its delay plus II - 1), read-port clashes and bank symmetry.
//! A search that ends without a schedule proves the II infeasible for copy-free
//! schedules; one that runs out of its share of the time leaves the II open and the next
//! is tried. Before it, at each II, the same search runs for a third of the share on the
//! machine with its banks pooled into one (`relaxed`: every schedule of the machine is
//! one of the pool, and the pool's tree has no choice of banks): where that one runs to
//! its end, it proves the II infeasible, or its shortest schedule is a lower bound on
//! the length at that II. The least length at which the root of the tree passes the
//! search's tests (windows, rows, registers) is a lower bound too.
//! At the first II with a schedule, the same search goes on with the length limit one
//! below the best found, until it is exhausted (the length is optimal) or the time
//! limit passes (the gap is reported). Every schedule is checked by the verifier before
//! it is returned.

mod problem;
mod search;

use std::time::{Duration, Instant};

use serde::Serialize;

use crate::compile::{compile, CompileError, Compiled};
use crate::emit::emit;
use crate::machine::Machine;
use crate::scalar::{Operand, ScalarStage};
use crate::sched::{
    self, check_stage, Arrival, BoundPart, Bundle, Origin, OutputTransfer, Preload, PreloadValue,
    Reg, SchedError, Schedule, ScheduledOp,
};
use crate::timing::Resource;
use crate::verify::verify;
use problem::{Kind, Problem, Src};
use search::{Solution, Solver};

/// How long to search, and from what.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Per stage.
    pub time_limit: Duration,
    /// Start from the heuristic schedule (and return it when the search finds nothing
    /// better). Off, the result is the search's alone (for tests that use the exact
    /// mode as an oracle of the heuristic).
    pub use_heuristic: bool,
    /// Let the search copy values read by many ops (4 or more) to other registers, as
    /// the heuristic does for a value that must outlive II. Off by default: with it the
    /// search is over copy-free schedules plus those copies, and its proofs hold there.
    pub copies: bool,
    /// Start the II search here rather than at the resource bound (the IIs below are
    /// then not searched, and II is not claimed optimal unless it meets the bound).
    pub first_ii: Option<u32>,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            time_limit: Duration::from_secs(10),
            use_heuristic: true,
            copies: false,
            first_ii: None,
        }
    }
}

/// With [`Options::copies`], values read by this many ops may be copied.
const COPY_READERS: usize = 4;

/// Which search produced the schedule returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Found {
    /// The exact search (a copy-free schedule).
    Exact,
    /// The heuristic scheduler: the search found nothing better in its time.
    Heuristic,
}

/// What the exact mode found for one stage, and what it proved.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub stage: String,
    pub source: Found,
    pub ii: u32,
    pub length: u32,
    /// No copy-free schedule has a smaller II (the searches below it were exhaustive, or
    /// II meets the resource bound).
    pub ii_optimal: bool,
    /// At this II, no copy-free schedule is shorter.
    pub length_optimal: bool,
    /// The least II not excluded: the resource bound, raised past every II the search
    /// proved infeasible (for copy-free schedules).
    pub ii_lower_bound: u32,
    /// A lower bound on the length at `ii` (the best when `length_optimal`).
    pub length_lower_bound: u32,
    /// The II bound of `Problem`'s resources, valid for every schedule.
    pub ii_resource_bound: u32,
    /// The critical-path and bus bound on the length, valid for every schedule.
    pub length_resource_bound: u32,
    /// `ii - ii_lower_bound` and `length - length_lower_bound`.
    pub ii_gap: u32,
    pub length_gap: u32,
    /// The heuristic scheduler's II and length, when it was run.
    pub heuristic_ii: Option<u32>,
    pub heuristic_length: Option<u32>,
    /// Search nodes visited and wall time spent.
    pub nodes: u64,
    pub seconds: f64,
    pub time_limit_seconds: f64,
}

impl Report {
    /// Both II and length proven optimal.
    pub fn optimal(&self) -> bool {
        self.ii_optimal && self.length_optimal
    }
}

/// A schedule the exact mode returns, verified, with its report.
#[derive(Clone, Debug)]
pub struct Exact {
    pub schedule: Schedule,
    pub report: Report,
}

/// The exact mode on one stage. `heuristic` is the heuristic scheduler's schedule of
/// it, if known (with [`Options::use_heuristic`] and `None`, it is computed here).
pub fn solve(
    stage: &ScalarStage,
    machine: &Machine,
    opts: Options,
    heuristic: Option<&Schedule>,
) -> Result<Exact, SchedError> {
    let t0 = Instant::now();
    let deadline = t0 + opts.time_limit;
    check_stage(stage, machine)?;
    let computed;
    let heur: Option<&Schedule> = match heuristic {
        Some(h) if opts.use_heuristic => Some(h),
        None if opts.use_heuristic => {
            computed = sched::schedule(stage, machine).ok();
            computed.as_ref()
        }
        _ => None,
    };
    let mut prob =
        Problem::new(stage, machine).map_err(|reason| SchedError::DoesNotFit { reason })?;
    if opts.copies {
        prob.allow_copies(COPY_READERS);
    }
    // The heuristic's bounds (`sched::bounds`) are bounds of the same model, valid for
    // every schedule (each is documented with its argument there, and
    // `tests/exact.rs` checks that no exact optimum beats them); where they are tighter
    // than the problem's own, a search need not try to go below them (brdf1 on the
    // default machine spent its whole time limit looking for length 11 under the
    // heuristic's bound of 12).
    let sb = sched::bounds::compute(stage, machine);
    prob.ii_bound = prob.ii_bound.max(sb.ii);
    prob.length_bound = prob.length_bound.max(sb.length);
    if machine.register_banks > 64 {
        return Err(SchedError::DoesNotFit {
            reason: "the exact mode handles at most 64 banks".into(),
        });
    }
    let cap = heur.map_or(u32::MAX / 8, |h| h.ii);
    let mut lb = prob.ii_bound;
    let mut chain = true;
    let mut found: Option<(Solution, bool)> = None;
    let mut nodes = 0;
    let pooled = relaxed(machine);
    // At the heuristic's II: the relaxation proved that nothing shorter exists.
    let mut heur_proved = false;
    // (II, a lower bound on the length at that II) from an exhausted relaxation.
    let mut ii_floor: Option<(u32, u32)> = None;
    let mut ii = prob.ii_bound;
    if let Some(f) = opts.first_ii.filter(|&f| f > prob.ii_bound) {
        ii = f;
        chain = false;
    }
    while ii <= cap {
        let now = Instant::now();
        if now >= deadline {
            break;
        }
        let left = deadline - now;
        let share = left / (cap - ii + 1).clamp(1, 4);
        let mut limit = horizon(&prob, ii);
        if let Some(h) = heur.filter(|h| h.ii == ii) {
            // At the heuristic's II only a shorter schedule is of use.
            limit = limit.min(h.length.saturating_sub(1));
        }
        if limit < prob.length_bound {
            // Nothing at this II is that short (the heuristic's schedule meets the bound).
            if chain {
                lb = ii + 1;
            }
            heur_proved = true;
            break;
        }
        // The one-bank relaxation first (see `relaxed`): its tree has no choice of banks,
        // so it often runs to its end where the full search cannot. (Not with copies:
        // the search copies a value only to another bank.)
        let mut floor = prob.length_bound;
        let relax_until = now + share / 3;
        let out = (!opts.copies).then(|| {
            Solver::new(&prob, &pooled, ii, limit, prob.length_bound).run(relax_until, relax_until)
        });
        nodes += out.as_ref().map_or(0, |o| o.nodes);
        if let Some(out) = out.filter(|o| o.exhausted) {
            match &out.best {
                // Nothing within the limit even with the banks pooled.
                None => {
                    if chain {
                        lb = ii + 1;
                    }
                    if heur.is_some_and(|h| h.ii == ii) {
                        heur_proved = true;
                        break;
                    }
                    ii += 1;
                    continue;
                }
                // No schedule at this II is shorter than the relaxation's shortest.
                Some(r) => {
                    floor = floor.max(r.length);
                    ii_floor = Some((ii, floor));
                }
            }
        }
        let solver = Solver::new(&prob, machine, ii, limit, floor);
        let out = solver.run(now + share, deadline);
        nodes += out.nodes;
        if let Some(sol) = out.best {
            found = Some((sol, out.exhausted));
            break;
        }
        if out.exhausted && chain {
            lb = ii + 1;
        } else {
            chain = false;
        }
        ii += 1;
    }
    let heur_at = |h: &Schedule| (h.ii, h.length);
    let exact = found.map(|(sol, ex)| (build(stage, machine, &prob, &sol, lb), ex));
    let (schedule, source, length_proved) = match (exact, heur) {
        (Some((s, ex)), Some(h)) if heur_at(h) < (s.ii, s.length) => {
            // The heuristic did better (with copies); the search proved what it proved
            // at its own II only.
            let same = s.ii == h.ii;
            (h.clone(), Found::Heuristic, same && ex)
        }
        (Some((s, ex)), _) => (s, Found::Exact, ex),
        (None, Some(h)) => {
            // Nothing copy-free beat it; at its II the search was exhaustive when `lb`
            // passed every II below it and the limit was its length.
            let ex = chain && (ii > h.ii || heur_proved);
            (h.clone(), Found::Heuristic, ex)
        }
        (None, None) => {
            return Err(SchedError::DoesNotFit {
                reason: format!(
                    "the exact search found no {}schedule within {:.1} s",
                    if opts.copies { "" } else { "copy-free " },
                    opts.time_limit.as_secs_f64()
                ),
            })
        }
    };
    verify(stage, machine, &schedule).map_err(|v| {
        SchedError::InvalidStage(format!(
            "the exact mode's schedule failed verification: {v}"
        ))
    })?;
    let lb = lb.min(schedule.ii);
    let ii_optimal = lb == schedule.ii;
    let length_optimal = ii_optimal && (length_proved || schedule.length <= prob.length_bound);
    let floor_here = ii_floor
        .filter(|&(at, _)| at == schedule.ii)
        .map_or(prob.length_bound, |(_, f)| f);
    // The least length whose root passes the search's tests at this II is a bound too.
    let floor_here = (floor_here..schedule.length)
        .find(|&l| Solver::new(&prob, machine, schedule.ii, l, l).root_ok())
        .unwrap_or(schedule.length)
        .max(floor_here);
    let length_optimal = length_optimal || (ii_optimal && schedule.length <= floor_here);
    let length_lower_bound = if length_optimal {
        schedule.length
    } else {
        floor_here.min(schedule.length)
    };
    let report = Report {
        stage: stage.name.clone(),
        source,
        ii: schedule.ii,
        length: schedule.length,
        ii_optimal,
        length_optimal,
        ii_lower_bound: lb,
        length_lower_bound,
        ii_resource_bound: prob.ii_bound,
        length_resource_bound: prob.length_bound,
        ii_gap: schedule.ii - lb,
        length_gap: schedule.length - length_lower_bound,
        heuristic_ii: heur.map(|h| h.ii),
        heuristic_length: heur.map(|h| h.length),
        nodes,
        seconds: t0.elapsed().as_secs_f64(),
        time_limit_seconds: opts.time_limit.as_secs_f64(),
    };
    Ok(Exact { schedule, report })
}

/// The machine with its banks pooled into one: as many registers, read ports and write
/// ports as all of them together. Every schedule of `m` is one of the pooled machine
/// (a bank's reads and writes in a cycle are among all banks'; registers of distinct
/// banks are distinct registers of the pool; reading one preload from two banks in a
/// cycle costs two events there and one here), so where the search on the pooled
/// machine finds nothing, or nothing shorter than a length, neither does one on `m`.
/// Its tree has no choice of banks.
fn relaxed(m: &Machine) -> Machine {
    Machine {
        register_banks: 1,
        registers_per_bank: m.registers_per_bank * m.register_banks,
        read_ports: m.read_ports * m.register_banks,
        write_ports: m.write_ports * m.register_banks,
        ..m.clone()
    }
}

/// A length no copy-free schedule at `ii` needs to exceed: each connected part of the
/// stage can be moved by whole IIs until its earliest item starts before II, and along
/// any path of the part each step spans at most a delay plus II - 1 cycles (a value is
/// read within II - 1 cycles of landing).
fn horizon(p: &Problem, ii: u32) -> u32 {
    let delay = p.items.iter().map(|i| i.delay).max().unwrap_or(1);
    let tail = p.items.iter().map(|i| i.tail).max().unwrap_or(1);
    let span = u64::from(ii) + p.items.len() as u64 * u64::from(delay + ii) + u64::from(tail);
    span.min(u64::from(u32::MAX / 4)) as u32
}

/// The schedule of a solution, in the heuristic scheduler's form.
fn build(
    stage: &ScalarStage,
    machine: &Machine,
    p: &Problem,
    sol: &Solution,
    ii_lower_bound: u32,
) -> Schedule {
    let reg = |(bank, index): (u8, u8)| Reg { bank, index };
    let pre_reg = |k: usize, pre: u32| -> Reg {
        let j = p.items[k].pres.iter().position(|&q| q == pre).unwrap_or(0);
        let bank = sol.pre_bank[k][j];
        let r = sol.pre_regs[pre as usize]
            .iter()
            .find(|r| r.0 == bank)
            .copied()
            .unwrap_or((0, 0));
        Reg {
            bank: r.0,
            index: r.1,
        }
    };
    let src_reg = |k: usize, s: Src| match s {
        Src::Val(v) => {
            let j = p.items[k].reads.iter().position(|&w| w == v).unwrap_or(0);
            let key = sol.sel[k].get(j).copied().unwrap_or(v);
            reg(sol.reg[key as usize])
        }
        Src::Pre(q) => pre_reg(k, q),
    };
    let mut ops: Vec<(u32, ScheduledOp)> = Vec::new();
    let mut arrivals = Vec::new();
    let mut outputs = Vec::new();
    for (k, it) in p.items.iter().enumerate() {
        let t = sol.start[k];
        match &it.kind {
            Kind::Input { input, comps } => arrivals.push(Arrival {
                cycle: t,
                input: *input,
                components: comps
                    .iter()
                    .map(|&(c, v)| (c, reg(sol.reg[v as usize])))
                    .collect(),
            }),
            Kind::Node {
                node, srcs, out, ..
            } => {
                let n = &stage.nodes[*node as usize];
                ops.push((
                    t,
                    ScheduledOp {
                        slot: 0,
                        origin: Origin::Node(*node),
                        op: n.op,
                        shift: n.shift.map(|s| s.get()),
                        dst: reg(sol.reg[*out as usize]),
                        srcs: srcs.iter().map(|&s| src_reg(k, s)).collect(),
                    },
                ))
            }
            Kind::Output { result, comps } => {
                let mut components = [None; 4];
                for &(c, s) in comps {
                    components[c as usize] = Some(src_reg(k, s));
                }
                outputs.push(OutputTransfer {
                    cycle: t,
                    result: *result,
                    components,
                });
            }
        }
    }
    for &(from, t, key) in &sol.copies {
        ops.push((
            t,
            ScheduledOp {
                slot: 0,
                origin: Origin::Copy,
                op: texshade_vm::ScalarOp::Mov,
                shift: None,
                dst: reg(sol.reg[key as usize]),
                srcs: vec![reg(sol.reg[from as usize])],
            },
        ));
    }
    ops.sort_by_key(|o| o.0);
    let mut bundles: Vec<Bundle> = Vec::new();
    for (t, mut op) in ops {
        match bundles.last_mut() {
            Some(b) if b.cycle == t => {
                op.slot = b.ops.len() as u32;
                b.ops.push(op);
            }
            _ => bundles.push(Bundle {
                cycle: t,
                ops: vec![op],
            }),
        }
    }
    let mut preloads = Vec::new();
    for (q, regs) in sol.pre_regs.iter().enumerate() {
        let value = match p.preloads[q] {
            Operand::Const(index) => PreloadValue::Const {
                index,
                value: stage.consts[index as usize],
            },
            Operand::Param { param, comp } => PreloadValue::Param {
                param: param.0,
                comp,
            },
            _ => continue,
        };
        for &r in regs {
            preloads.push(Preload { reg: reg(r), value });
        }
    }
    let ii = sol.ii;
    let parts = bound_parts(p, machine);
    let binding = parts
        .iter()
        .max_by_key(|b| b.cycles)
        .map_or(Resource::Slots, |b| b.resource);
    let slots = f64::from(ii) * f64::from(machine.issue_slots);
    Schedule {
        stage: stage.name.clone(),
        machine: machine.clone(),
        ii,
        ii_lower_bound: ii_lower_bound.min(ii),
        ii_binding: binding,
        ii_raised_by: None,
        ii_bounds: parts,
        length: sol.length,
        length_lower_bound: p.length_bound.min(sol.length),
        length_held_by: None,
        registers: sol.max_live,
        registers_used: sol.named,
        registers_held_by: None,
        passes: 1,
        slot_utilisation: stage.nodes.len() as f64 / slots,
        fragments_per_cycle: f64::from(machine.processing_elements) / f64::from(ii),
        bundles,
        arrivals,
        outputs,
        preloads,
        expansion: None,
        expansion_refused: None,
    }
}

/// The parts of [`Problem`]'s II bound, as the schedule lists them.
fn bound_parts(p: &Problem, m: &Machine) -> Vec<BoundPart> {
    let c = |a: u32, b: u32| a.div_ceil(b.max(1));
    let pes = m.processing_elements;
    vec![
        BoundPart {
            resource: Resource::InputBus,
            cycles: c(p.n_inputs() * pes, m.input_bus),
        },
        BoundPart {
            resource: Resource::OutputBus,
            cycles: c(p.n_outputs() * pes, m.output_bus),
        },
        BoundPart {
            resource: Resource::Slots,
            cycles: c(p.n_ops(), m.issue_slots),
        },
        BoundPart {
            resource: Resource::ReadPorts,
            cycles: c(
                (p.values + p.preloads.len()) as u32,
                m.register_banks * m.read_ports,
            ),
        },
        BoundPart {
            resource: Resource::WritePorts,
            cycles: c(p.values as u32, m.register_banks * m.write_ports),
        },
    ]
}

/// Compile a program with the heuristic scheduler (splitting it into passes as
/// [`compile`] does), then replace each stage's schedule by the exact mode's, verify and
/// emit again. One report per stage, in stage order.
pub fn compile_exact(
    program: &texshade_vm::Program,
    machine: &Machine,
    opts: Options,
) -> Result<(Compiled, Vec<Report>), CompileError> {
    let mut c = compile(program, machine)?;
    let t0 = Instant::now();
    let mut reports = Vec::with_capacity(c.schedules.len());
    for (stage, s) in c.scalar.stages.iter().zip(c.schedules.iter_mut()) {
        let e = solve(stage, machine, opts, Some(s)).map_err(|error| CompileError::Schedule {
            stage: stage.name.clone(),
            error,
        })?;
        *s = e.schedule;
        reports.push(e.report);
    }
    c.timing.schedule += t0.elapsed();
    let used = c.split.as_ref().map_or(program, |s| &s.program);
    c.bytecode = emit(used, &c.scalar, &c.schedules, machine).map_err(CompileError::Emit)?;
    Ok((c, reports))
}

#[cfg(test)]
mod tests;
