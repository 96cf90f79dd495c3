//! Loading: bytecode -> a straight-line list of lane operations.
//!
//! Everything that can be decided before the batch loop is decided here, once. The VLIW
//! timing rules of [`crate::bytecode`] are resolved by simulating the register file over
//! the cycles: each source register of each op is mapped to the write that the hardware
//! would have delivered to it at the op's issue cycle (or the register's preloaded
//! constant, or zero). The result is a single-assignment program over *slots* (one lane
//! array each), numbered in execution order, so that every op's sources precede its
//! destination. Executing that program gives exactly the bundle semantics, whatever the
//! schedule, valid or not.

use crate::bytecode::{Bytecode, Coords, InputSource, Reg};
use crate::ops::ScalarOp;
use crate::value::Shift;

/// A slot index: a lane array in the scratch space.
pub type Slot = u32;

/// Slot 0 always holds zeros (an unwritten register, an absent component).
pub const ZERO: Slot = 0;

/// How an op's raw result becomes its stored value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Finish {
    Raw,
    /// `clamp(x)`: shift 0, where the multiply by 1 is exact and skipped.
    Clamp,
    /// `clamp(x * factor)`.
    Scale(f32),
}

impl Finish {
    fn of(shift: Option<Shift>) -> Finish {
        match shift {
            None => Finish::Raw,
            Some(s) if s.get() == 0 => Finish::Clamp,
            Some(s) => Finish::Scale(s.factor()),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaneOp {
    pub op: ScalarOp,
    pub finish: Finish,
    pub dst: Slot,
    pub src: [Slot; 3],
}

/// Where an input's coordinates come from, resolved to slots.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CoordSlots {
    Set(u32),
    /// Four slots of an earlier stage's result.
    Slots([Slot; 4]),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fetch {
    Texture {
        tex: u16,
        depth: bool,
        coords: CoordSlots,
    },
    TexCoord(CoordSlots),
    Depth(CoordSlots),
    Lighting(u32),
    Color,
}

/// One input: what to fetch and the slot of each component that is read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadedInput {
    pub fetch: Fetch,
    pub slots: [Option<Slot>; 4],
}

#[derive(Clone, Debug, PartialEq, Default)]
pub struct LoadedStage {
    pub name: String,
    pub inputs: Vec<LoadedInput>,
    pub ops: Vec<LaneOp>,
    /// Each result as four slots (ZERO for an absent component).
    pub results: Vec<[Slot; 4]>,
}

/// A program ready to run: slots, preloads, stages in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Loaded {
    pub slot_count: usize,
    /// Constant slots and their values (set once per run).
    pub consts: Vec<(Slot, f32)>,
    /// Param slots: (slot, param index, component), clamped when bound.
    pub params: Vec<(Slot, u16, u8)>,
    pub stages: Vec<LoadedStage>,
    pub output: usize,
    pub textures: Vec<(String, bool)>,
    pub param_names: Vec<String>,
}

/// The writes landing in one register, in landing order: (cycle it lands, slot).
#[derive(Clone, Default)]
struct History(Vec<(i64, Slot)>);

impl History {
    /// The slot the register holds when read at `cycle`: the last write landed by then.
    fn at(&self, cycle: i64) -> Option<Slot> {
        self.0
            .iter()
            .rev()
            .find(|(landed, _)| *landed <= cycle)
            .map(|&(_, s)| s)
    }
    fn push(&mut self, landed: i64, slot: Slot) {
        // Keep landing order; equal landing cycles keep issue order (the later wins).
        let at = self.0.partition_point(|&(c, _)| c <= landed);
        self.0.insert(at, (landed, slot));
    }
}

/// Resolve `bc` (already validated by [`crate::bytecode::decode()`]) into lane ops.
pub fn load(bc: &Bytecode) -> Loaded {
    let regs = bc.register_count();
    let mut next: Slot = 1;
    let mut alloc = || {
        let s = next;
        next += 1;
        s
    };
    let mut consts = Vec::new();
    let mut params = Vec::new();
    let mut stages: Vec<LoadedStage> = Vec::with_capacity(bc.stages.len());

    for stage in &bc.stages {
        // Each stage runs from an empty register file but for its own preloads.
        let mut file: Vec<History> = vec![History::default(); regs];
        let reg = |r: Reg| r.0 as usize;
        for &(r, v) in &stage.consts {
            let s = alloc();
            consts.push((s, v));
            file[reg(r)].push(i64::MIN, s);
        }
        for &(r, p, c) in &stage.params {
            let s = alloc();
            params.push((s, p, c));
            file[reg(r)].push(i64::MIN, s);
        }
        let coord_slots = |c: Coords, stages: &[LoadedStage]| match c {
            Coords::Set(k) => CoordSlots::Set(k),
            Coords::Stage { stage, index } => CoordSlots::Slots(
                stages
                    .get(stage as usize)
                    .and_then(|s| s.results.get(index as usize))
                    .copied()
                    .unwrap_or([ZERO; 4]),
            ),
        };
        let mut inputs = Vec::with_capacity(stage.inputs.len());
        for inp in &stage.inputs {
            let fetch = match inp.source {
                InputSource::Texture { tex, coords } => Fetch::Texture {
                    tex,
                    depth: bc.textures.get(tex as usize).is_some_and(|t| t.1),
                    coords: coord_slots(coords, &stages),
                },
                InputSource::TexCoord(c) => Fetch::TexCoord(coord_slots(c, &stages)),
                InputSource::Depth(c) => Fetch::Depth(coord_slots(c, &stages)),
                InputSource::Lighting(l) => Fetch::Lighting(l),
                InputSource::Color => Fetch::Color,
            };
            let landed = inp.arrival as i64 + bc.latencies.input as i64;
            let mut slots = [None; 4];
            for (c, r) in inp.regs.iter().enumerate() {
                if let Some(r) = r {
                    let s = alloc();
                    slots[c] = Some(s);
                    file[reg(*r)].push(landed, s);
                }
            }
            inputs.push(LoadedInput { fetch, slots });
        }
        // Ops in issue order; within a bundle all reads see the state before the
        // bundle's writes land (every latency is at least 1).
        let mut ops = Vec::new();
        for bundle in &stage.bundles {
            let cycle = bundle.cycle as i64;
            let mut pending = Vec::with_capacity(bundle.ops.len());
            for op in &bundle.ops {
                let mut src = [ZERO; 3];
                for (i, r) in op.src.iter().enumerate() {
                    src[i] = file[reg(*r)].at(cycle).unwrap_or(ZERO);
                }
                let dst = alloc();
                // The loader rejects latency 0; max(1) keeps a hand-built program sane.
                let lat = bc.latencies.of(op.opcode.latency_class()).max(1) as i64;
                ops.push(LaneOp {
                    op: op.opcode.scalar_op(),
                    finish: Finish::of(op.shift),
                    dst,
                    src,
                });
                pending.push((reg(op.dst), cycle + lat, dst));
            }
            for (r, landed, s) in pending {
                file[r].push(landed, s);
            }
        }
        let results = stage
            .results
            .iter()
            .map(|out| {
                out.regs.map(|r| {
                    r.and_then(|r| file[reg(r)].at(out.cycle as i64))
                        .unwrap_or(ZERO)
                })
            })
            .collect();
        stages.push(LoadedStage {
            name: stage.name.clone(),
            inputs,
            ops,
            results,
        });
    }
    Loaded {
        slot_count: next as usize,
        consts,
        params,
        stages,
        output: bc.output as usize,
        textures: bc.textures.clone(),
        param_names: bc.params.clone(),
    }
}

/// The same program over as few slots as its live values need, for the highp executor.
///
/// [`load`] gives every value its own slot, numbered in execution order; that is simple
/// to reason about but spreads a batch over `slot_count` lane arrays, most of them dead
/// most of the time. `compact` keeps the meaning and shrinks the working set:
///
/// * raw `mov`s are dropped and their readers read the moved slot (a raw copy is exact);
/// * ops, inputs and input components whose value no later reader of the output needs
///   are dropped (every op is pure);
/// * inputs of a stage are ordered by their coordinates (same coordinates adjacent);
/// * slots are reassigned so that a slot is reused once its last reader has run
///   (most recently freed first, so the hottest lane arrays stay in L1).
///
/// Invariants of the result: slot 0 is [`ZERO`] and never written; constant and param
/// slots are never written by ops or inputs; an op's destination is never one of its
/// own sources (its sources may now lie above it); every slot is below `slot_count`.
/// Only the first result of the output stage is meaningful after the last op; other
/// stages' results name the slots that held them when their stage ended.
pub fn compact(l: &Loaded) -> Loaded {
    let n = l.slot_count.max(1);
    // Copy propagation through raw moves (sources precede destinations in `l`, so one
    // forward walk resolves chains).
    let mut alias: Vec<Slot> = (0..n as Slot).collect();
    let resolve = |alias: &[Slot], s: Slot| alias.get(s as usize).copied().unwrap_or(ZERO);
    let mut stages: Vec<LoadedStage> = l.stages.clone();
    for st in &mut stages {
        for inp in &mut st.inputs {
            if let Fetch::Texture {
                coords: CoordSlots::Slots(s),
                ..
            }
            | Fetch::TexCoord(CoordSlots::Slots(s))
            | Fetch::Depth(CoordSlots::Slots(s)) = &mut inp.fetch
            {
                *s = s.map(|x| resolve(&alias, x));
            }
        }
        st.ops.retain_mut(|op| {
            op.src = op.src.map(|x| resolve(&alias, x));
            if op.op == ScalarOp::Mov && op.finish == Finish::Raw {
                if let Some(a) = alias.get_mut(op.dst as usize) {
                    *a = op.src[0];
                }
                return false;
            }
            true
        });
        for r in &mut st.results {
            *r = r.map(|x| resolve(&alias, x));
        }
    }

    // Liveness, backwards: the output's first result is what a batch writes out.
    let mut live = vec![false; n];
    let mark = |live: &mut Vec<bool>, s: Slot| {
        if let Some(x) = live.get_mut(s as usize) {
            *x = true;
        }
    };
    let output_result = stages
        .get(l.output)
        .and_then(|s| s.results.first())
        .copied();
    if let Some(r) = output_result {
        r.iter().for_each(|&s| mark(&mut live, s));
    }
    let is_live = |live: &[bool], s: Slot| live.get(s as usize).copied().unwrap_or(false);
    for st in stages.iter_mut().rev() {
        let mut kept = Vec::with_capacity(st.ops.len());
        for op in st.ops.iter().rev() {
            if is_live(&live, op.dst) {
                for k in 0..op.op.arity() {
                    mark(&mut live, op.src[k]);
                }
                kept.push(*op);
            }
        }
        kept.reverse();
        st.ops = kept;
        st.inputs.retain_mut(|inp| {
            for c in inp.slots.iter_mut() {
                if c.is_some_and(|s| !is_live(&live, s)) {
                    *c = None;
                }
            }
            if inp.slots.iter().all(Option::is_none) {
                return false;
            }
            if let Some(s) = coord_slots(&inp.fetch) {
                s.iter().for_each(|&x| mark(&mut live, x));
            }
            true
        });
    }

    // Inputs at the same coordinates next to each other, so that the executor gathers
    // each coordinate set once per stage (a stage fetches all its inputs before its
    // first op, so their order is free).
    for st in &mut stages {
        st.inputs.sort_by_key(|inp| coord_key(&inp.fetch));
    }

    // Last reader of each slot, in execution order (usize::MAX: read at the very end).
    let mut last = vec![0usize; n];
    let mut event = 0usize;
    let read = |last: &mut Vec<usize>, s: Slot, at: usize| {
        if let Some(x) = last.get_mut(s as usize) {
            *x = (*x).max(at);
        }
    };
    for st in &stages {
        for inp in &st.inputs {
            event += 1;
            if let Some(s) = coord_slots(&inp.fetch) {
                s.iter().for_each(|&x| read(&mut last, x, event));
            }
        }
        for op in &st.ops {
            event += 1;
            for k in 0..op.op.arity() {
                read(&mut last, op.src[k], event);
            }
        }
    }
    if let Some(r) = output_result {
        r.iter().for_each(|&s| read(&mut last, s, usize::MAX));
    }

    // Assignment: ZERO, then the preloaded slots, pinned; then reuse.
    const NONE: Slot = Slot::MAX;
    let mut phys = vec![NONE; n];
    phys[ZERO as usize] = ZERO;
    let mut next: Slot = 1;
    let mut consts = Vec::with_capacity(l.consts.len());
    for &(s, v) in &l.consts {
        if let Some(p) = phys.get_mut(s as usize) {
            *p = next;
            consts.push((next, v));
            next += 1;
        }
    }
    let mut params = Vec::with_capacity(l.params.len());
    for &(s, p, c) in &l.params {
        if let Some(x) = phys.get_mut(s as usize) {
            *x = next;
            params.push((next, p, c));
            next += 1;
        }
    }
    let pinned = next;
    let mut free: Vec<Slot> = Vec::new();
    let mut define = |phys: &mut Vec<Slot>, free: &mut Vec<Slot>, s: Slot| -> Slot {
        let p = free.pop().unwrap_or_else(|| {
            next += 1;
            next - 1
        });
        if let Some(x) = phys.get_mut(s as usize) {
            *x = p;
        }
        p
    };
    let get = |phys: &[Slot], s: Slot| match phys.get(s as usize) {
        Some(&p) if p != NONE => p,
        _ => ZERO,
    };
    // Free every slot in `reads` whose last reader is `at` (once, and never a pinned one).
    let release = |phys: &[Slot], free: &mut Vec<Slot>, reads: &[Slot], at: usize| {
        for (i, &s) in reads.iter().enumerate() {
            let p = get(phys, s);
            if p >= pinned && last.get(s as usize) == Some(&at) && !reads[..i].contains(&s) {
                free.push(p);
            }
        }
    };
    let mut event = 0usize;
    for st in &mut stages {
        for inp in &mut st.inputs {
            event += 1;
            let coords = coord_slots(&inp.fetch);
            if let Some(s) = coords {
                let p = s.map(|x| get(&phys, x));
                set_coord_slots(&mut inp.fetch, p);
            }
            for c in inp.slots.iter_mut() {
                if let Some(s) = *c {
                    *c = Some(define(&mut phys, &mut free, s));
                }
            }
            if let Some(s) = coords {
                release(&phys, &mut free, &s, event);
            }
        }
        for op in &mut st.ops {
            event += 1;
            let arity = op.op.arity();
            let src = op.src;
            op.src = [ZERO; 3];
            for (to, &from) in op.src.iter_mut().zip(&src[..arity]) {
                *to = get(&phys, from);
            }
            op.dst = define(&mut phys, &mut free, op.dst);
            release(&phys, &mut free, &src[..arity], event);
        }
        for r in &mut st.results {
            *r = r.map(|x| get(&phys, x));
        }
    }
    Loaded {
        slot_count: next as usize,
        consts,
        params,
        stages,
        output: l.output,
        textures: l.textures.clone(),
        param_names: l.param_names.clone(),
    }
}

/// `p` with every `clamp` finish that cannot change its value made [`Finish::Raw`]: the
/// highp executor's lane loop then skips the three instructions of the clamp per vector.
///
/// A slot is *finished* while it holds, in every lane, a value in [-1, 1] that is not
/// NaN: slot [`ZERO`], a constant in that range, a param (clamped when bound), a clamped
/// input (every input but a depth), and the result of an op with a clamp or a scale.
/// `clamp(x) = x` exactly for such an `x` (signed zeros included), and these ops keep it
/// on finished sources: `mov`, `neg`, `abs` (of `a`), `mul`, `min`, `max` (of `a`, `b`:
/// `|a b| <= 1`, and neither min nor max makes a NaN of non-NaN operands), `select` (one
/// of `a`, `b`), and every comparison (0 or 1 whatever its operands). Add, sub and mad
/// can leave [-1, 1], and a scaled finish multiplies first: those stay.
///
/// The walk is in execution order (inputs of a stage, then its ops; slots are reused by
/// [`compact`]), and a slot not written yet in the batch is not finished (it holds the
/// previous batch's value). Only the highp executor runs this: lowp tracks finished
/// slots itself, from the finishes as compiled.
pub fn drop_identity_clamps(p: &Loaded) -> Loaded {
    let mut out = p.clone();
    let n = out.slot_count.max(1);
    let mut finished = vec![false; n];
    finished[ZERO as usize] = true;
    for &(s, v) in &out.consts {
        if let Some(f) = finished.get_mut(s as usize) {
            *f = (-1.0..=1.0).contains(&v);
        }
    }
    for &(s, _, _) in &out.params {
        if let Some(f) = finished.get_mut(s as usize) {
            *f = true;
        }
    }
    let fin = |finished: &[bool], s: Slot| finished.get(s as usize).copied().unwrap_or(false);
    for st in &mut out.stages {
        for inp in &st.inputs {
            let clamped = !matches!(
                inp.fetch,
                Fetch::Depth(_) | Fetch::Texture { depth: true, .. }
            );
            for s in inp.slots.iter().flatten() {
                if let Some(f) = finished.get_mut(*s as usize) {
                    *f = clamped;
                }
            }
        }
        for op in &mut st.ops {
            let [a, b, _] = op.src.map(|s| fin(&finished, s));
            let keeps = match op.op {
                ScalarOp::Mov | ScalarOp::Neg | ScalarOp::Abs => a,
                ScalarOp::Mul | ScalarOp::Min | ScalarOp::Max | ScalarOp::Select => a && b,
                ScalarOp::Cmp(_) => true,
                ScalarOp::Add | ScalarOp::Sub | ScalarOp::Mad => false,
            };
            if op.finish == Finish::Clamp && keeps {
                op.finish = Finish::Raw;
            }
            if let Some(f) = finished.get_mut(op.dst as usize) {
                *f = keeps || op.finish != Finish::Raw;
            }
        }
    }
    out
}

/// Inputs sort by where their coordinates come from; inputs without any last.
fn coord_key(f: &Fetch) -> (u8, u32, [Slot; 4]) {
    let c = match f {
        Fetch::Texture { coords, .. } | Fetch::TexCoord(coords) | Fetch::Depth(coords) => coords,
        Fetch::Lighting(_) | Fetch::Color => return (2, 0, [ZERO; 4]),
    };
    match c {
        CoordSlots::Set(k) => (0, *k, [ZERO; 4]),
        CoordSlots::Slots(s) => (1, 0, *s),
    }
}

fn coord_slots(f: &Fetch) -> Option<[Slot; 4]> {
    match f {
        Fetch::Texture {
            coords: CoordSlots::Slots(s),
            ..
        }
        | Fetch::TexCoord(CoordSlots::Slots(s))
        | Fetch::Depth(CoordSlots::Slots(s)) => Some(*s),
        _ => None,
    }
}

fn set_coord_slots(f: &mut Fetch, to: [Slot; 4]) {
    if let Fetch::Texture {
        coords: CoordSlots::Slots(s),
        ..
    }
    | Fetch::TexCoord(CoordSlots::Slots(s))
    | Fetch::Depth(CoordSlots::Slots(s)) = f
    {
        *s = to;
    }
}
