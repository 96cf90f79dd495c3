//! An independent checker of every rule of SPEC section 3, and a cycle-by-cycle
//! simulator of a schedule on real numbers.
//!
//! Nothing here uses the scheduler's reservation tables or bookkeeping: the checker
//! rebuilds, from the [`ScalarStage`], the [`Machine`] and the [`Schedule`] alone, which
//! register holds which value, and replays several fragments on one processing element
//! (and, for the buses, on all of them) cycle by cycle. The timing model it checks is the
//! one documented in [`crate::sched`]:
//!
//! * an op issued in cycle `t` reads in `t`; its result lands in `t + latency` (write
//!   port of that cycle) and is readable from then on;
//! * an input transfer in cycle `t` lands its components at `t + 1`;
//! * read-port cost per bank per cycle = distinct registers read (the port broadcasts);
//! * PE `p` runs its local cycle `t` of fragment `f` at global cycle `p + f * II + t`,
//!   and the buses carry at most `input_bus` / `output_bus` transfers per global cycle,
//!   over all PEs together.
//!
//! Copies ([`Origin::Copy`]: a raw `mov` the scheduler added) are not trusted for what they copy:
//! the replay reads the copy's source register in its cycle, whatever (fragment, value)
//! it holds then, and puts exactly that in the destination when the copy lands. A value
//! may therefore sit in several registers (its home, copies, duplicated preloads); an
//! operand passes when the register it names holds that fragment's value in that cycle.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;

use texshade_vm::{ParamId, ScalarOp, Shift};

use crate::machine::Machine;
use crate::scalar::{Operand, ScalarStage};
use crate::sched::{Origin, PreloadValue, Reg, Schedule};

/// Which rule a schedule breaks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// II, lengths, slot or register numbers out of range.
    Shape,
    /// An op missing, duplicated, or not the stage's op; an input or result not moved
    /// exactly once; a preload missing or wrong.
    Coverage,
    /// An operand read from a register that is not where its value was put.
    Operands,
    /// An operand read before its producer's latency allows (or an input before it
    /// arrives, a result sent before it is computed).
    Latency,
    /// A register overwritten while a reader (of this or an overlapping fragment) still
    /// needs it, or a preloaded register written.
    Overwrite,
    Slots,
    ReadPorts,
    WritePorts,
    InputBus,
    OutputBus,
}

/// One broken rule.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Violation {
    pub rule: Rule,
    pub message: String,
}

impl Rule {
    /// The rule as the messages name it (`read ports`, `input bus`).
    pub fn name(self) -> &'static str {
        match self {
            Rule::Shape => "shape",
            Rule::Coverage => "coverage",
            Rule::Operands => "operands",
            Rule::Latency => "latency",
            Rule::Overwrite => "overwrite",
            Rule::Slots => "slots",
            Rule::ReadPorts => "read ports",
            Rule::WritePorts => "write ports",
            Rule::InputBus => "input bus",
            Rule::OutputBus => "output bus",
        }
    }
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid schedule ({}): {}",
            self.rule.name(),
            self.message
        )
    }
}

impl std::error::Error for Violation {}

fn fail<T>(rule: Rule, message: String) -> Result<T, Violation> {
    Err(Violation { rule, message })
}

/// Where each value of the stage is, and when it can first be read, per the schedule.
struct Places {
    /// The home of each value (for a preload duplicated in several registers, one of
    /// them); where the static checks expect operands, copies aside.
    reg: BTreeMap<Operand, Reg>,
    ready: BTreeMap<Operand, u32>,
    /// What each preloaded register holds.
    preload: BTreeMap<Reg, Operand>,
    /// Destinations of copies: an operand read from one is checked by the replay alone.
    copies: BTreeSet<Reg>,
}

impl Places {
    /// Can `r` hold `v` (statically)? Its home, a preload of the same value, or a copy.
    fn may_hold(&self, v: Operand, r: Reg) -> bool {
        self.reg.get(&v) == Some(&r) || self.preload.get(&r) == Some(&v) || self.copies.contains(&r)
    }
}

/// The op issues of one fragment: (cycle, origin, dst, srcs).
type Issue<'a> = (u32, Origin, Reg, &'a [Reg]);

fn issues(s: &Schedule) -> Vec<Issue<'_>> {
    s.bundles
        .iter()
        .flat_map(|b| {
            b.ops
                .iter()
                .map(move |o| (b.cycle, o.origin, o.dst, &o.srcs[..]))
        })
        .collect()
}

fn check_shape(m: &Machine, s: &Schedule) -> Result<(), Violation> {
    if s.ii == 0 {
        return fail(Rule::Shape, "II is 0".into());
    }
    let reg_ok =
        |r: &Reg| u32::from(r.bank) < m.register_banks && u32::from(r.index) < m.registers_per_bank;
    let mut cycles = BTreeSet::new();
    for b in &s.bundles {
        if !cycles.insert(b.cycle) {
            return fail(Rule::Shape, format!("two bundles for cycle {}", b.cycle));
        }
        let mut slots = BTreeSet::new();
        for o in &b.ops {
            if o.slot >= m.issue_slots || !slots.insert(o.slot) {
                return fail(
                    Rule::Slots,
                    format!("cycle {}: slot {} used twice or missing", b.cycle, o.slot),
                );
            }
            if !reg_ok(&o.dst) || !o.srcs.iter().all(reg_ok) {
                return fail(
                    Rule::Shape,
                    format!("cycle {}: {} names a missing register", b.cycle, o.origin),
                );
            }
        }
    }
    let all_regs = s
        .arrivals
        .iter()
        .flat_map(|a| a.components.iter().map(|c| c.1))
        .chain(
            s.outputs
                .iter()
                .flat_map(|o| o.components.iter().flatten().copied()),
        )
        .chain(s.preloads.iter().map(|p| p.reg));
    for r in all_regs {
        if !reg_ok(&r) {
            return fail(Rule::Shape, format!("register {r} does not exist"));
        }
    }
    Ok(())
}

/// Every op once with the stage's op; every input and result once; the preloads; and
/// from them, where each value lives.
fn places(stage: &ScalarStage, m: &Machine, s: &Schedule) -> Result<Places, Violation> {
    let mut reg = BTreeMap::new();
    let mut ready = BTreeMap::new();
    let mut seen = vec![false; stage.nodes.len()];
    let mut copies = BTreeSet::new();
    for b in &s.bundles {
        for o in &b.ops {
            let Origin::Node(node) = o.origin else {
                if o.op != ScalarOp::Mov || o.shift.is_some() || o.srcs.len() != 1 {
                    return fail(
                        Rule::Coverage,
                        format!("cycle {}: a copy that is not a raw mov", b.cycle),
                    );
                }
                copies.insert(o.dst);
                continue;
            };
            let Some(n) = stage.nodes.get(node as usize) else {
                return fail(Rule::Coverage, format!("node {node} is not in the stage"));
            };
            if std::mem::replace(&mut seen[node as usize], true) {
                return fail(Rule::Coverage, format!("node {node} issued twice"));
            }
            if o.op != n.op || o.shift != n.shift.map(|x| x.get()) || o.srcs.len() != n.op.arity() {
                return fail(Rule::Coverage, format!("node {node} is not the stage's op"));
            }
            reg.insert(Operand::Node(node), o.dst);
            ready.insert(Operand::Node(node), b.cycle + m.latency(n.op));
        }
    }
    if let Some(i) = seen.iter().position(|x| !x) {
        return fail(Rule::Coverage, format!("node {i} is never issued"));
    }
    let mut needed: BTreeMap<u16, BTreeSet<u8>> = BTreeMap::new();
    let mut preloads_needed = BTreeSet::new();
    let reads = stage
        .nodes
        .iter()
        .flat_map(|n| n.args[..n.op.arity()].iter().copied())
        .chain(stage.results.iter().flatten().flatten().copied());
    for o in reads {
        match o {
            Operand::Input { input, comp } => {
                needed.entry(input).or_default().insert(comp);
            }
            Operand::Const(_) | Operand::Param { .. } => {
                preloads_needed.insert(o);
            }
            Operand::Node(_) => {}
        }
    }
    let mut preload = BTreeMap::new();
    let mut arrived = vec![false; stage.inputs.len()];
    for a in &s.arrivals {
        let Some(flag) = arrived.get_mut(a.input as usize) else {
            return fail(
                Rule::Coverage,
                format!("input {} is not in the stage", a.input),
            );
        };
        if std::mem::replace(flag, true) {
            return fail(Rule::Coverage, format!("input {} arrives twice", a.input));
        }
        let got: BTreeSet<u8> = a.components.iter().map(|c| c.0).collect();
        if got.len() != a.components.len()
            || got != needed.get(&a.input).cloned().unwrap_or_default()
        {
            return fail(
                Rule::Coverage,
                format!("input {} lands the wrong components", a.input),
            );
        }
        for &(comp, r) in &a.components {
            let v = Operand::Input {
                input: a.input,
                comp,
            };
            reg.insert(v, r);
            ready.insert(v, a.cycle + 1);
        }
    }
    if let Some(i) = arrived.iter().position(|x| !x) {
        return fail(Rule::Coverage, format!("input {i} never arrives"));
    }
    for p in &s.preloads {
        let v = match p.value {
            PreloadValue::Const { index, value } => {
                if stage.consts.get(index as usize).map(|c| c.to_bits()) != Some(value.to_bits()) {
                    return fail(
                        Rule::Coverage,
                        format!("preload of const {index} has the wrong value"),
                    );
                }
                Operand::Const(index)
            }
            PreloadValue::Param { param, comp } => Operand::Param {
                param: ParamId(param),
                comp,
            },
        };
        if preload.insert(p.reg, v).is_some() {
            return fail(Rule::Coverage, format!("{} preloaded twice", p.reg));
        }
        reg.entry(v).or_insert(p.reg);
        ready.insert(v, 0);
    }
    if let Some(v) = preloads_needed.iter().find(|v| !reg.contains_key(v)) {
        return fail(Rule::Coverage, format!("{v} is read but never preloaded"));
    }
    let mut sent = vec![false; stage.results.len()];
    for o in &s.outputs {
        let Some(flag) = sent.get_mut(o.result as usize) else {
            return fail(
                Rule::Coverage,
                format!("result {} is not in the stage", o.result),
            );
        };
        if std::mem::replace(flag, true) {
            return fail(Rule::Coverage, format!("result {} sent twice", o.result));
        }
    }
    if let Some(r) = sent.iter().position(|x| !x) {
        return fail(Rule::Coverage, format!("result {r} is never sent"));
    }
    Ok(Places {
        reg,
        ready,
        preload,
        copies,
    })
}

fn check_operands(stage: &ScalarStage, s: &Schedule, p: &Places) -> Result<(), Violation> {
    for (cycle, origin, _, srcs) in issues(s) {
        let Origin::Node(node) = origin else {
            continue;
        };
        let n = &stage.nodes[node as usize];
        for (k, (&arg, src)) in n.args[..n.op.arity()].iter().zip(srcs).enumerate() {
            if !p.may_hold(arg, *src) {
                return fail(
                    Rule::Operands,
                    format!("node {node} operand {k} ({arg}) read from {src}"),
                );
            }
            if p.reg.get(&arg) == Some(src) && cycle < p.ready[&arg] {
                return fail(
                    Rule::Latency,
                    format!(
                        "node {node} reads {arg} in cycle {cycle}, ready in {}",
                        p.ready[&arg]
                    ),
                );
            }
        }
    }
    for o in &s.outputs {
        let res = &stage.results[o.result as usize];
        for (c, (want, got)) in res.iter().zip(&o.components).enumerate() {
            match (want, got) {
                (None, None) => {}
                (Some(v), Some(r)) if p.may_hold(*v, *r) => {
                    if p.reg.get(v) == Some(r) && o.cycle < p.ready[v] {
                        return fail(
                            Rule::Latency,
                            format!(
                                "result {} component {c} sent in cycle {} before it is computed",
                                o.result, o.cycle
                            ),
                        );
                    }
                }
                _ => {
                    return fail(
                        Rule::Operands,
                        format!("result {} component {c} is not its value", o.result),
                    )
                }
            }
        }
    }
    Ok(())
}

/// What a PE does in one absolute cycle when `fragments` fragments run II apart.
#[derive(Default)]
struct CycleUse {
    issued: u32,
    writes: Vec<(Reg, u32, Held)>,
    reads: Vec<(Reg, u32, Held)>,
}

/// What a write puts in a register, or what a read expects there.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Held {
    Value(Operand),
    /// The copy with this key (fragment, position in the issue list): a read takes
    /// whatever the register holds, the write puts exactly that.
    Copy(u32, usize),
}

/// Replay fragments `0..` II apart, fragment `f` running `copies[f mod copies.len()]`
/// (one copy without modulo variable expansion), so that every pair of copies that
/// overlap in the steady state meets.
fn replay(
    stage: &ScalarStage,
    m: &Machine,
    copies: &[Schedule],
    p: &Places,
) -> Result<(), Violation> {
    let s = &copies[0];
    let unroll = copies.len();
    let fragments = (s.length.max(1).div_ceil(s.ii) + 1) as usize + unroll;
    let mut timeline: BTreeMap<u64, CycleUse> = BTreeMap::new();
    let at = |f: usize, c: u32| f as u64 * u64::from(s.ii) + u64::from(c);
    for f in 0..fragments {
        let s = &copies[f % unroll];
        for (k, (cycle, origin, dst, srcs)) in issues(s).into_iter().enumerate() {
            timeline.entry(at(f, cycle)).or_default().issued += 1;
            let Origin::Node(node) = origin else {
                let key = Held::Copy(f as u32, k);
                let land = cycle + m.latency(ScalarOp::Mov);
                let w = (dst, f as u32, key);
                timeline.entry(at(f, land)).or_default().writes.push(w);
                for &r in srcs {
                    let read = (r, f as u32, key);
                    timeline.entry(at(f, cycle)).or_default().reads.push(read);
                }
                continue;
            };
            let n = &stage.nodes[node as usize];
            let land = cycle + m.latency(n.op);
            timeline.entry(at(f, land)).or_default().writes.push((
                dst,
                f as u32,
                Held::Value(Operand::Node(node)),
            ));
            for (&a, &r) in n.args[..n.op.arity()].iter().zip(srcs) {
                timeline
                    .entry(at(f, cycle))
                    .or_default()
                    .reads
                    .push((r, f as u32, Held::Value(a)));
            }
        }
        for a in &s.arrivals {
            for &(comp, r) in &a.components {
                let v = Operand::Input {
                    input: a.input,
                    comp,
                };
                timeline
                    .entry(at(f, a.cycle + 1))
                    .or_default()
                    .writes
                    .push((r, f as u32, Held::Value(v)));
            }
        }
        for o in &s.outputs {
            let res = &stage.results[o.result as usize];
            for (v, r) in res.iter().zip(&o.components) {
                if let (Some(v), Some(r)) = (v, r) {
                    timeline.entry(at(f, o.cycle)).or_default().reads.push((
                        *r,
                        f as u32,
                        Held::Value(*v),
                    ));
                }
            }
        }
    }
    let mut file: BTreeMap<Reg, (u32, Operand)> = BTreeMap::new();
    for (&r, &v) in &p.preload {
        file.insert(r, (u32::MAX, v));
    }
    // What each copy read, keyed by `Held::Copy`.
    let mut copied: BTreeMap<Held, Option<(u32, Operand)>> = BTreeMap::new();
    // Register contents first (the most telling error), then the per-cycle counts.
    for (&cycle, u) in &timeline {
        for &(r, f, h) in &u.writes {
            if p.preload.contains_key(&r) {
                return fail(
                    Rule::Overwrite,
                    format!("cycle {cycle}: {h:?} overwrites the preloaded {r}"),
                );
            }
            if u.writes.iter().filter(|w| w.0 == r).count() > 1 {
                return fail(
                    Rule::Overwrite,
                    format!("cycle {cycle}: two writes land in {r}"),
                );
            }
            let content = match h {
                Held::Value(v) => Some((f, v)),
                Held::Copy(..) => copied.get(&h).copied().flatten(),
            };
            match content {
                Some(c) => file.insert(r, c),
                None => file.remove(&r),
            };
        }
        for &(r, f, h) in &u.reads {
            let v = match h {
                Held::Copy(..) => {
                    copied.insert(h, file.get(&r).copied());
                    continue;
                }
                Held::Value(v) => v,
            };
            if let Some(&pv) = p.preload.get(&r) {
                if pv != v {
                    return fail(
                        Rule::Operands,
                        format!("cycle {cycle}: {v} read from {r}, preloaded with {pv:?}"),
                    );
                }
                continue;
            }
            if p.ready[&v] > s.length {
                return fail(
                    Rule::Shape,
                    format!("{v} is ready after the fragment's length"),
                );
            }
            // A preload's value belongs to every fragment (u32::MAX), also through a copy.
            let held = file.get(&r).copied();
            if held != Some((f, v)) && held != Some((u32::MAX, v)) {
                return fail(
                    Rule::Overwrite,
                    format!(
                        "cycle {cycle}: fragment {f} reads {v} from {r}, which holds {:?}",
                        file.get(&r)
                    ),
                );
            }
        }
    }
    for (&cycle, u) in &timeline {
        if u.issued > m.issue_slots {
            return fail(
                Rule::Slots,
                format!(
                    "{} ops issue in cycle {cycle} (mod II {})",
                    u.issued,
                    cycle % u64::from(s.ii)
                ),
            );
        }
        for bank in 0..m.register_banks as u8 {
            let writes = u.writes.iter().filter(|w| w.0.bank == bank).count() as u32;
            if writes > m.write_ports {
                return fail(
                    Rule::WritePorts,
                    format!("{writes} writes to bank {bank} land in cycle {cycle}"),
                );
            }
            let regs: BTreeSet<Reg> = u
                .reads
                .iter()
                .filter(|r| r.0.bank == bank)
                .map(|r| r.0)
                .collect();
            if regs.len() as u32 > m.read_ports {
                return fail(
                    Rule::ReadPorts,
                    format!(
                        "{} registers of bank {bank} read in cycle {cycle}",
                        regs.len()
                    ),
                );
            }
        }
    }
    Ok(())
}

fn check_buses(stage: &ScalarStage, m: &Machine, s: &Schedule) -> Result<(), Violation> {
    // A machine with few texture units: the pass may not read more distinct inputs.
    if let Some(max) = m.max_inputs_per_pass {
        if s.arrivals.len() as u64 > u64::from(max) {
            return fail(
                Rule::InputBus,
                format!(
                    "{} inputs arrive in one pass, the machine reads at most {max}",
                    s.arrivals.len()
                ),
            );
        }
    }
    let pes = u64::from(m.processing_elements);
    let fragments = u64::from((s.length.max(1) + m.processing_elements).div_ceil(s.ii) + 2);
    let count = |cycles: Vec<u32>, cap: u32, rule: Rule, what: &str| -> Result<(), Violation> {
        let mut per: BTreeMap<u64, u32> = BTreeMap::new();
        for pe in 0..pes {
            for f in 0..fragments {
                for &c in &cycles {
                    *per.entry(pe + f * u64::from(s.ii) + u64::from(c))
                        .or_default() += 1;
                }
            }
        }
        match per.iter().find(|(_, &n)| n > cap) {
            Some((g, n)) => fail(
                rule,
                format!("{n} {what} transfers in global cycle {g}, the bus takes {cap}"),
            ),
            None => Ok(()),
        }
    };
    count(
        s.arrivals.iter().map(|a| a.cycle).collect(),
        m.input_bus,
        Rule::InputBus,
        "input",
    )?;
    count(
        s.outputs.iter().map(|o| o.cycle).collect(),
        m.output_bus,
        Rule::OutputBus,
        "output",
    )?;
    let last = s
        .outputs
        .iter()
        .map(|o| o.cycle + 1)
        .chain(s.arrivals.iter().map(|a| a.cycle + 2))
        .chain(s.bundles.iter().flat_map(|b| {
            b.ops.iter().map(move |o| {
                let lat = match o.origin {
                    Origin::Copy => m.latency(ScalarOp::Mov),
                    Origin::Node(i) => stage.nodes.get(i as usize).map_or(0, |n| m.latency(n.op)),
                };
                b.cycle + lat + 1
            })
        }))
        .max()
        .unwrap_or(0);
    if last > s.length {
        return fail(
            Rule::Shape,
            format!(
                "the schedule uses cycle {} but its length is {}",
                last - 1,
                s.length
            ),
        );
    }
    Ok(())
}

/// Check a schedule of `stage` on machine `m` against every rule of SPEC section 3.
///
/// With modulo variable expansion ([`Schedule::expansion`]) every copy of the kernel is
/// checked as a schedule by itself, the copies are checked to differ only in registers,
/// and the replay runs fragment `f` on copy `f mod unroll`: no register may be
/// overwritten while a fragment of any copy still needs it.
pub fn verify(stage: &ScalarStage, m: &Machine, s: &Schedule) -> Result<(), Violation> {
    check_expansion(s)?;
    let copies: Vec<Schedule> = (0..s.unroll()).map(|j| s.copy(j)).collect();
    let mut first = None;
    for c in &copies {
        check_shape(m, c)?;
        let p = places(stage, m, c)?;
        check_operands(stage, c, &p)?;
        first.get_or_insert(p);
    }
    check_buses(stage, m, s)?;
    let p = first.expect("at least one copy");
    replay(stage, m, &copies, &p)
}

/// An expansion's copies are the schedule with other registers: the same ops in the
/// same slots and cycles, the same transfers of the same components.
fn check_expansion(s: &Schedule) -> Result<(), Violation> {
    let Some(e) = &s.expansion else {
        return Ok(());
    };
    if e.unroll < 2 || e.copies.len() != e.unroll as usize - 1 {
        return fail(
            Rule::Shape,
            format!(
                "an expansion of {} copies lists {} besides copy 0",
                e.unroll,
                e.copies.len()
            ),
        );
    }
    for (j, c) in e.copies.iter().enumerate() {
        let j = j + 1;
        let ops_match = c.bundles.len() == s.bundles.len()
            && c.bundles.iter().zip(&s.bundles).all(|(a, b)| {
                a.cycle == b.cycle
                    && a.ops.len() == b.ops.len()
                    && a.ops.iter().zip(&b.ops).all(|(x, y)| {
                        (x.slot, x.origin, x.op, x.shift, x.srcs.len())
                            == (y.slot, y.origin, y.op, y.shift, y.srcs.len())
                    })
            });
        let arrivals_match = c.arrivals.len() == s.arrivals.len()
            && c.arrivals.iter().zip(&s.arrivals).all(|(a, b)| {
                (a.cycle, a.input) == (b.cycle, b.input)
                    && a.components
                        .iter()
                        .map(|x| x.0)
                        .eq(b.components.iter().map(|x| x.0))
            });
        let outputs_match = c.outputs.len() == s.outputs.len()
            && c.outputs.iter().zip(&s.outputs).all(|(a, b)| {
                (a.cycle, a.result) == (b.cycle, b.result)
                    && a.components.map(|x| x.is_some()) == b.components.map(|x| x.is_some())
            });
        if !(ops_match && arrivals_match && outputs_match) {
            return fail(
                Rule::Shape,
                format!("copy {j} of the kernel differs from copy 0 in more than registers"),
            );
        }
    }
    Ok(())
}

/// Run `inputs.len()` fragments through a (verified) schedule on one processing element,
/// cycle by cycle on a real register file, starting a fragment every II cycles (fragment
/// `f` on copy `f mod unroll` of an expanded kernel). Returns
/// each fragment's results, unread components 0: equal, bit for bit, to
/// [`ScalarStage::eval`] when the schedule is valid.
pub fn simulate(
    stage: &ScalarStage,
    s: &Schedule,
    inputs: &[Vec<[f32; 4]>],
    params: &dyn Fn(ParamId) -> [f32; 4],
) -> Vec<Vec<[f32; 4]>> {
    let m = &s.machine;
    let mut file = vec![vec![0f32; m.registers_per_bank as usize]; m.register_banks as usize];
    let get = |file: &Vec<Vec<f32>>, r: Reg| {
        file.get(r.bank as usize)
            .and_then(|b| b.get(r.index as usize))
            .copied()
            .unwrap_or(0.0)
    };
    for p in &s.preloads {
        let v = match p.value {
            PreloadValue::Const { value, .. } => value,
            PreloadValue::Param { param, comp } => {
                texshade_vm::clamp(params(ParamId(param))[comp as usize & 3])
            }
        };
        if let Some(x) = file
            .get_mut(p.reg.bank as usize)
            .and_then(|b| b.get_mut(p.reg.index as usize))
        {
            *x = v;
        }
    }
    enum Event<'a> {
        Land(Reg, f32),
        Arrive(usize, &'a crate::sched::Arrival),
        Issue(&'a crate::sched::ScheduledOp),
        Send(usize, &'a crate::sched::OutputTransfer),
    }
    let mut out = vec![vec![[0f32; 4]; stage.results.len()]; inputs.len()];
    let mut events: BTreeMap<u64, Vec<Event>> = BTreeMap::new();
    // Fragment `f` runs copy `f mod unroll` of the kernel.
    let copies: Vec<Schedule> = (0..s.unroll()).map(|j| s.copy(j)).collect();
    for f in 0..inputs.len() {
        let base = f as u64 * u64::from(s.ii);
        let s = &copies[f % copies.len()];
        for a in &s.arrivals {
            events
                .entry(base + u64::from(a.cycle) + 1)
                .or_default()
                .push(Event::Arrive(f, a));
        }
        for b in &s.bundles {
            for o in &b.ops {
                events
                    .entry(base + u64::from(b.cycle))
                    .or_default()
                    .push(Event::Issue(o));
            }
        }
        for o in &s.outputs {
            events
                .entry(base + u64::from(o.cycle))
                .or_default()
                .push(Event::Send(f, o));
        }
    }
    while let Some((cycle, list)) = events.pop_first() {
        // Writes landing this cycle happen before the reads of this cycle.
        let (lands, rest): (Vec<Event>, Vec<Event>) = list
            .into_iter()
            .partition(|e| matches!(e, Event::Land(..) | Event::Arrive(..)));
        let mut put = |r: Reg, v: f32| {
            if let Some(x) = file
                .get_mut(r.bank as usize)
                .and_then(|b| b.get_mut(r.index as usize))
            {
                *x = v;
            }
        };
        for e in lands {
            match e {
                Event::Land(r, v) => put(r, v),
                Event::Arrive(f, a) => {
                    for &(comp, r) in &a.components {
                        let v = inputs[f]
                            .get(a.input as usize)
                            .map_or(0.0, |x| x[comp as usize & 3]);
                        put(r, v);
                    }
                }
                _ => {}
            }
        }
        for e in rest {
            match e {
                Event::Issue(o) => {
                    let op = match o.origin {
                        Origin::Copy => ScalarOp::Mov,
                        Origin::Node(i) => match stage.nodes.get(i as usize) {
                            Some(n) => n.op,
                            None => continue,
                        },
                    };
                    let a: Vec<f32> = o.srcs.iter().map(|&r| get(&file, r)).collect();
                    let arg = |k: usize| a.get(k).or(a.first()).copied().unwrap_or(0.0);
                    let shift = o.shift.and_then(|x| Shift::new(i32::from(x)));
                    let v = op.eval_finished(arg(0), arg(1), arg(2), shift);
                    let land = cycle + u64::from(m.latency(op));
                    events.entry(land).or_default().push(Event::Land(o.dst, v));
                }
                Event::Send(f, o) => {
                    if let Some(slot) = out[f].get_mut(o.result as usize) {
                        *slot = o.components.map(|r| r.map_or(0.0, |r| get(&file, r)));
                    }
                }
                _ => {}
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    //! Hand-made schedules of a stage that passes its inputs straight to its result, so
    //! that only the buses decide: valid under SPEC section 3's shared bus (no cycle is
    //! owned, II need not be a multiple of the PEs) or invalid by it, around the wrap.

    use super::*;
    use crate::scalar::fixtures::{inp, tex};
    use crate::sched::{Arrival, OutputTransfer, Resource};

    /// `n` inputs, component x of each sent as one result.
    fn pass_through(n: u16) -> ScalarStage {
        let mut comps = [None; 4];
        for (i, c) in comps.iter_mut().enumerate().take(n as usize) {
            *c = Some(inp(i as u16, 0));
        }
        ScalarStage {
            name: "pass".into(),
            inputs: (0..n).map(tex).collect(),
            results: vec![comps],
            ..ScalarStage::default()
        }
    }

    /// Input `i` arrives at `arrive[i]` into bank `i` register 0; the result goes out at
    /// `out`.
    fn hand(m: &Machine, ii: u32, arrive: &[u32], out: u32) -> Schedule {
        let reg = |i: usize| Reg {
            bank: i as u8,
            index: 0,
        };
        let mut comps = [None; 4];
        for (i, c) in comps.iter_mut().enumerate().take(arrive.len()) {
            *c = Some(reg(i));
        }
        let length = arrive.iter().map(|a| a + 2).fold(out + 1, u32::max);
        Schedule {
            stage: "pass".into(),
            machine: m.clone(),
            ii,
            ii_lower_bound: 1,
            ii_binding: Resource::InputBus,
            ii_raised_by: None,
            ii_bounds: Vec::new(),
            length,
            length_lower_bound: 1,
            length_held_by: None,
            registers: arrive.len() as u32,
            registers_used: arrive.len() as u32,
            registers_held_by: None,
            passes: 1,
            slot_utilisation: 0.0,
            fragments_per_cycle: 0.0,
            bundles: Vec::new(),
            arrivals: arrive
                .iter()
                .enumerate()
                .map(|(i, &cycle)| Arrival {
                    cycle,
                    input: i as u16,
                    components: vec![(0, reg(i))],
                })
                .collect(),
            outputs: vec![OutputTransfer {
                cycle: out,
                result: 0,
                components: comps,
            }],
            preloads: Vec::new(),
            expansion: None,
            expansion_refused: None,
        }
    }

    fn rule(m: &Machine, n: u16, ii: u32, arrive: &[u32], out: u32) -> Option<Rule> {
        verify(&pass_through(n), m, &hand(m, ii, arrive, out))
            .err()
            .map(|v| v.rule)
    }

    #[test]
    fn no_bus_cycle_is_owned() {
        let m = Machine::default();
        // II 9 (not a multiple of the 4 PEs): rows 0-3 and 4-7 of the circle, 8 free.
        assert_eq!(rule(&m, 2, 9, &[0, 4], 5), None);
        // Transfers on cycles no PE would own under a round-robin rule.
        assert_eq!(rule(&m, 2, 8, &[1, 5], 6), None);
        assert_eq!(rule(&m, 2, 11, &[3, 9], 10), None);
        // The output bus alike: one result at II 5, out at 3.
        assert_eq!(rule(&m, 1, 5, &[1], 3), None);
    }

    #[test]
    fn transfers_closer_than_the_pes_clash() {
        let m = Machine::default();
        assert_eq!(rule(&m, 2, 9, &[0, 3], 4), Some(Rule::InputBus));
        assert_eq!(rule(&m, 2, 9, &[2, 0], 4), Some(Rule::InputBus));
    }

    #[test]
    fn the_bus_wraps_modulo_ii() {
        let m = Machine::default();
        // 0-3 and 4, 5, 6, 0 at II 7: the next fragment's first transfer meets the last.
        assert_eq!(rule(&m, 2, 7, &[0, 4], 5), Some(Rule::InputBus));
        // II 8 leaves room.
        assert_eq!(rule(&m, 2, 8, &[0, 4], 5), None);
        // One result at II 3 is on the bus in 4 cycles of a 3-cycle circle.
        assert_eq!(rule(&m, 1, 3, &[0], 1), Some(Rule::InputBus));
    }

    #[test]
    fn a_wider_bus_packs_transfers_around_the_circle() {
        let m = Machine::from_toml("input_bus = 2\noutput_bus = 2").unwrap();
        // Three transfers of 4 cycles on a 2-wide bus: 12 of the 6 x 2 row slots.
        assert_eq!(rule(&m, 3, 6, &[0, 2, 4], 5), None);
        // Two at once and the third at 4: rows 4, 5, 0, 1 carry three around the wrap.
        assert_eq!(rule(&m, 3, 6, &[0, 0, 4], 5), Some(Rule::InputBus));
        // II below the PEs: one transfer covers each of 2 rows twice, width 2 holds it.
        assert_eq!(rule(&m, 1, 2, &[0], 1), None);
        assert_eq!(rule(&m, 1, 1, &[0], 1), Some(Rule::InputBus));
    }

    #[test]
    fn the_compiler_schedules_below_a_multiple_of_the_pes() {
        // `bounds::tests`: three inputs on a 2-wide bus at II 6, two transfers sharing
        // the bus in most global cycles.
        let st = crate::sched::bounds::three_on_a_wide_bus();
        let m = Machine::from_toml("input_bus = 2").unwrap();
        let s = crate::sched::schedule(&st, &m).unwrap();
        assert_eq!(s.ii, 6);
        verify(&st, &m, &s).unwrap();
    }

    /// Machines with 1 to 4 PEs and buses 1 to 3 wide.
    fn bus_machine(pes: u32, width: u32) -> Machine {
        Machine::from_toml(&format!(
            "processing_elements = {pes}\ninput_bus = {width}\noutput_bus = {width}"
        ))
        .unwrap()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 256,
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Any hand-made pass-through schedule the verifier accepts, whatever its
        /// cycles and II, meets the bus bounds of `sched::bounds` (II and length): the
        /// bounds are bounds of the model the verifier checks.
        #[test]
        fn accepted_schedules_meet_the_bus_bounds(
            pes in 1u32..5,
            width in 1u32..4,
            arrive in proptest::collection::vec(0u32..12, 1..5),
            wait in 1u32..4,
            ii in 1u32..20,
        ) {
            let m = bus_machine(pes, width);
            let n = arrive.len() as u16;
            let out = arrive.iter().max().unwrap_or(&0) + wait;
            let stage = pass_through(n);
            let s = hand(&m, ii, &arrive, out);
            if verify(&stage, &m, &s).is_ok() {
                let b = crate::sched::bounds::compute(&stage, &m);
                proptest::prop_assert!(ii >= b.ii, "II {ii} beats the bound {}", b.ii);
                proptest::prop_assert!(
                    s.length >= b.length,
                    "length {} beats the bound {}",
                    s.length,
                    b.length
                );
            }
        }
    }
}
