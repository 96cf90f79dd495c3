//! The branch and bound at one II: a depth-first search over the items in decision
//! order, each given a start cycle (earliest first) and a bank for every value it writes
//! (and a bank for every preload it reads: an existing copy of the constant or a new
//! one), booked in modulo reservation tables; a leaf is checked for registers by an
//! exact colouring of each bank's lifetime arcs. Each leaf found tightens the length
//! limit to one less than its length, so the search ends with the shortest schedule at
//! that II (or runs out of time).
//!
//! Pruning: earliest starts propagated through the unplaced items against the length
//! limit (each item's tail) and against the lifetimes of the values already placed (a
//! value is read no later than II - 1 cycles after it lands); a bank is refused for a
//! value when a reader's operands already placed there would need more read ports than
//! the bank has; banks nothing has used yet are interchangeable, so only the first is
//! tried.

use std::time::Instant;

use super::problem::{Kind, Problem};
use crate::machine::Machine;

/// A complete assignment found by the search.
#[derive(Clone, Debug)]
pub(crate) struct Solution {
    pub ii: u32,
    pub length: u32,
    /// Start cycle of each item.
    pub start: Vec<u32>,
    /// Bank and register index of each value.
    pub reg: Vec<(u8, u8)>,
    /// (bank, index) of each preload's copies.
    pub pre_regs: Vec<Vec<(u8, u8)>>,
    /// For each item, the bank of each preload it reads (parallel to `Item::pres`).
    pub pre_bank: Vec<Vec<u8>>,
}

#[derive(Clone, Copy, Debug)]
enum Undo {
    Slot(usize),
    WPort(usize),
    RPort(usize, u32),
    InBus(usize),
    OutBus(usize),
    Press(usize),
    Last(u32, u32),
    Start(usize),
    Touch(usize),
    PreInst(u32, usize),
}

/// How a search at one II ended.
pub(crate) struct Outcome {
    pub best: Option<Solution>,
    /// The whole tree was searched (within the length limit it started with).
    pub exhausted: bool,
    pub nodes: u64,
}

pub(crate) struct Solver<'a> {
    p: &'a Problem,
    ii: u32,
    slots: u32,
    banks: usize,
    rp: usize,
    wp: u32,
    per_bank: u32,
    pes: u32,
    in_w: u32,
    out_w: u32,
    start: Vec<u32>,
    vbank: Vec<u8>,
    vland: Vec<u32>,
    vlast: Vec<u32>,
    pre_mask: Vec<u64>,
    pre_bank: Vec<Vec<u8>>,
    slot_use: Vec<u32>,
    wport: Vec<u32>,
    rport: Vec<Vec<(u32, u32)>>,
    inbus: Vec<u32>,
    outbus: Vec<u32>,
    press: Vec<u32>,
    pre_count: Vec<u32>,
    touch: Vec<u32>,
    trail: Vec<Undo>,
    scratch: Vec<u32>,
    /// The longest length still wanted (one less than the best found).
    limit: u32,
    /// Stop at the first leaf below this length: it cannot be beaten.
    floor: u32,
    best: Option<Solution>,
    deadline: Instant,
    /// Moved to when the first leaf is found (the search for a first schedule may have
    /// a shorter budget than the search for the shortest).
    later_deadline: Instant,
    stopped: bool,
    /// A leaf met `floor`: the search is complete although it stopped early.
    done: bool,
    /// A colouring gave up (its own node limit): the tree is then not fully searched.
    incomplete: bool,
    nodes: u64,
}

/// Colourings give up past this many steps (and the search is then not a proof).
const COLOUR_STEPS: u64 = 200_000;

impl<'a> Solver<'a> {
    pub fn new(p: &'a Problem, m: &Machine, ii: u32, limit: u32, floor: u32) -> Solver<'a> {
        let banks = m.register_banks as usize;
        let iiu = ii as usize;
        Solver {
            p,
            ii,
            slots: m.issue_slots,
            banks,
            rp: m.read_ports as usize,
            wp: m.write_ports,
            per_bank: m.registers_per_bank,
            pes: m.processing_elements,
            in_w: m.input_bus,
            out_w: m.output_bus,
            start: vec![u32::MAX; p.items.len()],
            vbank: vec![0; p.values],
            vland: vec![0; p.values],
            vlast: vec![0; p.values],
            pre_mask: vec![0; p.preloads.len()],
            pre_bank: p.items.iter().map(|it| vec![0; it.pres.len()]).collect(),
            slot_use: vec![0; iiu],
            wport: vec![0; banks * iiu],
            rport: vec![Vec::new(); banks * iiu],
            inbus: vec![0; iiu],
            outbus: vec![0; iiu],
            press: vec![0; banks * iiu],
            pre_count: vec![0; banks],
            touch: vec![0; banks],
            trail: Vec::new(),
            scratch: vec![0; p.items.len()],
            limit,
            floor,
            best: None,
            deadline: Instant::now(),
            later_deadline: Instant::now(),
            stopped: false,
            done: false,
            incomplete: false,
            nodes: 0,
        }
    }

    /// Search until the tree is exhausted or `deadline` (`first_deadline` while no leaf
    /// has been found).
    pub fn run(mut self, first_deadline: Instant, deadline: Instant) -> Outcome {
        self.deadline = first_deadline.min(deadline);
        self.later_deadline = deadline;
        if self.bound_ok(0) {
            self.dfs(0);
        }
        Outcome {
            exhausted: self.done || (!self.stopped && !self.incomplete),
            best: self.best,
            nodes: self.nodes,
        }
    }

    fn c(&self, t: u32) -> usize {
        (t % self.ii) as usize
    }

    fn undo_to(&mut self, mark: usize) {
        while self.trail.len() > mark {
            match self.trail.pop() {
                Some(Undo::Slot(c)) => self.slot_use[c] -= 1,
                Some(Undo::WPort(i)) => self.wport[i] -= 1,
                Some(Undo::RPort(i, key)) => {
                    let list = &mut self.rport[i];
                    if let Some(pos) = list.iter().position(|e| e.0 == key) {
                        list[pos].1 -= 1;
                        if list[pos].1 == 0 {
                            list.swap_remove(pos);
                        }
                    }
                }
                Some(Undo::InBus(c)) => self.inbus[c] -= 1,
                Some(Undo::OutBus(c)) => self.outbus[c] -= 1,
                Some(Undo::Press(i)) => self.press[i] -= 1,
                Some(Undo::Last(v, old)) => self.vlast[v as usize] = old,
                Some(Undo::Start(k)) => self.start[k] = u32::MAX,
                Some(Undo::Touch(b)) => self.touch[b] -= 1,
                Some(Undo::PreInst(p, b)) => {
                    self.pre_mask[p as usize] &= !(1u64 << b);
                    self.pre_count[b] -= 1;
                }
                None => break,
            }
        }
    }

    fn tick(&mut self) -> bool {
        self.nodes += 1;
        if self.nodes.is_multiple_of(1024) && Instant::now() >= self.deadline {
            self.stopped = true;
        }
        self.stopped
    }

    /// Read register `key` of bank `b` in cycle `t`.
    fn read(&mut self, b: usize, t: u32, key: u32) -> bool {
        let i = b * self.ii as usize + self.c(t);
        let list = &mut self.rport[i];
        if let Some(e) = list.iter_mut().find(|e| e.0 == key) {
            e.1 += 1;
        } else if list.len() < self.rp {
            list.push((key, 1));
        } else {
            return false;
        }
        self.trail.push(Undo::RPort(i, key));
        true
    }

    fn cap(&self, b: usize) -> u32 {
        self.per_bank.saturating_sub(self.pre_count[b])
    }

    /// Value `v` is read at `t`: its lifetime reaches `t`.
    fn extend(&mut self, v: u32, t: u32) -> bool {
        let vi = v as usize;
        let (land, last) = (self.vland[vi], self.vlast[vi]);
        if t <= last {
            return true;
        }
        if t - land + 1 > self.ii {
            return false;
        }
        let b = self.vbank[vi] as usize;
        let cap = self.cap(b);
        self.trail.push(Undo::Last(v, last));
        self.vlast[vi] = t;
        for x in last + 1..=t {
            let i = b * self.ii as usize + self.c(x);
            self.press[i] += 1;
            self.trail.push(Undo::Press(i));
            if self.press[i] > cap {
                return false;
            }
        }
        true
    }

    /// Value `v` lands in bank `b` at `land`.
    fn put(&mut self, v: u32, b: usize, land: u32) -> bool {
        let vi = v as usize;
        self.vbank[vi] = b as u8;
        self.vland[vi] = land;
        self.vlast[vi] = land;
        let i = b * self.ii as usize + self.c(land);
        self.wport[i] += 1;
        self.trail.push(Undo::WPort(i));
        self.press[i] += 1;
        self.trail.push(Undo::Press(i));
        self.touch[b] += 1;
        self.trail.push(Undo::Touch(b));
        self.wport[i] <= self.wp && self.press[i] <= self.cap(b)
    }

    /// A new copy of preload `p` in bank `b`.
    fn new_instance(&mut self, p: u32, b: usize) -> bool {
        let iiu = self.ii as usize;
        let peak = self.press[b * iiu..(b + 1) * iiu]
            .iter()
            .copied()
            .max()
            .unwrap_or(0);
        if peak + self.pre_count[b] + 1 > self.per_bank {
            return false;
        }
        self.pre_mask[p as usize] |= 1u64 << b;
        self.pre_count[b] += 1;
        self.trail.push(Undo::PreInst(p, b));
        self.touch[b] += 1;
        self.trail.push(Undo::Touch(b));
        true
    }

    fn bus(&mut self, out: bool, t: u32) -> bool {
        let mut ok = true;
        for k in 0..self.pes {
            let c = self.c(t + k);
            if out {
                self.outbus[c] += 1;
                self.trail.push(Undo::OutBus(c));
                ok &= self.outbus[c] <= self.out_w;
            } else {
                self.inbus[c] += 1;
                self.trail.push(Undo::InBus(c));
                ok &= self.inbus[c] <= self.in_w;
            }
            if !ok {
                return false;
            }
        }
        true
    }

    /// Earliest starts of the unplaced items `order[from..]` given the placed ones, and
    /// whether each still fits the length limit and the lifetimes of placed values.
    fn bound_ok(&mut self, from: usize) -> bool {
        let p = self.p;
        for &k in &p.order[from..] {
            let it = &p.items[k];
            let mut est = it.est;
            for &(q, d) in &it.preds {
                let s = if self.start[q] != u32::MAX {
                    self.start[q]
                } else {
                    self.scratch[q]
                };
                est = est.max(s + d);
            }
            if est + it.tail > self.limit + 1 {
                return false;
            }
            for &v in &it.reads {
                let q = p.producer[v as usize];
                if self.start[q] != u32::MAX && est > self.vland[v as usize] + self.ii - 1 {
                    return false;
                }
            }
            self.scratch[k] = est;
        }
        true
    }

    fn dfs(&mut self, pos: usize) {
        if self.tick() {
            return;
        }
        let p = self.p;
        if pos == p.order.len() {
            self.leaf();
            return;
        }
        let k = p.order[pos];
        let it = &p.items[k];
        let mut est = it.est;
        for &(q, d) in &it.preds {
            est = est.max(self.start[q] + d);
        }
        let mut lst = (self.limit + 1).saturating_sub(it.tail);
        for &v in &it.reads {
            lst = lst.min(self.vland[v as usize] + self.ii - 1);
        }
        let mut t = est;
        while t <= lst {
            if self.tick() {
                return;
            }
            let mark = self.trail.len();
            if self.book(k, t) {
                self.pres(pos, k, t, 0);
            }
            self.undo_to(mark);
            if self.stopped {
                return;
            }
            // The limit may have dropped when a leaf was found.
            lst = lst.min((self.limit + 1).saturating_sub(it.tail));
            t += 1;
        }
    }

    /// Book item `k` at `t`: its slot or bus cycles and its reads of values.
    fn book(&mut self, k: usize, t: u32) -> bool {
        let p = self.p;
        let it = &p.items[k];
        self.start[k] = t;
        self.trail.push(Undo::Start(k));
        match it.kind {
            Kind::Input { .. } => {
                if !self.bus(false, t) {
                    return false;
                }
            }
            Kind::Node { .. } => {
                let c = self.c(t);
                self.slot_use[c] += 1;
                self.trail.push(Undo::Slot(c));
                if self.slot_use[c] > self.slots {
                    return false;
                }
            }
            Kind::Output { .. } => {
                if !self.bus(true, t) {
                    return false;
                }
            }
        }
        for &v in &it.reads {
            let b = self.vbank[v as usize] as usize;
            if !self.read(b, t, v) || !self.extend(v, t) {
                return false;
            }
        }
        true
    }

    /// Banks for the preloads item `k` reads, from the `j`-th on.
    fn pres(&mut self, pos: usize, k: usize, t: u32, j: usize) {
        let p = self.p;
        let it = &p.items[k];
        if j == it.pres.len() {
            self.banks_for(pos, k, t, 0);
            return;
        }
        let pre = it.pres[j];
        let key = p.values as u32 + pre;
        let mask = self.pre_mask[pre as usize];
        // Existing copies first, then a new copy (one untouched bank stands for all).
        for b in 0..self.banks {
            if mask & (1u64 << b) == 0 {
                continue;
            }
            let mark = self.trail.len();
            if self.read(b, t, key) {
                self.pre_bank[k][j] = b as u8;
                self.pres(pos, k, t, j + 1);
            }
            self.undo_to(mark);
            if self.stopped {
                return;
            }
        }
        let mut fresh_tried = false;
        for b in self.bank_order() {
            if mask & (1u64 << b) != 0 {
                continue;
            }
            if self.touch[b] == 0 {
                if fresh_tried {
                    continue;
                }
                fresh_tried = true;
            }
            let mark = self.trail.len();
            if self.new_instance(pre, b) && self.read(b, t, key) {
                self.pre_bank[k][j] = b as u8;
                self.pres(pos, k, t, j + 1);
            }
            self.undo_to(mark);
            if self.stopped {
                return;
            }
        }
    }

    /// Banks in the order tried: the least used first.
    fn bank_order(&self) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.banks).collect();
        order.sort_by_key(|&b| (self.touch[b], b));
        order
    }

    /// Would value `v` in bank `b` leave a reader with more operands in one bank than
    /// the bank's read ports (all its operands are read in one cycle)?
    fn clash(&self, v: u32, b: usize) -> bool {
        let p = self.p;
        for &r in &p.readers[v as usize] {
            let mut n = 1;
            for &w in &p.items[r].reads {
                if w != v
                    && self.start[p.producer[w as usize]] != u32::MAX
                    && self.vbank[w as usize] as usize == b
                {
                    n += 1;
                }
            }
            if n > self.rp {
                return true;
            }
        }
        false
    }

    /// Banks for the values item `k` writes, from the `j`-th on; then the next item.
    fn banks_for(&mut self, pos: usize, k: usize, t: u32, j: usize) {
        let p = self.p;
        let it = &p.items[k];
        if j == it.writes.len() {
            if self.bound_ok(pos + 1) {
                self.dfs(pos + 1);
            }
            return;
        }
        let v = it.writes[j];
        let land = t + it.delay;
        let mut fresh_tried = false;
        for b in self.bank_order() {
            if self.touch[b] == 0 {
                if fresh_tried {
                    continue;
                }
                fresh_tried = true;
            }
            if self.clash(v, b) {
                continue;
            }
            let mark = self.trail.len();
            if self.put(v, b, land) {
                self.banks_for(pos, k, t, j + 1);
            }
            self.undo_to(mark);
            if self.stopped {
                return;
            }
        }
    }

    fn leaf(&mut self) {
        let p = self.p;
        let length = p
            .items
            .iter()
            .enumerate()
            .map(|(k, it)| {
                self.start[k]
                    + match it.kind {
                        Kind::Input { .. } => 2,
                        Kind::Node { lat, .. } => lat + 1,
                        Kind::Output { .. } => 1,
                    }
            })
            .max()
            .unwrap_or(0);
        if length > self.limit {
            return;
        }
        let Some((reg, pre_regs)) = self.colour() else {
            return;
        };
        self.best = Some(Solution {
            ii: self.ii,
            length,
            start: self.start.clone(),
            reg,
            pre_regs,
            pre_bank: self.pre_bank.clone(),
        });
        self.limit = length - 1;
        self.deadline = self.later_deadline;
        if length <= self.floor {
            // Nothing shorter exists: the search is over, and complete.
            self.stopped = true;
            self.done = true;
        }
    }

    /// A register for every value and preload copy: preload copies take the first
    /// indices of their bank; the values' lifetime arcs on the II circle are coloured
    /// exactly, bank by bank, by backtracking.
    #[allow(clippy::type_complexity)]
    fn colour(&mut self) -> Option<(Vec<(u8, u8)>, Vec<Vec<(u8, u8)>>)> {
        let p = self.p;
        let mut pre_regs = vec![Vec::new(); p.preloads.len()];
        let mut next = vec![0u32; self.banks];
        for (pi, &mask) in self.pre_mask.iter().enumerate() {
            for (b, n) in next.iter_mut().enumerate() {
                if mask & (1u64 << b) != 0 {
                    pre_regs[pi].push((b as u8, *n as u8));
                    *n += 1;
                }
            }
        }
        let mut reg = vec![(0u8, 0u8); p.values];
        let ii = self.ii;
        for (b, &first) in next.iter().enumerate() {
            let mut vals: Vec<u32> = (0..p.values as u32)
                .filter(|&v| self.vbank[v as usize] as usize == b)
                .collect();
            vals.sort_by_key(|&v| (self.vland[v as usize] % ii, v));
            let arcs: Vec<(u32, u32)> = vals
                .iter()
                .map(|&v| {
                    let vi = v as usize;
                    (self.vland[vi] % ii, self.vlast[vi] - self.vland[vi] + 1)
                })
                .collect();
            let k = self.per_bank.saturating_sub(first) as usize;
            let mut steps = 0u64;
            let Some(colours) = colour_arcs(&arcs, ii, k, &mut steps) else {
                if steps >= COLOUR_STEPS {
                    self.incomplete = true;
                }
                return None;
            };
            for (&v, c) in vals.iter().zip(colours) {
                reg[v as usize] = (b as u8, (first + c as u32) as u8);
            }
        }
        Some((reg, pre_regs))
    }
}

/// Colour arcs `(start, length)` of a circle of `ii` cycles with at most `k` colours
/// so that arcs of one colour do not overlap; `None` when impossible (or when `steps`
/// passes [`COLOUR_STEPS`]).
pub(crate) fn colour_arcs(
    arcs: &[(u32, u32)],
    ii: u32,
    k: usize,
    steps: &mut u64,
) -> Option<Vec<usize>> {
    let iiu = ii as usize;
    let mut used: Vec<Vec<bool>> = Vec::new();
    let mut out = vec![0usize; arcs.len()];
    fn fits(row: &[bool], (s, l): (u32, u32), ii: usize) -> bool {
        (0..l as usize).all(|i| !row[(s as usize + i) % ii])
    }
    fn set(row: &mut [bool], (s, l): (u32, u32), ii: usize, on: bool) {
        for i in 0..l as usize {
            row[(s as usize + i) % ii] = on;
        }
    }
    fn go(
        i: usize,
        arcs: &[(u32, u32)],
        ii: usize,
        k: usize,
        used: &mut Vec<Vec<bool>>,
        out: &mut [usize],
        steps: &mut u64,
    ) -> bool {
        if i == arcs.len() {
            return true;
        }
        *steps += 1;
        if *steps >= COLOUR_STEPS {
            return false;
        }
        for c in 0..used.len() {
            if fits(&used[c], arcs[i], ii) {
                set(&mut used[c], arcs[i], ii, true);
                out[i] = c;
                if go(i + 1, arcs, ii, k, used, out, steps) {
                    return true;
                }
                set(&mut used[c], arcs[i], ii, false);
            }
        }
        if used.len() < k {
            let mut row = vec![false; ii];
            set(&mut row, arcs[i], ii, true);
            used.push(row);
            out[i] = used.len() - 1;
            if go(i + 1, arcs, ii, k, used, out, steps) {
                return true;
            }
            used.pop();
        }
        false
    }
    if go(0, arcs, iiu, k, &mut used, &mut out, steps) {
        Some(out)
    } else {
        None
    }
}
