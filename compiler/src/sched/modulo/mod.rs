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
//! Bus transfers follow SPEC section 3's shared buses (`table`): a transfer at cycle `t`
//! occupies one bus row per PE, `t .. t + PEs - 1` mod II. An output on a 1-wide bus
//! goes first only where the results still to come keep room (whole runs of PEs free
//! rows); with [`Options::stagger`] transfers are spread for a wider bus.
//!
//! One placement never evicts: when an item finds no cycle in a full turn of the table,
//! or an operand would have to live longer than II, the attempt fails. The driver
//! (`search.rs`) then backs up before it raises II: it places again with the bus
//! transfers spread, the input that lived too long last on the bus
//! ([`Options::late_inputs`]), the node that found no cycle first
//! ([`Options::early_nodes`]), copies for bank clashes and long lifetimes; where those
//! fall short, the producer of a value that outlived II later ([`Options::not_before`],
//! from [`Failure::late_node`]), an input that found no banks to land in first
//! ([`Options::early_inputs`]; so too the input a placement held by the bus has its
//! critical path start from), and items that slipped on the critical path given room
//! where they were ready ([`Options::pins`]). Eviction in Rau's sense is thus a
//! placement again in which the items that blocked the slipped one are kept out of its
//! row.
//!
//! The jobs live apart: `table` is the reservation table, `facts` what the placer
//! derives from the stage's operands alone (kept across placements by a
//! [`PreloadMemo`]), `banks` the choice of banks, and this module the placement in
//! time.
//!
//! # Invariants
//!
//! * Per-value state (banks, landing cycles, readers, committed read rows) is indexed by
//!   the stage's dense [`Value`] numbers, which run in [`Operand`] order; every walk over
//!   values is in that order, and the decisions depend on it (a different order gives
//!   different, equally valid, schedules).
//! * The preloads' banks depend only on the stage's operands and the machine, never on
//!   II or the table: the memo reuses them across the placements of one search (debug
//!   builds recompute and compare).
//! * Read ports broadcast: a row's cost in a bank is the distinct values read from it.
//!
//! What was measured and tried is in `docs/perf.md`.

mod banks;
mod facts;
mod table;

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::Arc;

use super::bounds::{input_reads, Bounds};
use super::{distinct, is_preload};
use crate::entity::SecondaryMap;
use crate::machine::Machine;
use crate::scalar::{Operand, ScalarStage, Value, Values};
use crate::timing::{Resource, Timing};
use facts::{PreloadBanks, StageFacts, StageKey};
use table::{Bus, Table};

pub use facts::PreloadMemo;

/// The distinct constants and params a stage reads, in first-use order.
pub fn preload_values(stage: &ScalarStage) -> Vec<Operand> {
    let reads = stage
        .nodes
        .iter()
        .flat_map(|n| n.args[..n.op.arity()].iter().copied())
        .chain(stage.results.iter().flatten().flatten().copied());
    distinct(reads.filter(|&o| is_preload(o)))
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Item {
    Input(u16),
    Node(u32),
    Output(u32),
}

/// How to place: earliest issue cycles per node (copies placed late on purpose), and
/// whether lifetimes longer than II are allowed (a trial run that shows where copies
/// are needed).
#[derive(Clone, Copy, Debug)]
pub struct Options<'a> {
    pub not_before: &'a [u32],
    pub long_lifetimes: bool,
    /// Modulo variable expansion (with `long_lifetimes`): each fragment's values get
    /// registers of their own, so a value read in one row at two cycles (fragments `f`
    /// and `f + 1`) costs two read ports, not one; preloads still broadcast.
    pub expanding: bool,
    /// Where the preloads' banks of earlier placements of the same stage are kept.
    pub preloads: Option<&'a PreloadMemo>,
    /// Spread the bus transfers: the `j`-th transfer placed on a bus of width `w` starts
    /// no earlier than `floor(j x PEs / w)`. Placing each transfer at its earliest free
    /// cycle packs a bus wider than 1 in blocks (two transfers at 0, two at PEs, ...),
    /// which needs `ceil(k / w) x PEs` rows; spread, `k` transfers fit the `ceil(k x PEs
    /// / w)` rows of the bound. The search asks for it when a bus refused a placement.
    pub stagger: bool,
    /// Inputs whose transfers go after all others (one whose lifetime was too long for
    /// II may fit arriving later), in this order.
    pub late_inputs: &'a [u16],
    /// Nodes placed as soon as they are ready, before any other item (ones that found no
    /// cycle when the table was full may find one earlier in the placement), in order.
    pub early_nodes: &'a [u32],
    /// Inputs whose transfers go before every other item (ones whose components found
    /// no banks with a write port free once the ops had taken them), in this order.
    pub early_inputs: &'a [u16],
    /// 0: the placement described above. Another number perturbs its ties and near
    /// ties, deterministically: item priorities get up to [`VARIANT_SPREAD`] cycles of
    /// height added by a hash of (item, variant), and banks equally loaded are ranked by
    /// a hash of (bank, variant) instead of their number. The search (`search.rs`,
    /// `Search::varied`) places again with a few variants where variant 0 falls short of
    /// a bound, and keeps the best: a cheap way of backing up out of a greedy choice
    /// that a later item pays for (a read-port clash, a bus order).
    pub variant: u32,
    /// Items given room at a cycle before anything is placed (modulo schedules only):
    /// an issue slot for a node, and in the item's row enough banks left with a read port
    /// free for its operands. The room is released when the item itself is placed, which
    /// tries from its earliest cycle as usual. The search pins an item that slipped on
    /// the critical path at the cycle it was ready (`search.rs`, `slipped`): Rau's
    /// eviction, as a placement again with the blocking items kept out of that row.
    pub pins: &'a [Pin],
}

impl Options<'static> {
    /// The plain placement: nothing delayed, pinned or reordered, lifetimes held to II,
    /// no preload memo. The tests' starting point (`..Options::PLAIN`).
    pub const PLAIN: Options<'static> = Options {
        not_before: &[],
        long_lifetimes: false,
        expanding: false,
        preloads: None,
        stagger: false,
        late_inputs: &[],
        early_nodes: &[],
        early_inputs: &[],
        variant: 0,
        pins: &[],
    };
}

/// An item given room at a cycle ([`Options::pins`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pin {
    Node { node: u32, cycle: u32 },
    Output { result: u32, cycle: u32 },
}

/// Most height a variant adds to an item's priority (see [`Options::variant`]).
pub const VARIANT_SPREAD: u32 = 3;

/// A small deterministic hash of `(a, variant)` (SplitMix64's finaliser).
pub(super) fn mix(a: u64, variant: u32) -> u64 {
    let mut z = a
        .wrapping_add(u64::from(variant).wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

struct Placer<'a> {
    stage: &'a ScalarStage,
    machine: &'a Machine,
    ii: Option<u32>,
    opts: Options<'a>,
    /// The value that found no bank (a clash copies or duplicates may resolve).
    clash: Option<Operand>,
    /// See [`Failure`].
    too_long: Option<Operand>,
    /// See [`Failure::late_node`].
    late_node: Option<(u32, u32)>,
    no_cycle: Option<u32>,
    table: Table,
    /// From [`StageFacts`].
    ids: &'a Arc<Values>,
    lists: &'a [Vec<Operand>],
    list_ids: &'a [Vec<Value>],
    readers: &'a SecondaryMap<Value, Vec<u32>>,
    /// Per value: reads not yet committed.
    pending: SecondaryMap<Value, u32>,
    load: Vec<u32>,
    /// Per value: rows of the table in which it is read (committed reads; a row once
    /// per entry of the row's read list).
    read_rows: SecondaryMap<Value, Vec<usize>>,
    /// With [`Options::expanding`]: the (value, cycle) reads committed.
    paid: std::collections::HashSet<(Value, u32)>,
    /// Per value: the row in which it lands (uses a write port).
    write_row: SecondaryMap<Value, Option<usize>>,
    /// Per value: its bank, once chosen (moved to `timing.bank` at the end). Written
    /// through [`Placer::put_bank`], which keeps `excluded` up to date.
    bank: SecondaryMap<Value, Option<u8>>,
    /// Per value: [`Placer::excluded_banks`], kept by [`Placer::put_bank`] (see
    /// `banks.rs`): the banks with a count above 0 in `excluded_count`.
    excluded: SecondaryMap<Value, u64>,
    /// Per value and bank (`value * banks + bank`): the readers of the value whose other
    /// operands use up the bank's read ports.
    excluded_count: Vec<u32>,
    /// Per value: the cycle it lands (moved to `timing.land` at the end).
    land: SecondaryMap<Value, Option<u32>>,
    /// Why the item being placed could not go at its earliest cycle.
    delayed_by: Option<Resource>,
    /// Input and output transfers placed so far.
    placed: (u32, u32),
    /// Per row: banks that must keep a read port free for pinned items not yet placed
    /// ([`Options::pins`]).
    reserved_reads: Vec<u32>,
    /// Per item of the pins: its row, while its room is held.
    pin_rows: Vec<Option<usize>>,
    timing: Timing,
}

type Attempt<T> = Result<T, String>;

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
            too_long: None,
            late_node: None,
            no_cycle: None,
            table: Table::new(ii, banks),
            ids,
            lists: &facts.lists,
            list_ids: &facts.list_ids,
            readers,
            pending,
            load: vec![0; banks],
            read_rows: SecondaryMap::with_len(values, Vec::new()),
            paid: Default::default(),
            write_row: SecondaryMap::with_len(values, None),
            bank: SecondaryMap::with_len(values, None),
            excluded: SecondaryMap::with_len(values, 0),
            excluded_count: vec![0; values * banks],
            land: SecondaryMap::with_len(values, None),
            delayed_by: None,
            placed: (0, 0),
            reserved_reads: Vec::new(),
            pin_rows: Vec::new(),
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

    fn land_of(&self, v: Value) -> u32 {
        self.land[v].unwrap_or(0)
    }

    /// True while `v` still occupies a register in the placement (not yet fully read).
    fn is_live(&self, v: Value) -> bool {
        self.ids.is_preload(v) || self.pending[v] > 0
    }

    /// New reads per bank if the distinct values `vals` (those with a bank) are read in
    /// `row`.
    fn extra_reads(&self, row: usize, cycle: u32, vals: &[Value]) -> Vec<u32> {
        let mut extra = vec![0u32; self.table.banks];
        for v in vals {
            if let Some(b) = self.bank[*v] {
                if !self.read_paid(row, cycle, b as usize, *v) {
                    extra[b as usize] += 1;
                }
            }
        }
        extra
    }

    /// The first of `vals` that would live longer than II if read at `cycle` (and II),
    /// under a modulo schedule without long lifetimes. Apart from [`Placer::reads_fit`]
    /// so that a caller that only skips such a cycle does not format the refusal (the
    /// formatting was 15% of a 4,000-instruction compile).
    fn outlives_ii(&self, cycle: u32, vals: &[Value]) -> Option<(Value, u32)> {
        let ii = self.ii.filter(|_| !self.opts.long_lifetimes)?;
        vals.iter()
            .filter(|&&v| !self.ids.is_preload(v))
            .find(|&&v| cycle - self.land_of(v) + 1 > ii)
            .map(|&v| (v, ii))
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
        vals: &[Value],
    ) -> Attempt<Option<Vec<(Value, u8)>>> {
        if let Some((v, ii)) = self.outlives_ii(cycle, vals) {
            let o = self.ids.operand(v);
            self.too_long = Some(o);
            if let Operand::Node(j) = o {
                // Landing at `cycle + 1 - ii` or later, it would live II cycles at most.
                let lat = self.machine.latency(self.stage.nodes[j as usize].op);
                let issue = (cycle + 1).saturating_sub(ii + lat);
                self.late_node = Some((j, issue));
            }
            return Err(format!("{o} would live longer than II = {ii}"));
        }
        let ports = self.machine.read_ports;
        let over = |p: &Placer, extra: &[u32]| {
            (0..p.table.banks).find(|&b| p.table.reads(row, b).len() as u32 + extra[b] > ports)
        };
        let mut extra = self.extra_reads(row, cycle, vals);
        let mut moves = 0;
        while let Some(b) = over(self, &extra) {
            // Move one of our operands out of the crowded bank, to the least loaded bank
            // that still has a port free in this row.
            let mut best: Option<(u32, Value, u8)> = None;
            for &v in vals {
                if self.bank[v] != Some(b as u8) || self.table.reads(row, b).contains(&v) {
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
                    extra = self.extra_reads(row, cycle, vals);
                }
                _ => return Ok(None),
            }
        }
        let mut fresh = Vec::new();
        for &v in vals.iter().filter(|&&v| self.bank[v].is_none()) {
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
        let reserved = self.reserved_reads.get(row).copied().unwrap_or(0);
        if reserved > 0 {
            let full = (0..self.table.banks)
                .filter(|&b| {
                    let taken = fresh.iter().filter(|&&(_, fb)| fb as usize == b).count() as u32;
                    self.table.reads(row, b).len() as u32 + extra[b] + taken >= ports
                })
                .count() as u32;
            if (self.table.banks as u32).saturating_sub(full) < reserved {
                return Ok(None);
            }
        }
        Ok(Some(fresh))
    }

    /// Hold the room of the pinned items ([`Options::pins`]).
    fn hold_pins(&mut self) {
        if self.ii.is_none() || self.opts.pins.is_empty() {
            return;
        }
        self.reserved_reads = vec![0; self.ii.unwrap_or(0) as usize];
        self.pin_rows = vec![None; self.opts.pins.len()];
        let nodes = self.stage.nodes.len();
        for (k, pin) in self.opts.pins.iter().enumerate() {
            let (cycle, list, node) = match *pin {
                Pin::Node { node, cycle } => (cycle, node as usize, true),
                Pin::Output { result, cycle } => (cycle, nodes + result as usize, false),
            };
            let Some(vals) = self.list_ids.get(list) else {
                continue;
            };
            let row = self.table.row(cycle);
            if node {
                if self.table.slots[row] >= self.machine.issue_slots {
                    continue;
                }
                self.table.slots[row] += 1;
            }
            self.reserved_reads[row] += vals.len() as u32;
            self.pin_rows[k] = Some(row);
        }
    }

    /// Release the room held for `item` before it is placed.
    fn release_pin(&mut self, item: Item) {
        let nodes = self.stage.nodes.len();
        for k in 0..self.pin_rows.len() {
            let (matches, list, node) = match (self.opts.pins[k], item) {
                (Pin::Node { node, .. }, Item::Node(i)) => (node == i, node as usize, true),
                (Pin::Output { result, .. }, Item::Output(r)) => {
                    (result == r, nodes + result as usize, false)
                }
                _ => (false, 0, false),
            };
            if !matches {
                continue;
            }
            if let Some(row) = self.pin_rows[k].take() {
                if node {
                    self.table.slots[row] -= 1;
                }
                self.reserved_reads[row] -= self.list_ids[list].len() as u32;
            }
        }
    }

    /// Is a read of `v` in `row` (at `cycle`) already paid for by a port of bank `b`?
    /// The same value read in that row, or with [`Options::expanding`] the same
    /// fragment's value read in that cycle (a preload: in that row).
    fn read_paid(&self, row: usize, cycle: u32, b: usize, v: Value) -> bool {
        if self.opts.expanding && !self.ids.is_preload(v) {
            self.paid.contains(&(v, cycle))
        } else {
            self.table.reads(row, b).contains(&v)
        }
    }

    fn commit_reads(&mut self, row: usize, cycle: u32, vals: &[Value], fresh: &[(Value, u8)]) {
        for &(v, b) in fresh {
            self.assign(v, b, None);
        }
        for &k in vals {
            // Every value read has had a bank since `reads_fit` (or `fresh`).
            let b = self.bank[k].unwrap_or(0) as usize;
            if !self.read_paid(row, cycle, b, k) {
                self.table.reads_mut(row, b).push(k);
                self.read_rows[k].push(row);
                if self.opts.expanding {
                    self.paid.insert((k, cycle));
                }
            }
            let p = &mut self.pending[k];
            if *p > 0 {
                *p -= 1;
                if *p == 0 && !self.ids.is_preload(k) {
                    self.load[b] -= 1;
                }
            }
        }
    }

    fn assign(&mut self, k: Value, b: u8, land: Option<u32>) {
        self.put_bank(k, Some(b));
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

    /// The earliest start [`Options::stagger`] allows the next transfer on `bus` (0
    /// without it), counting the transfers placed so far.
    fn staggered(&self, bus: Bus) -> u32 {
        if !self.opts.stagger {
            return 0;
        }
        let (placed, width) = match bus {
            Bus::Input => (self.placed.0, self.machine.input_bus),
            Bus::Output => (self.placed.1, self.machine.output_bus),
        };
        placed * self.machine.processing_elements / width.max(1)
    }

    /// Note why a candidate cycle was refused (the first reason counts).
    fn refuse(&mut self, why: Resource) {
        self.delayed_by.get_or_insert(why);
    }

    fn place_input(&mut self, i: u16, mask: u8) -> Attempt<()> {
        let pes = self.machine.processing_elements;
        let comps: Vec<Operand> = (0..4u8)
            .filter(|c| mask & (1 << c) != 0)
            .map(|comp| Operand::Input { input: i, comp })
            .collect();
        let from = self.staggered(Bus::Input);
        for t in self.window(from, 1) {
            if !self
                .table
                .bus_fits(Bus::Input, t, pes, self.machine.input_bus)
            {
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
            self.table.take_bus(Bus::Input, t, pes);
            for (&c, &b) in comps.iter().zip(&chosen) {
                self.table.writes[wrow][b as usize] += 1;
                let k = self.ids.of(c);
                self.write_row[k] = Some(wrow);
                self.assign(k, b, Some(t + 1));
            }
            self.timing.arrival[i as usize] = t;
            self.placed.0 += 1;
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

    fn place_node(&mut self, i: u32) -> Attempt<()> {
        let n = self.stage.nodes[i as usize];
        // The node's distinct operands (`lists[i]`), as value numbers.
        let list_ids = self.list_ids;
        let vals = &list_ids[i as usize];
        let earliest = vals.iter().map(|&v| self.land_of(v)).max().unwrap_or(0);
        let asked = self.opts.not_before.get(i as usize).copied().unwrap_or(0);
        let lat = self.machine.latency(n.op);
        // A copy asked for late tries from there on, then earlier, back to its operand.
        let late = asked > earliest;
        // (Iterated, not collected: a vector of a whole turn of the table per node made
        // the placement quadratic in the stage's length.) Not late, `earliest..asked` is
        // empty.
        let cycles = self
            .window(earliest.max(asked), 1)
            .chain((earliest..asked).rev());
        for t in cycles {
            let row = self.table.row(t);
            if self.table.slots[row] >= self.machine.issue_slots {
                self.refuse(Resource::Slots);
                continue;
            }
            if let Some((v, _)) = self.outlives_ii(t, vals).filter(|_| late) {
                // What reads_fit's refusal records, without formatting it.
                self.too_long = Some(self.ids.operand(v));
                continue;
            }
            let fits = self.reads_fit(row, t, vals)?;
            let Some(fresh) = fits else {
                self.refuse(Resource::ReadPorts);
                continue;
            };
            let wrow = self.table.row(t + lat);
            let v = Operand::Node(i);
            // The result's bank must also avoid the constants picked for this op.
            for &(p, b) in &fresh {
                self.put_bank(p, Some(b));
            }
            let bank = self.pick_bank(v, Some(wrow), &[]);
            for &(p, _) in &fresh {
                self.put_bank(p, None);
            }
            if bank.is_err() {
                self.clash = Some(v);
            }
            if let Some(b) = bank? {
                self.table.slots[row] += 1;
                self.table.writes[wrow][b as usize] += 1;
                let k = self.ids.of(v);
                self.write_row[k] = Some(wrow);
                self.commit_reads(row, t, vals, &fresh);
                self.assign(k, b, Some(t + lat));
                self.timing.issue[i as usize] = t;
                return Ok(());
            }
            self.refuse(Resource::WritePorts);
        }
        self.no_cycle = Some(i);
        Err(format!("no cycle for node {i}"))
    }

    fn place_output(&mut self, r: u32) -> Attempt<()> {
        // First only where the transfers still to come keep room (see `Table::room`),
        // then wherever this one fits.
        for keep_room in [true, false] {
            if self.try_output(r, keep_room)? {
                return Ok(());
            }
        }
        Err(format!("no bus cycle for result {r}"))
    }

    /// Place result `r`'s transfer at the first cycle that fits (and, with `keep_room`,
    /// leaves room on the bus for the results not yet placed); false if none does.
    fn try_output(&mut self, r: u32, keep_room: bool) -> Attempt<bool> {
        let pes = self.machine.processing_elements;
        let width = self.machine.output_bus;
        let still = self.stage.results.len() as u32 - self.placed.1 - 1;
        // The result's distinct operands (`lists[nodes + r]`), as value numbers.
        let list_ids = self.list_ids;
        let vals = &list_ids[self.stage.nodes.len() + r as usize];
        let earliest = vals.iter().map(|&v| self.land_of(v)).max().unwrap_or(0);
        let from = earliest.max(self.staggered(Bus::Output));
        for t in self.window(from, 1) {
            if !self.table.bus_fits(Bus::Output, t, pes, width)
                || (keep_room && self.table.room(Bus::Output, t, pes, width) < still)
            {
                self.refuse(Resource::OutputBus);
                continue;
            }
            let row = self.table.row(t);
            let Some(fresh) = self.reads_fit(row, t, vals)? else {
                self.refuse(Resource::ReadPorts);
                continue;
            };
            self.table.take_bus(Bus::Output, t, pes);
            self.commit_reads(row, t, vals, &fresh);
            self.timing.output[r as usize] = t;
            self.placed.1 += 1;
            return Ok(true);
        }
        Ok(false)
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
        self.hold_pins();
        // Priorities: heights, above them the early nodes, below them the late inputs
        // (each list in its order).
        let top = bounds.node_height.iter().copied().max().unwrap_or(0) + 1;
        let (late, early) = (self.opts.late_inputs, self.opts.early_nodes);
        let mut items: Vec<(Item, u32)> = Vec::new();
        let first = self.opts.early_inputs;
        items.extend((0..self.stage.inputs.len()).map(|i| {
            let h = match late.iter().position(|&l| usize::from(l) == i) {
                Some(k) => (late.len() - k) as u32,
                None => bounds.input_height[i] + late.len() as u32,
            };
            let h = match first.iter().position(|&e| usize::from(e) == i) {
                Some(k) => top + (2 * early.len() + 2 * first.len() - k) as u32,
                None => h,
            };
            (Item::Input(i as u16), h)
        }));
        items.extend((0..self.stage.nodes.len()).map(|i| {
            let h = match early.iter().position(|&e| e as usize == i) {
                Some(k) => top + (2 * early.len() - k) as u32,
                None => bounds.node_height[i],
            };
            (Item::Node(i as u32), h + late.len() as u32)
        }));
        items.extend((0..self.stage.results.len()).map(|r| (Item::Output(r as u32), 1)));
        if self.opts.variant != 0 {
            let v = self.opts.variant;
            for (k, it) in items.iter_mut().enumerate() {
                it.1 += (mix(k as u64, v) % u64::from(VARIANT_SPREAD + 1)) as u32;
            }
        }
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
            if !self.pin_rows.is_empty() {
                self.release_pin(items[k].0);
            }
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
    /// The value that would have lived longer than II (`Resource::Registers`).
    pub too_long: Option<Operand>,
    /// The node that found no cycle in a whole turn of the table.
    pub no_cycle: Option<u32>,
    /// A node whose result would have lived longer than II, and the least issue cycle at
    /// which it would not have (for the reader that failed): placing the producer that
    /// late instead is the search's step before copies ([`Options::not_before`]).
    pub late_node: Option<(u32, u32)>,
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
                too_long: p.too_long,
                no_cycle: p.no_cycle,
                late_node: p.late_node,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scalar::fixtures::blend;
    use crate::sched::bounds;

    /// Every node issues once its operands have landed, every output once its
    /// components have.
    fn check_order(st: &ScalarStage, m: &Machine, t: &Timing) {
        let ready = |o: Operand| t.land_of(o).unwrap_or(0);
        for (i, n) in st.nodes.iter().enumerate() {
            for &a in &n.args[..n.op.arity()] {
                assert!(ready(a) <= t.issue[i], "node {i} reads {a} before it lands");
            }
            let land = t.land_of(Operand::Node(i as u32));
            assert_eq!(land, Some(t.issue[i] + m.latency(n.op)));
        }
        for (r, res) in st.results.iter().enumerate() {
            assert!(res.iter().flatten().all(|&o| ready(o) <= t.output[r]));
        }
    }

    #[test]
    fn a_list_schedule_keeps_the_dependences() {
        let (st, m) = (blend(), Machine::default());
        let b = bounds::compute(&st, &m);
        let t = place(&st, &m, None, &b, Options::PLAIN).unwrap();
        check_order(&st, &m, &t);
        assert!(t.length >= b.length);
        // Preloads have a bank and no landing; every value read has a bank.
        for o in preload_values(&st) {
            assert!(t.bank_of(o).is_some() && t.land_of(o).is_none());
        }
    }

    #[test]
    fn a_modulo_schedule_fits_its_table() {
        let (st, m) = (blend(), Machine::default());
        let b = bounds::compute(&st, &m);
        let ii = b.ii;
        let t = place(&st, &m, Some(ii), &b, Options::PLAIN).unwrap();
        check_order(&st, &m, &t);
        let mut slots = vec![0; ii as usize];
        t.issue.iter().for_each(|&c| slots[(c % ii) as usize] += 1);
        assert!(slots.iter().all(|&s| s <= m.issue_slots));
        let mut bus = vec![0; ii as usize];
        t.arrival.iter().for_each(|&c| bus[(c % ii) as usize] += 1);
        assert!(bus.iter().all(|&s| s <= m.input_bus));
        for (v, land) in t.land.iter() {
            if let (Some(land), Some(last)) = (*land, t.last_read[v]) {
                assert!(last + 1 - land <= ii, "{v} lives longer than II");
            }
        }
    }

    #[test]
    fn too_small_an_ii_fails_on_the_bus() {
        let (st, m) = (blend(), Machine::default());
        let b = bounds::compute(&st, &m);
        // Two inputs take 2 x 4 bus rows (one per PE each): 4 rows are too few.
        let f = place(&st, &m, Some(m.processing_elements), &b, Options::PLAIN).unwrap_err();
        assert_eq!(f.resource, Resource::InputBus, "{}", f.reason);
    }

    /// A pinned item holds its slot and read ports in its row until it is placed, and a
    /// placement with every item pinned where the plain one put it is as valid.
    #[test]
    fn pins_hold_room_until_their_item_is_placed() {
        let (st, m) = (blend(), Machine::default());
        let b = bounds::compute(&st, &m);
        let ii = b.ii;
        let plain = place(&st, &m, Some(ii), &b, Options::PLAIN).unwrap();
        let mut pins: Vec<Pin> = (0..st.nodes.len())
            .map(|i| Pin::Node {
                node: i as u32,
                cycle: plain.issue[i],
            })
            .collect();
        pins.extend((0..st.results.len()).map(|r| Pin::Output {
            result: r as u32,
            cycle: plain.output[r],
        }));
        let facts = StageFacts::new(&st);
        let o = Options {
            pins: &pins,
            ..Options::PLAIN
        };
        let mut p = Placer::new(&st, &m, Some(ii), o, &facts);
        p.hold_pins();
        let row = (plain.issue[0] % ii) as usize;
        let same_row = plain
            .issue
            .iter()
            .filter(|&&c| (c % ii) as usize == row)
            .count();
        assert_eq!(
            p.table.slots[row] as usize,
            same_row.min(m.issue_slots as usize)
        );
        assert!(p.reserved_reads[row] >= facts.list_ids[0].len() as u32);
        p.release_pin(Item::Node(0));
        assert!(p.pin_rows[0].is_none());
        // A whole placement releases every pin.
        let mut p = Placer::new(&st, &m, Some(ii), o, &facts);
        p.run(&b).unwrap();
        assert!(p.pin_rows.iter().all(Option::is_none));
        assert!(p.reserved_reads.iter().all(|&r| r == 0));
        check_order(&st, &m, &p.timing);
        let mut slots = vec![0; ii as usize];
        p.timing
            .issue
            .iter()
            .for_each(|&c| slots[(c % ii) as usize] += 1);
        assert!(slots.iter().all(|&s| s <= m.issue_slots));
    }

    #[test]
    fn preload_values_are_in_first_use_order() {
        let st = blend();
        let p = preload_values(&st);
        assert_eq!(p[0], Operand::Const(0));
        assert_eq!(p.len(), 5);
    }
}
