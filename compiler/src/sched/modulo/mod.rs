//! Placing one fragment's inputs, ops and outputs in time and in banks.
//!
//! One routine serves both schedulers: with `ii = None` it is a list scheduler for one
//! fragment (an unbounded reservation table), with `ii = Some(n)` a modulo scheduler
//! whose reservation table has `n` rows, so that the fragments started every `n` cycles
//! never compete for a resource. Items (input transfers, ops, output transfers) are taken
//! in order of critical-path height among those whose producers are placed, each at the
//! earliest cycle where its issue slot, the read ports of its operands' banks, the write
//! port of its result's bank and its bus are free. A value's bank is chosen when it is
//! placed: never a bank where a consumer's other operands already use up the read ports,
//! then the bank with the fewest live values. An input's components land in the same
//! cycle (one bus transfer), each through a write port of its own bank, so they are
//! chosen together: greedily in component order, and by a small search when that
//! leaves a component without a bank although an assignment exists.
//!
//! This is iterative modulo scheduling without the eviction step: when an item finds no
//! cycle in a full turn of the table, or an operand would have to live longer than II,
//! the attempt fails and the driver raises II.
//!
//! Per-value state (banks, landing cycles, readers, committed read rows) lives in
//! vectors indexed by a dense value number (`ValueIds`); `Timing`'s maps are filled
//! once at the end. Measured (callgrind, instructions in `sched::schedule` of `texshade
//! compile tests/shaders/X.tsh --emit bytecode -o /tmp/x.bin`, release), ordered maps ->
//! vectors: fig2 3.18 M -> 2.36 M, shadow3 9.43 M -> 7.06 M, shadow4 16.72 M -> 13.64 M,
//! brdf5 7.08 M -> 4.80 M; bytecode byte-identical. Of shadow4's 13.6 M, 9.6 M was
//! [`crate::regalloc::rebalance`] (3.6 M since; placement is now ~2.9 M of 7.6 M).
//!
//! Since (same command; decisions unchanged, checked on the corpus and 1,500 random
//! stages under six machines): the next item taken from a heap of ready items instead of
//! a scan of all items per step; a value's excluded banks found in one pass over value
//! numbers; `Timing`'s maps built in bulk from sorted sequences; read sets flat; and a
//! [`PreloadMemo`] per schedule search, so that the list schedule and the first II share
//! the preloads' bank colouring and the stage's value numbers, lists and readers.
//! Placement of shadow4 2.9 M -> 1.63 M (the list schedule 1.02 M, which colours the
//! preloads, 0.35 M of it; II = 80 0.61 M). The colouring then counted the components
//! landing together by a scan of all input components per candidate bank (quadratic in
//! the inputs); counted as they are coloured: shadow4 5.10 M -> 4.80 M, shadow3 3.11 M ->
//! 2.93 M, brdf5 2.15 M -> 1.96 M, fig2 1.70 M -> 1.64 M.

use std::cell::RefCell;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::Arc;

use super::bounds::{input_reads, Bounds};
use super::{distinct, is_preload};
use crate::timing::{Resource, Timing};
use crate::entity::SecondaryMap;
use crate::machine::Machine;
use crate::scalar::{Operand, ResultValue, ScalarNode, ScalarStage, Value, Values};

/// The distinct constants and params a stage reads, in first-use order.
pub fn preload_values(stage: &ScalarStage) -> Vec<Operand> {
    let reads = stage
        .nodes
        .iter()
        .flat_map(|n| n.args[..n.op.arity()].iter().copied())
        .chain(stage.results.iter().flatten().flatten().copied());
    distinct(reads.filter(|&o| is_preload(o)))
}

/// Bank `b` as a bit of a bank set (a validated machine has at most 64 banks).
fn bank_bit(b: u8) -> u64 {
    1u64.checked_shl(u32::from(b)).unwrap_or(0)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Item {
    Input(u16),
    Node(u32),
    Output(u32),
}

/// The reservation table: one row per cycle (list) or per cycle mod II (modulo).
struct Table {
    ii: Option<u32>,
    banks: usize,
    slots: Vec<u32>,
    /// Distinct values read from each bank in the row: `reads[row * banks + bank]`.
    reads: Vec<Vec<Operand>>,
    writes: Vec<Vec<u32>>,
    in_bus: Vec<u32>,
    out_bus: Vec<u32>,
}

impl Table {
    fn new(ii: Option<u32>, banks: usize) -> Table {
        let mut t = Table {
            ii,
            banks,
            slots: Vec::new(),
            reads: Vec::new(),
            writes: Vec::new(),
            in_bus: Vec::new(),
            out_bus: Vec::new(),
        };
        if let Some(ii) = ii {
            t.grow(ii as usize);
        }
        t
    }

    fn grow(&mut self, rows: usize) {
        while self.slots.len() < rows {
            self.slots.push(0);
            self.reads.extend((0..self.banks).map(|_| Vec::new()));
            self.writes.push(vec![0; self.banks]);
            self.in_bus.push(0);
            self.out_bus.push(0);
        }
    }

    fn row(&mut self, cycle: u32) -> usize {
        let r = match self.ii {
            Some(ii) => (cycle % ii) as usize,
            None => cycle as usize,
        };
        self.grow(r + 1);
        r
    }

    /// The distinct values read from bank `b` in `row`.
    fn reads(&self, row: usize, b: usize) -> &Vec<Operand> {
        &self.reads[row * self.banks + b]
    }

    fn reads_mut(&mut self, row: usize, b: usize) -> &mut Vec<Operand> {
        &mut self.reads[row * self.banks + b]
    }

    /// Rows in use (list mode): beyond them the table is empty.
    fn used_rows(&self) -> u32 {
        self.slots.len() as u32
    }
}

/// How to place: earliest issue cycles per node (copies placed late on purpose), and
/// whether lifetimes longer than II are allowed (a trial run that shows where copies
/// are needed).
#[derive(Clone, Copy, Debug)]
pub struct Options<'a> {
    pub not_before: &'a [u32],
    pub long_lifetimes: bool,
    /// Where the preloads' banks of earlier placements of the same stage are kept.
    pub preloads: Option<&'a PreloadMemo>,
}

/// What one schedule search keeps from one placement of a stage for the next placement
/// of the same stage on the same machine (the list schedule and the first II place the
/// same stage):
///
/// * the banks `Placer::place_preloads` chose (the colouring was a sixth of shadow4's
///   schedule). It reads only the stage's operands and the machine, never II or the
///   table; debug builds recompute it on every reuse and check that it agrees;
/// * the value numbers, operand lists and readers, which depend on the operands alone.
#[derive(Debug, Default)]
pub struct PreloadMemo {
    banks: RefCell<Option<PreloadBanks>>,
    facts: RefCell<Option<StageFacts>>,
}

/// The operands of a stage: what the memo's entries are for.
#[derive(Debug)]
struct StageKey {
    nodes: Vec<ScalarNode>,
    results: Vec<ResultValue>,
    inputs: usize,
    consts: usize,
}

impl StageKey {
    fn new(stage: &ScalarStage) -> StageKey {
        StageKey {
            nodes: stage.nodes.clone(),
            results: stage.results.clone(),
            inputs: stage.inputs.len(),
            consts: stage.consts.len(),
        }
    }

    fn is_for(&self, stage: &ScalarStage) -> bool {
        self.inputs == stage.inputs.len()
            && self.consts == stage.consts.len()
            && self.nodes == stage.nodes
            && self.results == stage.results
    }
}

#[derive(Debug)]
struct PreloadBanks {
    key: StageKey,
    /// Per value number: the bank (preloads only), and the values per bank.
    bank: SecondaryMap<Value, Option<u8>>,
    load: Vec<u32>,
}

/// What the placer derives from a stage's operands alone.
#[derive(Debug)]
struct StageFacts {
    key: StageKey,
    ids: Arc<Values>,
    /// The distinct operands of each reader (node, then result), in first-use order.
    lists: Vec<Vec<Operand>>,
    /// The same lists as value numbers.
    list_ids: Vec<Vec<Value>>,
    /// Per value: the readers' entries in `lists`.
    readers: SecondaryMap<Value, Vec<u32>>,
}

impl StageFacts {
    fn new(stage: &ScalarStage) -> StageFacts {
        let ids = Arc::new(Values::new(stage));
        let lists: Vec<Vec<Operand>> = stage
            .nodes
            .iter()
            .map(|n| distinct(n.args[..n.op.arity()].iter().copied()))
            .chain(
                stage
                    .results
                    .iter()
                    .map(|r| distinct(r.iter().flatten().copied())),
            )
            .collect();
        let list_ids: Vec<Vec<Value>> = lists
            .iter()
            .map(|l| l.iter().map(|&o| ids.of(o)).collect())
            .collect();
        let mut readers = SecondaryMap::with_len(ids.len(), Vec::new());
        for (k, list) in lists.iter().enumerate() {
            for &o in list {
                readers[ids.of(o)].push(k as u32);
            }
        }
        StageFacts {
            key: StageKey::new(stage),
            ids,
            lists,
            list_ids,
            readers,
        }
    }
}

struct Placer<'a> {
    stage: &'a ScalarStage,
    machine: &'a Machine,
    ii: Option<u32>,
    opts: Options<'a>,
    /// The value that found no bank (a clash copies or duplicates may resolve).
    clash: Option<Operand>,
    table: Table,
    /// From [`StageFacts`].
    ids: &'a Arc<Values>,
    lists: &'a [Vec<Operand>],
    list_ids: &'a [Vec<Value>],
    readers: &'a SecondaryMap<Value, Vec<u32>>,
    /// Per value: reads not yet committed.
    pending: SecondaryMap<Value, u32>,
    load: Vec<u32>,
    /// Per value: rows of the table in which it is read (committed reads).
    read_rows: SecondaryMap<Value, Vec<usize>>,
    /// Per value: the row in which it lands (uses a write port).
    write_row: SecondaryMap<Value, Option<usize>>,
    /// Per value: its bank, once chosen (moved to `timing.bank` at the end).
    bank: SecondaryMap<Value, Option<u8>>,
    /// Per value: the cycle it lands (moved to `timing.land` at the end).
    land: SecondaryMap<Value, Option<u32>>,
    /// Why the item being placed could not go at its earliest cycle.
    delayed_by: Option<Resource>,
    timing: Timing,
}

type Attempt<T> = Result<T, String>;

/// Bank choices tried for one input's components in one row before giving up on it.
const SEARCH_STEPS: u32 = 512;

impl<'a> Placer<'a> {
    fn new(
        stage: &'a ScalarStage,
        machine: &'a Machine,
        ii: Option<u32>,
        opts: Options<'a>,
        facts: &'a StageFacts,
    ) -> Placer<'a> {
        let banks = machine.register_banks as usize;
        let (ids, readers) = (&facts.ids, &facts.readers);
        let pending = readers.values().map(|r| r.len() as u32).collect();
        let values = ids.len();
        Placer {
            stage,
            machine,
            ii,
            opts,
            clash: None,
            table: Table::new(ii, banks),
            ids,
            lists: &facts.lists,
            list_ids: &facts.list_ids,
            readers,
            pending,
            load: vec![0; banks],
            read_rows: SecondaryMap::with_len(values, Vec::new()),
            write_row: SecondaryMap::with_len(values, None),
            bank: SecondaryMap::with_len(values, None),
            land: SecondaryMap::with_len(values, None),
            delayed_by: None,
            timing: Timing {
                issue: vec![0; stage.nodes.len()],
                arrival: vec![0; stage.inputs.len()],
                output: vec![0; stage.results.len()],
                values: Arc::clone(ids),
                bank: SecondaryMap::default(),
                land: SecondaryMap::default(),
                last_read: SecondaryMap::default(),
                length: 0,
                length_held_by: None,
            },
        }
    }

    /// True when bank `b` would make some reader of `v` read more distinct values from
    /// `b` than it has ports.
    fn excluded(&self, v: Operand, b: u8) -> bool {
        self.excluded_banks(v) & bank_bit(b) != 0
    }

    /// [`Placer::excluded`] for every bank at once, as bits (at most 64 banks): one pass
    /// over the readers' operand lists instead of one per bank.
    fn excluded_banks(&self, v: Operand) -> u64 {
        let vk = self.ids.of(v);
        let readers = &self.readers[vk];
        let ports = self.machine.read_ports;
        if ports == 0 {
            return if readers.is_empty() { 0 } else { !0 };
        }
        let mut mask = 0u64;
        for &k in readers {
            let list = &self.list_ids[k as usize];
            for &o in list.iter().filter(|&&o| o != vk) {
                let Some(b) = self.bank[o] else {
                    continue;
                };
                if mask & bank_bit(b) != 0 {
                    continue;
                }
                let others = list
                    .iter()
                    .filter(|&&q| q != vk && self.bank[q] == Some(b))
                    .count();
                if others as u32 >= ports {
                    mask |= bank_bit(b);
                }
            }
        }
        mask
    }

    fn bank_of(&self, o: Operand) -> Option<u8> {
        self.bank[self.ids.of(o)]
    }

    fn set_bank(&mut self, o: Operand, b: Option<u8>) {
        let k = self.ids.of(o);
        self.bank[k] = b;
    }

    /// A bank for `v` landing in table row `wrow`, next to `extra` writes landing with it.
    /// `Ok(None)`: no write port free in that row; `Err`: no bank can ever work.
    fn pick_bank(&self, v: Operand, wrow: Option<usize>, extra: &[u8]) -> Attempt<Option<u8>> {
        let mut best: Option<(bool, u32, u8)> = None;
        let mut any_allowed = false;
        let excluded = self.excluded_banks(v);
        for b in 0..self.machine.register_banks as u8 {
            if excluded & bank_bit(b) != 0 {
                continue;
            }
            any_allowed = true;
            if let Some(r) = wrow {
                let w = self.table.writes[r][b as usize]
                    + extra.iter().filter(|&&e| e == b).count() as u32;
                if w >= self.machine.write_ports {
                    continue;
                }
            }
            let key = self.bank_preference(b);
            if best.is_none_or(|k| key < k) {
                best = Some(key);
            }
        }
        if !any_allowed {
            return Err(format!(
                "the operands read together with {v} cannot be spread over {} banks",
                self.machine.register_banks
            ));
        }
        Ok(best.map(|k| k.2))
    }

    /// How banks rank for a new value, least first: one with a free register, then the
    /// fewest live values, then the lowest number.
    fn bank_preference(&self, b: u8) -> (bool, u32, u8) {
        let load = self.load[b as usize];
        (load >= self.machine.registers_per_bank, load, b)
    }

    fn land_of(&self, o: Operand) -> u32 {
        self.land[self.ids.of(o)].unwrap_or(0)
    }

    /// True while `v` still occupies a register in the placement (not yet fully read).
    fn is_live(&self, v: Operand) -> bool {
        is_preload(v) || self.pending[self.ids.of(v)] > 0
    }

    /// Can `v` move to bank `to` without breaking a committed read, its landing write or
    /// the co-read rule?
    fn can_move(&self, v: Operand, to: u8) -> bool {
        let ti = to as usize;
        let k = self.ids.of(v);
        if self.bank[k] == Some(to)
            || self.excluded(v, to)
            || self.load[ti] >= self.machine.registers_per_bank
        {
            return false;
        }
        if let Some(r) = self.write_row[k] {
            if self.table.writes[r][ti] >= self.machine.write_ports {
                return false;
            }
        }
        self.read_rows[k]
            .iter()
            .all(|&r| (self.table.reads(r, ti).len() as u32) < self.machine.read_ports)
    }

    fn move_value(&mut self, v: Operand, to: u8) {
        let k = self.ids.of(v);
        let Some(from) = self.bank[k] else {
            return;
        };
        let (fi, ti) = (from as usize, to as usize);
        if let Some(r) = self.write_row[k] {
            self.table.writes[r][fi] -= 1;
            self.table.writes[r][ti] += 1;
        }
        for &r in &self.read_rows[k] {
            self.table.reads_mut(r, fi).retain(|&o| o != v);
            self.table.reads_mut(r, ti).push(v);
        }
        if self.is_live(v) {
            self.load[fi] -= 1;
            self.load[ti] += 1;
        }
        self.bank[k] = Some(to);
    }

    /// New reads per bank if the distinct values `vals` (those with a bank) are read in
    /// `row`.
    fn extra_reads(&self, row: usize, vals: &[Operand]) -> Vec<u32> {
        let mut extra = vec![0u32; self.table.banks];
        for v in vals {
            if let Some(b) = self.bank_of(*v) {
                if !self.table.reads(row, b as usize).contains(v) {
                    extra[b as usize] += 1;
                }
            }
        }
        extra
    }

    /// Can the distinct values `vals` be read in `row`? Checks read ports, moving an
    /// operand to another bank when that resolves a conflict, and picks banks for
    /// constants and params read here for the first time (returned, to be assigned when
    /// the read is committed). Under a modulo schedule no value may live longer than II
    /// (then `Err`).
    fn reads_fit(
        &mut self,
        row: usize,
        cycle: u32,
        vals: &[Operand],
    ) -> Attempt<Option<Vec<(Operand, u8)>>> {
        if let Some(ii) = self.ii.filter(|_| !self.opts.long_lifetimes) {
            for &v in vals.iter().filter(|&&v| !is_preload(v)) {
                if cycle - self.land_of(v) + 1 > ii {
                    return Err(format!("{v} would live longer than II = {ii}"));
                }
            }
        }
        let ports = self.machine.read_ports;
        let over = |p: &Placer, extra: &[u32]| {
            (0..p.table.banks).find(|&b| p.table.reads(row, b).len() as u32 + extra[b] > ports)
        };
        let mut extra = self.extra_reads(row, vals);
        let mut moves = 0;
        while let Some(b) = over(self, &extra) {
            // Move one of our operands out of the crowded bank, to the least loaded bank
            // that still has a port free in this row.
            let mut best: Option<(u32, Operand, u8)> = None;
            for &v in vals {
                if self.bank_of(v) != Some(b as u8) || self.table.reads(row, b).contains(&v) {
                    continue;
                }
                for to in 0..self.machine.register_banks as u8 {
                    let t = to as usize;
                    let room = self.table.reads(row, t).len() as u32 + extra[t] < ports;
                    if room && self.can_move(v, to) {
                        let key = (self.load[t], v, to);
                        if best.is_none_or(|k| key.0 < k.0) {
                            best = Some(key);
                        }
                    }
                }
            }
            match best {
                Some((_, v, to)) if moves < 2 * vals.len() => {
                    self.move_value(v, to);
                    moves += 1;
                    extra = self.extra_reads(row, vals);
                }
                _ => return Ok(None),
            }
        }
        let mut fresh = Vec::new();
        for &v in vals.iter().filter(|&&v| self.bank_of(v).is_none()) {
            let mut best: Option<(u32, u8)> = None;
            for b in 0..self.machine.register_banks as u8 {
                let bi = b as usize;
                let taken = fresh.iter().filter(|&&(_, fb)| fb == b).count() as u32;
                if self.table.reads(row, bi).len() as u32 + extra[bi] + taken >= ports
                    || self.load[bi] >= self.machine.registers_per_bank
                    || self.excluded(v, b)
                {
                    continue;
                }
                if best.is_none_or(|k| self.load[bi] < k.0) {
                    best = Some((self.load[bi], b));
                }
            }
            match best {
                Some((_, b)) => fresh.push((v, b)),
                None => return Ok(None),
            }
        }
        Ok(Some(fresh))
    }

    fn commit_reads(&mut self, row: usize, vals: &[Operand], fresh: &[(Operand, u8)]) {
        for &(v, b) in fresh {
            self.assign(v, b, None);
        }
        for &v in vals {
            let k = self.ids.of(v);
            // Every value read has had a bank since `reads_fit` (or `fresh`).
            let b = self.bank[k].unwrap_or(0) as usize;
            if !self.table.reads(row, b).contains(&v) {
                self.table.reads_mut(row, b).push(v);
                self.read_rows[k].push(row);
            }
            let p = &mut self.pending[k];
            if *p > 0 {
                *p -= 1;
                if *p == 0 && !is_preload(v) {
                    self.load[b] -= 1;
                }
            }
        }
    }

    fn assign(&mut self, v: Operand, b: u8, land: Option<u32>) {
        let k = self.ids.of(v);
        self.bank[k] = Some(b);
        self.load[b as usize] += 1;
        if land.is_some() {
            self.land[k] = land;
        }
    }

    /// Cycles to try from `earliest` with the given step: one turn of a modulo table,
    /// or (list) until past every reservation.
    fn window(&self, earliest: u32, step: u32) -> impl Iterator<Item = u32> {
        let span = match self.ii {
            Some(ii) => ii,
            None => self.table.used_rows().saturating_sub(earliest) + 8 * step + 8,
        };
        (0..span.div_ceil(step)).map(move |k| earliest + k * step)
    }

    /// Note why a candidate cycle was refused (the first reason counts).
    fn refuse(&mut self, why: Resource) {
        self.delayed_by.get_or_insert(why);
    }

    /// Banks for the constants and params, chosen before anything is placed: a greedy
    /// colouring of the values read together (the constants, params and input
    /// components), busiest first, so that a value read with many others (a constant
    /// shared by every component, an input read by a whole chain) gets a bank first and
    /// the rest avoid it. Input components only guide the choice here; they take their
    /// banks when they land.
    fn place_preloads(&mut self, masks: &[u8]) {
        let mut vals: Vec<Operand> = preload_values(self.stage);
        for (i, &m) in masks.iter().enumerate() {
            vals.extend(
                (0..4u8)
                    .filter(|c| m & (1 << c) != 0)
                    .map(|comp| Operand::Input {
                        input: i as u16,
                        comp,
                    }),
            );
        }
        let degree = |v: &Operand| -> usize {
            self.readers[self.ids.of(*v)]
                .iter()
                .map(|&k| self.lists[k as usize].len())
                .sum()
        };
        vals.sort_by_key(|v| std::cmp::Reverse(degree(v)));
        let banks = self.table.banks;
        let mut count = vec![0u32; banks];
        // Components of each input already given each bank: `landing[input * banks + b]`
        // (counted as they are coloured, not by a scan of every component per bank).
        let mut landing = vec![0u32; masks.len() * banks];
        for &v in &vals {
            let input = match v {
                Operand::Input { input, .. } => Some(input as usize),
                _ => None,
            };
            let excluded = self.excluded_banks(v);
            let mut best: Option<(u32, u8)> = None;
            for b in 0..self.machine.register_banks as u8 {
                let landing = input.map_or(0, |i| landing[i * banks + b as usize]);
                if excluded & bank_bit(b) != 0
                    || landing >= self.machine.write_ports
                    || count[b as usize] >= self.machine.registers_per_bank
                {
                    continue;
                }
                if best.is_none_or(|k| count[b as usize] < k.0) {
                    best = Some((count[b as usize], b));
                }
            }
            let b = best.map_or_else(
                || {
                    (0..self.machine.register_banks as u8)
                        .min_by_key(|&b| count[b as usize])
                        .unwrap_or(0)
                },
                |k| k.1,
            );
            count[b as usize] += 1;
            self.set_bank(v, Some(b));
            if let Some(i) = input {
                landing[i * banks + b as usize] += 1;
            }
        }
        for v in vals {
            if is_preload(v) {
                let b = self.bank_of(v).unwrap_or(0);
                self.load[b as usize] += 1;
            } else {
                self.set_bank(v, None);
            }
        }
    }

    fn place_input(&mut self, i: u16, mask: u8) -> Attempt<()> {
        let pes = self.machine.processing_elements;
        let comps: Vec<Operand> = (0..4u8)
            .filter(|c| mask & (1 << c) != 0)
            .map(|comp| Operand::Input { input: i, comp })
            .collect();
        let cycles: Vec<u32> = self.window(0, pes).collect();
        for t in cycles {
            let row = self.table.row(t);
            if self.table.in_bus[row] >= self.machine.input_bus {
                self.refuse(Resource::InputBus);
                continue;
            }
            let wrow = self.table.row(t + 1);
            let greedy = self.greedy_banks(&comps, wrow);
            let chosen = match greedy {
                Ok(Some(chosen)) => chosen,
                greedy => match self.search_banks(&comps, wrow) {
                    Some(chosen) => chosen,
                    None => {
                        if let Err((c, why)) = greedy {
                            self.clash = Some(c);
                            return Err(why);
                        }
                        self.refuse(Resource::WritePorts);
                        continue;
                    }
                },
            };
            self.table.in_bus[row] += 1;
            for (&c, &b) in comps.iter().zip(&chosen) {
                self.table.writes[wrow][b as usize] += 1;
                let k = self.ids.of(c);
                self.write_row[k] = Some(wrow);
                self.assign(c, b, Some(t + 1));
            }
            self.timing.arrival[i as usize] = t;
            return Ok(());
        }
        self.clash = comps.first().copied();
        Err(format!(
            "input {i}: no bus cycle where its {} components can land (the operands read with \
             them must sit in other banks; {} banks take {} writes per cycle)",
            comps.len(),
            self.machine.register_banks,
            self.machine.register_banks * self.machine.write_ports
        ))
    }

    /// Banks for an input's components landing in `wrow`, each in turn taking the bank
    /// `pick_bank` prefers. `Ok(None)`: some component found no free write port; `Err`:
    /// some component can go in no bank at all, given the others' choices.
    fn greedy_banks(
        &mut self,
        comps: &[Operand],
        wrow: usize,
    ) -> Result<Option<Vec<u8>>, (Operand, String)> {
        let mut chosen: Vec<u8> = Vec::new();
        let mut outcome = Ok(None);
        for &c in comps {
            match self.pick_bank(c, Some(wrow), &chosen) {
                Ok(Some(b)) => {
                    chosen.push(b);
                    // Tentatively, so that the next component avoids it if co-read.
                    self.set_bank(c, Some(b));
                }
                Ok(None) => break,
                Err(why) => {
                    outcome = Err((c, why));
                    break;
                }
            }
        }
        for &c in comps {
            self.set_bank(c, None);
        }
        if chosen.len() == comps.len() {
            outcome = Ok(Some(chosen));
        }
        outcome
    }

    /// Banks for an input's components landing in `wrow` where the greedy choice found
    /// none: early components taking the least loaded banks can leave a later one, read
    /// with values in most banks, nowhere to land although an assignment exists (the
    /// scheduler proptest found one: components allowed in 7, 5, 2 and 8 banks). A
    /// depth-first search, the component with the fewest banks left first, each trying
    /// banks in `pick_bank`'s order; which banks a component may take depends on where
    /// co-read components went, so they are recounted at every depth. `SEARCH_STEPS`
    /// bounds the work on wide machines where no assignment exists.
    fn search_banks(&mut self, comps: &[Operand], wrow: usize) -> Option<Vec<u8>> {
        let mut chosen: Vec<Option<u8>> = vec![None; comps.len()];
        let mut steps = SEARCH_STEPS;
        let found = self.search_step(comps, wrow, &mut chosen, &mut steps);
        for &c in comps {
            self.set_bank(c, None);
        }
        found.then(|| chosen.iter().map(|b| b.unwrap_or(0)).collect())
    }

    fn search_step(
        &mut self,
        comps: &[Operand],
        wrow: usize,
        chosen: &mut [Option<u8>],
        steps: &mut u32,
    ) -> bool {
        // The unplaced component with the fewest candidate banks, and those banks.
        let mut next: Option<(usize, Vec<u8>)> = None;
        for (k, &c) in comps.iter().enumerate() {
            if chosen[k].is_some() {
                continue;
            }
            let excluded = self.excluded_banks(c);
            let mut banks: Vec<u8> = (0..self.machine.register_banks as u8)
                .filter(|&b| {
                    let landing = chosen.iter().filter(|&&x| x == Some(b)).count() as u32;
                    excluded & bank_bit(b) == 0
                        && self.table.writes[wrow][b as usize] + landing < self.machine.write_ports
                })
                .collect();
            if next
                .as_ref()
                .is_none_or(|(_, best)| banks.len() < best.len())
            {
                banks.sort_by_key(|&b| self.bank_preference(b));
                next = Some((k, banks));
            }
        }
        let Some((k, banks)) = next else {
            return true;
        };
        for b in banks {
            if *steps == 0 {
                return false;
            }
            *steps -= 1;
            chosen[k] = Some(b);
            self.set_bank(comps[k], Some(b));
            if self.search_step(comps, wrow, chosen, steps) {
                return true;
            }
            chosen[k] = None;
            self.set_bank(comps[k], None);
        }
        false
    }

    fn place_node(&mut self, i: u32) -> Attempt<()> {
        let n = self.stage.nodes[i as usize];
        let vals = distinct(n.args[..n.op.arity()].iter().copied());
        let earliest = vals.iter().map(|&v| self.land_of(v)).max().unwrap_or(0);
        let asked = self.opts.not_before.get(i as usize).copied().unwrap_or(0);
        let lat = self.machine.latency(n.op);
        // A copy asked for late tries from there on, then earlier, back to its operand.
        let late = asked > earliest;
        let mut cycles: Vec<u32> = self.window(earliest.max(asked), 1).collect();
        if late {
            cycles.extend((earliest..asked).rev());
        }
        for t in cycles {
            let row = self.table.row(t);
            if self.table.slots[row] >= self.machine.issue_slots {
                self.refuse(Resource::Slots);
                continue;
            }
            let fits = match self.reads_fit(row, t, &vals) {
                Err(_) if late => continue,
                other => other?,
            };
            let Some(fresh) = fits else {
                self.refuse(Resource::ReadPorts);
                continue;
            };
            let wrow = self.table.row(t + lat);
            let v = Operand::Node(i);
            // The result's bank must also avoid the constants picked for this op.
            for &(p, b) in &fresh {
                self.set_bank(p, Some(b));
            }
            let bank = self.pick_bank(v, Some(wrow), &[]);
            for &(p, _) in &fresh {
                self.set_bank(p, None);
            }
            if bank.is_err() {
                self.clash = Some(v);
            }
            if let Some(b) = bank? {
                self.table.slots[row] += 1;
                self.table.writes[wrow][b as usize] += 1;
                self.write_row[self.ids.of(v)] = Some(wrow);
                self.commit_reads(row, &vals, &fresh);
                self.assign(v, b, Some(t + lat));
                self.timing.issue[i as usize] = t;
                return Ok(());
            }
            self.refuse(Resource::WritePorts);
        }
        Err(format!("no cycle for node {i}"))
    }

    fn place_output(&mut self, r: u32) -> Attempt<()> {
        let pes = self.machine.processing_elements;
        let vals = distinct(self.stage.results[r as usize].iter().flatten().copied());
        let earliest = vals.iter().map(|&v| self.land_of(v)).max().unwrap_or(0);
        let cycles: Vec<u32> = self.window(earliest.div_ceil(pes) * pes, pes).collect();
        for t in cycles {
            let row = self.table.row(t);
            if self.table.out_bus[row] >= self.machine.output_bus {
                self.refuse(Resource::OutputBus);
                continue;
            }
            let Some(fresh) = self.reads_fit(row, t, &vals)? else {
                self.refuse(Resource::ReadPorts);
                continue;
            };
            self.table.out_bus[row] += 1;
            self.commit_reads(row, &vals, &fresh);
            self.timing.output[r as usize] = t;
            return Ok(());
        }
        Err(format!("no bus cycle for result {r}"))
    }

    fn producers(&self, item: Item) -> Vec<Item> {
        let of = |o: &Operand| match *o {
            Operand::Node(j) => Some(Item::Node(j)),
            Operand::Input { input, .. } => Some(Item::Input(input)),
            _ => None,
        };
        match item {
            Item::Input(_) => Vec::new(),
            Item::Node(i) => {
                let n = &self.stage.nodes[i as usize];
                n.args[..n.op.arity()].iter().filter_map(of).collect()
            }
            Item::Output(r) => self.stage.results[r as usize]
                .iter()
                .flatten()
                .filter_map(of)
                .collect(),
        }
    }

    fn run(&mut self, bounds: &Bounds) -> Attempt<()> {
        let masks = input_reads(self.stage);
        self.remembered_preloads(&masks);
        let mut items: Vec<(Item, u32)> = Vec::new();
        items.extend(
            (0..self.stage.inputs.len()).map(|i| (Item::Input(i as u16), bounds.input_height[i])),
        );
        items.extend(
            (0..self.stage.nodes.len()).map(|i| (Item::Node(i as u32), bounds.node_height[i])),
        );
        items.extend((0..self.stage.results.len()).map(|r| (Item::Output(r as u32), 1)));
        let preds: Vec<Vec<Item>> = items.iter().map(|&(it, _)| self.producers(it)).collect();
        let mut delays: Vec<Option<Resource>> = vec![None; items.len()];
        let index_of = |it: Item, stage: &ScalarStage| match it {
            Item::Input(i) => i as usize,
            Item::Node(i) => stage.inputs.len() + i as usize,
            Item::Output(r) => stage.inputs.len() + stage.nodes.len() + r as usize,
        };
        // The next item is the ready one of greatest height, the first in item order on
        // a tie: a heap of the ready items, fed as each item's last producer is placed
        // (a scan of all items per step was a tenth of the placement).
        let mut waiting: Vec<u32> = preds.iter().map(|p| p.len() as u32).collect();
        let mut first = vec![0usize; items.len() + 1];
        for p in preds.iter().flatten() {
            first[index_of(*p, self.stage) + 1] += 1;
        }
        for k in 0..items.len() {
            first[k + 1] += first[k];
        }
        let mut consumers = vec![0u32; first[items.len()]];
        let mut fill = first.clone();
        for (k, p) in preds.iter().enumerate() {
            for &q in p {
                let q = index_of(q, self.stage);
                consumers[fill[q]] = k as u32;
                fill[q] += 1;
            }
        }
        let mut ready: BinaryHeap<(u32, Reverse<usize>)> = (0..items.len())
            .filter(|&k| waiting[k] == 0)
            .map(|k| (items[k].1, Reverse(k)))
            .collect();
        for _ in 0..items.len() {
            let Some((_, Reverse(k))) = ready.pop() else {
                return Err("the stage has a dependency cycle".into());
            };
            self.delayed_by = None;
            match items[k].0 {
                Item::Input(i) => self.place_input(i, masks[i as usize])?,
                Item::Node(i) => self.place_node(i)?,
                Item::Output(r) => self.place_output(r)?,
            }
            delays[k] = self.delayed_by.take();
            for &c in &consumers[first[k]..first[k + 1]] {
                let c = c as usize;
                waiting[c] -= 1;
                if waiting[c] == 0 {
                    ready.push((items[c].1, Reverse(c)));
                }
            }
        }
        self.finish();
        if self.timing.length > bounds.length {
            let blame = self.blame(&preds, &delays, &index_of);
            self.timing.length_held_by = Some(blame);
        }
        Ok(())
    }

    /// [`Placer::place_preloads`], or its result for this stage from the memo.
    fn remembered_preloads(&mut self, masks: &[u8]) {
        let Some(memo) = self.opts.preloads else {
            self.place_preloads(masks);
            return;
        };
        if let Some(kept) = memo
            .banks
            .borrow()
            .as_ref()
            .filter(|k| k.key.is_for(self.stage))
        {
            if cfg!(debug_assertions) {
                self.place_preloads(masks);
                assert!(
                    self.bank == kept.bank && self.load == kept.load,
                    "the preloads' banks depend on more than the stage and the machine"
                );
            }
            self.bank.clone_from(&kept.bank);
            self.load.clone_from(&kept.load);
            return;
        }
        self.place_preloads(masks);
        *memo.banks.borrow_mut() = Some(PreloadBanks {
            key: StageKey::new(self.stage),
            bank: self.bank.clone(),
            load: self.load.clone(),
        });
    }

    /// The resource that delayed the critical path most: walk back from the last output
    /// through the operand that arrived last, adding up the cycles each item waited
    /// beyond its operands. With no such wait the bus order is to blame (the bound
    /// assumes the best order of arrivals).
    fn blame(
        &self,
        preds: &[Vec<Item>],
        delays: &[Option<Resource>],
        index_of: &dyn Fn(Item, &ScalarStage) -> usize,
    ) -> Resource {
        let t = &self.timing;
        let start = |it: Item| match it {
            Item::Input(i) => t.arrival[i as usize],
            Item::Node(i) => t.issue[i as usize],
            Item::Output(r) => t.output[r as usize],
        };
        let ready = |it: Item| match it {
            Item::Input(i) => t.arrival[i as usize] + 1,
            Item::Node(i) => {
                t.issue[i as usize] + self.machine.latency(self.stage.nodes[i as usize].op)
            }
            Item::Output(r) => t.output[r as usize] + 1,
        };
        let mut tally: Vec<(Resource, u32)> = Vec::new();
        let mut cur = (0..self.stage.results.len())
            .map(|r| Item::Output(r as u32))
            .max_by_key(|&it| start(it));
        while let Some(it) = cur {
            let k = index_of(it, self.stage);
            let earliest = preds[k].iter().map(|&p| ready(p)).max().unwrap_or(0);
            let earliest = match it {
                Item::Output(_) => {
                    earliest.div_ceil(self.machine.processing_elements)
                        * self.machine.processing_elements
                }
                _ => earliest,
            };
            if let Some(r) = delays[k] {
                let waited = start(it).saturating_sub(earliest).max(1);
                match tally.iter_mut().find(|e| e.0 == r) {
                    Some(e) => e.1 += waited,
                    None => tally.push((r, waited)),
                }
            }
            cur = preds[k].iter().copied().max_by_key(|&p| ready(p));
        }
        tally
            .iter()
            .max_by_key(|e| e.1)
            .map_or(Resource::InputBus, |e| e.0)
    }

    fn finish(&mut self) {
        let t = &mut self.timing;
        t.bank = std::mem::take(&mut self.bank);
        t.land = std::mem::take(&mut self.land);
        let mut last: SecondaryMap<Value, Option<u32>> =
            SecondaryMap::with_len(self.ids.len(), None);
        let ids = &self.ids;
        let mut note = |o: Operand, c: u32| {
            if !is_preload(o) {
                let e = &mut last[ids.of(o)];
                *e = Some(e.map_or(c, |x| x.max(c)));
            }
        };
        for (i, n) in self.stage.nodes.iter().enumerate() {
            for &a in &n.args[..n.op.arity()] {
                note(a, t.issue[i]);
            }
        }
        for (r, res) in self.stage.results.iter().enumerate() {
            for &o in res.iter().flatten() {
                note(o, t.output[r]);
            }
        }
        t.last_read = last;
        // One more than the last cycle in use: output transfers, landings (which use a
        // write port), and input transfers that land nothing.
        let lands = t.land.values().flatten().map(|c| c + 1).max().unwrap_or(0);
        let outs = t.output.iter().map(|c| c + 1).max().unwrap_or(0);
        let ins = t.arrival.iter().map(|c| c + 2).max().unwrap_or(0);
        t.length = lands.max(outs).max(ins).max(1);
    }
}

/// Why one placement attempt failed: the resource that refused the item that could not
/// be placed, and a sentence.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Failure {
    pub resource: Resource,
    pub reason: String,
    /// A value that found no bank: copies or duplicated preloads may resolve it.
    pub clash: Option<Operand>,
}

/// Place a fragment: a list schedule (`ii = None`) or a modulo schedule at `ii`.
pub fn place(
    stage: &ScalarStage,
    machine: &Machine,
    ii: Option<u32>,
    bounds: &Bounds,
    opts: Options,
) -> Result<Timing, Failure> {
    // The stage's facts: the memo's when it holds this stage's, else made (and kept).
    let (local, kept);
    let facts: &StageFacts = match opts.preloads {
        Some(memo) => {
            let held = memo
                .facts
                .borrow()
                .as_ref()
                .is_some_and(|f| f.key.is_for(stage));
            if !held {
                *memo.facts.borrow_mut() = Some(StageFacts::new(stage));
            }
            kept = memo.facts.borrow();
            match kept.as_ref() {
                Some(f) => f,
                None => {
                    local = StageFacts::new(stage);
                    &local
                }
            }
        }
        None => {
            local = StageFacts::new(stage);
            &local
        }
    };
    let mut p = Placer::new(stage, machine, ii, opts, facts);
    match p.run(bounds) {
        Ok(()) => Ok(p.timing),
        Err(reason) => {
            let resource = if reason.contains("longer than II") {
                Resource::Registers
            } else {
                p.delayed_by.unwrap_or(Resource::ReadPorts)
            };
            Err(Failure {
                resource,
                reason,
                clash: p.clash,
            })
        }
    }
}
