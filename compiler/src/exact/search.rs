//! The branch and bound at one II: a depth-first search over the items in decision
//! order, each given a start cycle and a bank for every value it writes (and a bank for
//! every preload it reads: an existing copy of the constant or a new one), booked in
//! modulo reservation tables; a leaf is checked for registers by an exact colouring of
//! each bank's lifetime arcs. Each leaf found tightens the length limit to one less than
//! its length, so the search ends with the shortest schedule at that II (or runs out of
//! time).
//!
//! Times are relative: the first item decided starts at 0 and the others may start
//! before it (the schedule is moved to start at 0 when a leaf is found). In a copy-free
//! schedule every value is read within II - 1 cycles of landing, so along each data
//! edge the reader starts `delay ..= delay + II - 1` after the producer: propagating
//! these difference constraints (with the length limit between every item's head and
//! tail) gives each unplaced item a window at most a few IIs wide, and the search is
//! finite without a horizon. A connected part of the stage not yet touched is anchored
//! in `0 .. II - 1` (moving a part by whole IIs keeps a schedule valid).
//!
//! Pruning: the windows (an empty one ends the branch); the rows of the reservation
//! tables (`rows_fit`: every unplaced item needs a start of its window whose cells are
//! free, and the items confined to an interval need no more cells than its rows have
//! free, for slots, buses and the banks' ports summed) and the registers summed over
//! banks and rows (`registers_fit`), both checked once per start, not once per choice
//! of banks; a bank is refused for a value when a reader's operands already placed
//! there would need more read ports than the bank has; banks nothing has used yet are
//! interchangeable, so only the first is tried. Values order: a start from the item's
//! estimate upwards, then below it downwards.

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
    /// Bank and register index of each value (then of each copy, by key; see
    /// `copies`).
    pub reg: Vec<(u8, u8)>,
    /// Each copy: (key of the register it reads, its issue cycle, its own key).
    pub copies: Vec<(u32, u32, u32)>,
    /// For each item, the key of the register each of its reads uses (parallel to
    /// `Item::reads`): the value's own, or a copy's.
    pub sel: Vec<Vec<u32>>,
    /// (bank, index) of each preload's copies.
    pub pre_regs: Vec<Vec<(u8, u8)>>,
    /// For each item, the bank of each preload it reads (parallel to `Item::pres`).
    pub pre_bank: Vec<Vec<u8>>,
    /// Peak live registers on the II circle (preload copies included), and the
    /// registers named.
    pub max_live: u32,
    pub named: u32,
}

#[derive(Clone, Copy, Debug)]
enum Undo {
    Slot(usize),
    WPort(usize),
    RPort(usize, u32),
    InBus(usize),
    OutBus(usize),
    Press(usize),
    Last(u32, i64),
    Start(usize),
    Touch(usize),
    PreInst(u32, usize),
    Copy,
    Latest(u32, u32),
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
    /// Start of each item ([`NONE`] while unplaced); times are relative: the first
    /// item decided starts at 0, others may start before it.
    start: Vec<i64>,
    vbank: Vec<u8>,
    vland: Vec<i64>,
    vlast: Vec<i64>,
    pre_mask: Vec<u64>,
    pre_bank: Vec<Vec<u8>>,
    /// Keys from here on are copies (`values + preloads`), `copy_src[i]` the value and
    /// the key of what copy `i` reads, `copy_at[i]` its issue cycle.
    copy_base: u32,
    copy_src: Vec<(u32, u32)>,
    copy_at: Vec<i64>,
    /// The key of each value's last copy (its own key when it has none).
    latest: Vec<u32>,
    sel: Vec<Vec<u32>>,
    mov_lat: u32,
    slot_use: Vec<u32>,
    wport: Vec<u32>,
    rport: Vec<Vec<(u32, u32)>>,
    inbus: Vec<u32>,
    outbus: Vec<u32>,
    press: Vec<u32>,
    pre_count: Vec<u32>,
    touch: Vec<u32>,
    trail: Vec<Undo>,
    /// The window of each item's start, from [`Solver::propagate`].
    lo: Vec<i64>,
    hi: Vec<i64>,
    /// The longest length still wanted (one less than the best found).
    limit: i64,
    /// Stop at the first leaf of this length or less: it cannot be beaten.
    floor: i64,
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
    /// Scratch for [`Solver::rows_fit`]: (first row, last row, cells) per unplaced item.
    jobs: Vec<(i64, i64, u64)>,
    /// The windows after each level's start was decided ([`Solver::dfs`]).
    saved: Vec<(Vec<i64>, Vec<i64>)>,
}

/// An unplaced item's start not yet bounded.
const NONE: i64 = i64::MIN;
/// Beyond every window.
const INF: i64 = 1 << 40;
/// Copies per schedule, at most.
const MAX_COPIES: usize = 64;
/// Propagation passes per search node, at most.
const MAX_PASSES: usize = 64;

/// Colourings give up past this many steps (and the search is then not a proof).
const COLOUR_STEPS: u64 = 200_000;

impl<'a> Solver<'a> {
    pub fn new(p: &'a Problem, m: &Machine, ii: u32, limit: u32, floor: u32) -> Solver<'a> {
        let (limit, floor) = (i64::from(limit), i64::from(floor));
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
            start: vec![NONE; p.items.len()],
            vbank: vec![0; p.values + p.preloads.len() + MAX_COPIES],
            vland: vec![0; p.values + p.preloads.len() + MAX_COPIES],
            vlast: vec![0; p.values + p.preloads.len() + MAX_COPIES],
            copy_base: (p.values + p.preloads.len()) as u32,
            copy_src: Vec::new(),
            copy_at: Vec::new(),
            latest: (0..p.values as u32).collect(),
            sel: p.items.iter().map(|it| it.reads.clone()).collect(),
            mov_lat: m.latency(texshade_vm::ScalarOp::Mov),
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
            lo: vec![0; p.items.len()],
            hi: vec![0; p.items.len()],
            limit,
            floor,
            best: None,
            deadline: Instant::now(),
            later_deadline: Instant::now(),
            stopped: false,
            done: false,
            incomplete: false,
            nodes: 0,
            jobs: Vec::new(),
            saved: vec![(vec![0; p.items.len()], vec![0; p.items.len()]); p.order.len()],
        }
    }

    /// Search until the tree is exhausted or `deadline` (`first_deadline` while no leaf
    /// has been found).
    pub fn run(mut self, first_deadline: Instant, deadline: Instant) -> Outcome {
        self.deadline = first_deadline.min(deadline);
        self.later_deadline = deadline;
        if self.propagate() && self.rows_fit() && self.registers_fit() {
            self.dfs(0);
        }
        Outcome {
            exhausted: self.done || (!self.stopped && !self.incomplete),
            best: self.best,
            nodes: self.nodes,
        }
    }

    /// Whether the root of the tree survives the tests every node passes (the windows,
    /// the rows, the registers): when it does not, no schedule within the limit exists.
    pub fn root_ok(mut self) -> bool {
        self.propagate() && self.rows_fit() && self.registers_fit()
    }

    fn c(&self, t: i64) -> usize {
        t.rem_euclid(i64::from(self.ii)) as usize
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
                Some(Undo::Start(k)) => self.start[k] = NONE,
                Some(Undo::Touch(b)) => self.touch[b] -= 1,
                Some(Undo::Copy) => {
                    self.copy_src.pop();
                    self.copy_at.pop();
                }
                Some(Undo::Latest(v, old)) => self.latest[v as usize] = old,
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
    fn read(&mut self, b: usize, t: i64, key: u32) -> bool {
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
    fn extend(&mut self, v: u32, t: i64) -> bool {
        let vi = v as usize;
        let (land, last) = (self.vland[vi], self.vlast[vi]);
        if t <= last {
            return true;
        }
        if t - land + 1 > i64::from(self.ii) {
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
    fn put(&mut self, v: u32, b: usize, land: i64) -> bool {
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

    fn bus(&mut self, out: bool, t: i64) -> bool {
        let mut ok = true;
        for k in 0..self.pes {
            let c = self.c(t + i64::from(k));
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

    /// The windows of the unplaced items' starts given the placed ones, by propagating
    /// difference constraints to a fixed point (or a pass limit; every pass is sound):
    /// along each data edge the reader starts `delay .. delay + II - 1` after the
    /// producer (the value is read within II - 1 cycles of landing); every item starts
    /// at least its head (`est`) after the first item of the fragment and ends (`tail`)
    /// at most the length limit after it. The first item decided starts at 0 (a
    /// schedule moved by whole cycles stays valid) and the first of every other
    /// connected part in `0 .. II - 1` (a part moved by whole IIs stays valid). `false`
    /// when some window is empty.
    fn propagate(&mut self) -> bool {
        let p = self.p;
        let n = p.items.len();
        let ii = i64::from(self.ii);
        let Some(&first) = p.order.first() else {
            return true;
        };
        let part0 = p.component[first];
        for k in 0..n {
            (self.lo[k], self.hi[k]) = if self.start[k] != NONE {
                (self.start[k], self.start[k])
            } else if p.first_of_part[k] {
                if p.component[k] == part0 {
                    (0, 0)
                } else {
                    (0, ii - 1)
                }
            } else {
                (-INF, INF)
            };
        }
        let finite = |x: i64| x > -INF / 2 && x < INF / 2;
        for _pass in 0..MAX_PASSES {
            let mut changed = false;
            let (mut a, mut b) = (INF, -INF);
            for (k, it) in p.items.iter().enumerate() {
                if finite(self.hi[k]) {
                    a = a.min(self.hi[k] - i64::from(it.est));
                }
                if finite(self.lo[k]) {
                    b = b.max(self.lo[k] + i64::from(it.tail));
                }
            }
            for (k, it) in p.items.iter().enumerate() {
                if finite(a) {
                    let h = a + self.limit - i64::from(it.tail);
                    if h < self.hi[k] {
                        self.hi[k] = h;
                        changed = true;
                    }
                }
                if finite(b) {
                    let l = b - self.limit + i64::from(it.est);
                    if l > self.lo[k] {
                        self.lo[k] = l;
                        changed = true;
                    }
                }
            }
            let mut edge = |lo: &mut [i64], hi: &mut [i64], r: usize, q: usize, d: i64, w: i64| {
                if finite(lo[q]) && lo[q] + d > lo[r] {
                    lo[r] = lo[q] + d;
                    changed = true;
                }
                if w < INF && finite(hi[q]) && hi[q] + d + w < hi[r] {
                    hi[r] = hi[q] + d + w;
                    changed = true;
                }
                if w < INF && finite(lo[r]) && lo[r] - d - w > lo[q] {
                    lo[q] = lo[r] - d - w;
                    changed = true;
                }
                if finite(hi[r]) && hi[r] - d < hi[q] {
                    hi[q] = hi[r] - d;
                    changed = true;
                }
            };
            // A value that may be copied is read any time after it lands.
            let span = |v: u32| if p.copyable[v as usize] { INF } else { ii - 1 };
            for r in 0..n {
                let it = &p.items[r];
                for (&(q, d), &v) in it.preds.iter().zip(&it.reads) {
                    edge(&mut self.lo, &mut self.hi, r, q, i64::from(d), span(v));
                }
            }
            for r in (0..n).rev() {
                let it = &p.items[r];
                for (&(q, d), &v) in it.preds.iter().zip(&it.reads) {
                    edge(&mut self.lo, &mut self.hi, r, q, i64::from(d), span(v));
                }
            }
            if (0..n).any(|k| self.lo[k] > self.hi[k]) {
                return false;
            }
            if !changed {
                break;
            }
        }
        true
    }

    /// Whether the unplaced items can still find room in the modulo reservation tables
    /// (an energetic, Hall-type test; `false` ends the branch). For each resource that
    /// is a count per row of the II circle (issue slots; the input and output buses;
    /// write ports and read ports summed over the banks), an unplaced item whose start
    /// lies in its window `lo ..= hi` uses cells of the rows of `lo + offset ..= hi +
    /// offset + duration - 1`: one slot at its start; `PEs` bus cycles from its start;
    /// one write port per value it writes, `delay` after its start; one read event at
    /// its start per value it alone reads (no other item shares the event, and distinct
    /// values read in one cycle are distinct registers). The items whose intervals lie in
    /// `a ..= b` need at least the sum of their cells, and those rows (all II rows when
    /// `b - a + 1 >= II`, each row once) have only the free cells the placed items left:
    /// if any interval is short, no completion of this branch exists. Every completion
    /// puts each item in its window (the windows are necessary, [`Solver::propagate`]),
    /// so the test removes no schedule.
    fn rows_fit(&mut self) -> bool {
        let p = self.p;
        let ii = self.ii as usize;
        let iil = i64::from(self.ii);
        let finite = |x: i64| x > -INF / 2 && x < INF / 2;
        let pes = i64::from(self.pes);
        // Free cells per resource and row.
        let frees: Vec<Vec<u32>> = (0..5)
            .map(|res| {
                (0..ii)
                    .map(|c| match res {
                        0 => self.slots.saturating_sub(self.slot_use[c]),
                        1 => self.in_w.saturating_sub(self.inbus[c]),
                        2 => self.out_w.saturating_sub(self.outbus[c]),
                        3 => (0..self.banks)
                            .map(|b| self.wp.saturating_sub(self.wport[b * ii + c]))
                            .sum(),
                        _ => (0..self.banks)
                            .map(|b| self.rp.saturating_sub(self.rport[b * ii + c].len()) as u32)
                            .sum(),
                    })
                    .collect()
            })
            .collect();
        // Each unplaced item needs one start of its window where every cell it takes is
        // free; the window shrinks to the first and last such start.
        let row = |t: i64| t.rem_euclid(iil) as usize;
        for (k, it) in p.items.iter().enumerate() {
            if self.start[k] != NONE || !finite(self.lo[k]) || !finite(self.hi[k]) {
                continue;
            }
            let own = it
                .reads
                .iter()
                .filter(|&&v| !p.copyable[v as usize] && p.readers[v as usize].len() == 1)
                .count() as u32;
            let writes = it.writes.len() as u32;
            let delay = i64::from(it.delay);
            let fits = |t: i64| -> bool {
                let bus = |f: &Vec<u32>| (0..pes).all(|x| f[row(t + x)] > 0);
                match it.kind {
                    Kind::Node { .. } => {
                        frees[0][row(t)] > 0
                            && frees[3][row(t + delay)] >= writes
                            && frees[4][row(t)] >= own
                    }
                    Kind::Input { .. } => bus(&frees[1]) && frees[3][row(t + delay)] >= writes,
                    Kind::Output { .. } => bus(&frees[2]) && frees[4][row(t)] >= own,
                }
            };
            let (lo, hi) = (self.lo[k], self.hi[k]);
            let Some(first) = (lo..=hi.min(lo + 4 * iil)).find(|&t| fits(t)) else {
                if hi - lo < 4 * iil {
                    return false;
                }
                continue;
            };
            let last = (lo.max(hi - 4 * iil)..=hi)
                .rev()
                .find(|&t| fits(t))
                .unwrap_or(hi);
            self.lo[k] = first;
            self.hi[k] = last.max(first);
        }
        for (res, free) in frees.iter().enumerate() {
            let total: u64 = free.iter().map(|&f| u64::from(f)).sum();
            let jobs = &mut self.jobs;
            jobs.clear();
            for (k, it) in p.items.iter().enumerate() {
                if self.start[k] != NONE || !finite(self.lo[k]) || !finite(self.hi[k]) {
                    continue;
                }
                let (off, dur, cells) = match (&it.kind, res) {
                    (Kind::Node { .. }, 0) => (0, 1, 1),
                    (Kind::Input { .. }, 1) => (0, pes, 1),
                    (Kind::Output { .. }, 2) => (0, pes, 1),
                    (Kind::Node { .. } | Kind::Input { .. }, 3) => {
                        (i64::from(it.delay), 1, it.writes.len() as u64)
                    }
                    (Kind::Node { .. } | Kind::Output { .. }, 4) => {
                        let own = it
                            .reads
                            .iter()
                            .filter(|&&v| {
                                !p.copyable[v as usize] && p.readers[v as usize].len() == 1
                            })
                            .count();
                        (0, 1, own as u64)
                    }
                    _ => continue,
                };
                if cells == 0 {
                    continue;
                }
                jobs.push((
                    self.lo[k] + off,
                    self.hi[k] + off + dur - 1,
                    cells * dur as u64,
                ));
            }
            if jobs.is_empty() {
                continue;
            }
            let need: u64 = jobs.iter().map(|j| j.2).sum();
            if need > total {
                return false;
            }
            // Prefix sums of the free cells over two turns of the circle.
            let mut pre = vec![0u64; 2 * ii + 1];
            for x in 0..2 * ii {
                pre[x + 1] = pre[x] + u64::from(free[x % ii]);
            }
            let cap = |a: i64, b: i64| -> u64 {
                if b - a + 1 >= iil {
                    return total;
                }
                let s = a.rem_euclid(iil) as usize;
                let len = (b - a + 1) as usize;
                pre[s + len] - pre[s]
            };
            // By the interval's end; for each start `a` (an item's), the items starting
            // at `a` or later, in order of their ends.
            jobs.sort_unstable_by_key(|j| (j.1, j.0));
            let mut starts: Vec<i64> = jobs.iter().map(|j| j.0).collect();
            starts.sort_unstable();
            starts.dedup();
            for &a in &starts {
                let mut sum = 0u64;
                let mut i = 0;
                while i < jobs.len() {
                    let b = jobs[i].1;
                    while i < jobs.len() && jobs[i].1 == b {
                        if jobs[i].0 >= a {
                            sum += jobs[i].2;
                        }
                        i += 1;
                    }
                    if sum > 0 && b >= a && sum > cap(a, b) {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// Whether the registers can still hold what the unplaced items need, summed over
    /// the banks and the II rows (`false` ends the branch). A free cell is a register of
    /// a bank, less its preload copies, not held in a row by a placed value. What is
    /// still needed, at least: a value whose producer is unplaced holds a register from
    /// its landing (no later than its producer's window end plus the delay) through its
    /// last read (no earlier than the latest window start of its readers), and at least
    /// [`Problem::min_cells`] cycles;
    /// a placed value with unplaced readers is held on from its last read so far to
    /// their latest window start; a preload with no copy yet that an unplaced item reads
    /// needs a register of some bank in every row. Cells of one fragment's values never
    /// share a register in a row (they would be live at once), so the need must fit the
    /// free cells; the leaf's colouring decides the rest.
    fn registers_fit(&self) -> bool {
        let p = self.p;
        let ii = self.ii as usize;
        let mut free = 0u64;
        for b in 0..self.banks {
            let cap = u64::from(self.cap(b));
            for c in 0..ii {
                free += cap.saturating_sub(u64::from(self.press[b * ii + c]));
            }
        }
        let mut need = 0u64;
        for v in 0..p.values {
            if p.copyable[v] {
                continue;
            }
            let q = p.producer[v];
            let latest = p.readers[v]
                .iter()
                .filter(|&&r| self.start[r] == NONE)
                .map(|&r| self.lo[r])
                .max();
            if self.start[q] == NONE {
                let land = self.hi[q] + i64::from(p.items[q].delay);
                let span = latest.map_or(1, |l| l - land + 1).max(1);
                need += span.max(i64::from(p.min_cells[v])) as u64;
            } else if let Some(l) = latest {
                need += (l - self.vlast[v]).max(0) as u64;
            }
        }
        let mut pending = vec![false; p.preloads.len()];
        for (k, it) in p.items.iter().enumerate() {
            if self.start[k] == NONE {
                for &q in &it.pres {
                    pending[q as usize] = self.pre_mask[q as usize] == 0;
                }
            }
        }
        need += pending.iter().filter(|&&x| x).count() as u64 * ii as u64;
        need <= free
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
        let (lo, hi) = (self.lo[k], self.hi[k]);
        if lo <= -INF / 2 || hi >= INF / 2 {
            // Unbounded: cannot happen (every item is tied to a placed one or anchored).
            self.incomplete = true;
            return;
        }
        // From the estimate up, then below it downwards: an item the placed ones do not
        // hold back (an input, say) is tried where the fragment wants it first.
        let pref = i64::from(p.guess[k]).clamp(lo, hi);
        let ups = (pref..=hi).chain((lo..pref).rev());
        for t in ups {
            if self.tick() {
                return;
            }
            let mark = self.trail.len();
            // The windows and the rows depend on the starts alone: checked once per start,
            // not once per choice of banks (the windows are kept for the level below).
            if self.book(k, t) && self.propagate() && self.rows_fit() {
                self.saved[pos].0.copy_from_slice(&self.lo);
                self.saved[pos].1.copy_from_slice(&self.hi);
                self.holders(pos, k, t, 0);
            }
            self.undo_to(mark);
            if self.stopped {
                return;
            }
        }
    }

    /// Book item `k` at `t`: its slot or bus cycles and its reads of values.
    fn book(&mut self, k: usize, t: i64) -> bool {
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
            if p.copyable[v as usize] {
                continue;
            }
            let b = self.vbank[v as usize] as usize;
            if !self.read(b, t, v) || !self.extend(v, t) {
                return false;
            }
        }
        true
    }

    /// For the `j`-th read of item `k` on, if the value may be copied: a register that
    /// holds it at `t` (its own, a copy's, or a new copy of its last holder); then the
    /// preloads.
    fn holders(&mut self, pos: usize, k: usize, t: i64, j: usize) {
        let p = self.p;
        let it = &p.items[k];
        if j == it.reads.len() {
            self.pres(pos, k, t, 0);
            return;
        }
        let v = it.reads[j];
        if !p.copyable[v as usize] {
            self.sel[k][j] = v;
            self.holders(pos, k, t, j + 1);
            return;
        }
        let ii = i64::from(self.ii);
        // Existing holders that still can: the value itself, its copies.
        let mut keys = vec![v];
        keys.extend(
            self.copy_src
                .iter()
                .enumerate()
                .filter(|(_, s)| s.0 == v)
                .map(|(i, _)| self.copy_base + i as u32),
        );
        for &key in keys.iter().rev() {
            let ki = key as usize;
            if t < self.vland[ki] || t > self.vland[ki] + ii - 1 {
                continue;
            }
            let mark = self.trail.len();
            let b = self.vbank[ki] as usize;
            if self.read(b, t, key) && self.extend(key, t) {
                self.sel[k][j] = key;
                self.holders(pos, k, t, j + 1);
            }
            self.undo_to(mark);
            if self.stopped {
                return;
            }
        }
        // A new copy of the last holder, latest first, landing in time for `t` or
        // handing on to a further copy.
        let h = self.latest[v as usize];
        let hl = self.vland[h as usize];
        if self.copy_src.len() >= MAX_COPIES || (t < hl + ii && h == v && keys.len() == 1) {
            // The value itself still reaches `t` (tried above): a copy is no help.
            if self.copy_src.len() >= MAX_COPIES {
                self.incomplete = true;
            }
            return;
        }
        let lat = i64::from(self.mov_lat);
        let top = (hl + ii - 1).min(t - lat);
        let bottom = hl.max(t - lat - ii + 1).max(hl);
        let mut tc = top;
        while tc >= bottom.min(top) && tc >= hl {
            if self.tick() {
                return;
            }
            let mark = self.trail.len();
            if self.new_copy(v, h, tc) {
                // Now the last holder: try again (it reads it, or copies further).
                self.holders_again(pos, k, t, j);
            }
            self.undo_to(mark);
            if self.stopped {
                return;
            }
            tc -= 1;
        }
    }

    /// After a new copy: the `j`-th read again, with only the new copy (or a further
    /// copy of it) as holders.
    fn holders_again(&mut self, pos: usize, k: usize, t: i64, j: usize) {
        let p = self.p;
        let v = p.items[k].reads[j];
        let key = self.latest[v as usize];
        let ki = key as usize;
        let ii = i64::from(self.ii);
        if t >= self.vland[ki] && t < self.vland[ki] + ii {
            let mark = self.trail.len();
            let b = self.vbank[ki] as usize;
            if self.read(b, t, key) && self.extend(key, t) {
                self.sel[k][j] = key;
                self.holders(pos, k, t, j + 1);
            }
            self.undo_to(mark);
            return;
        }
        if t > self.vland[ki] + ii - 1 {
            let lat = i64::from(self.mov_lat);
            let hl = self.vland[ki];
            let tc = (hl + ii - 1).min(t - lat);
            let mark = self.trail.len();
            if self.copy_src.len() < MAX_COPIES && tc >= hl && self.new_copy(v, key, tc) {
                self.holders_again(pos, k, t, j);
            }
            self.undo_to(mark);
        }
    }

    /// Copy `v` from the register of key `h` at cycle `tc`, into the least used bank
    /// that takes it (the first of the untouched banks stands for all).
    fn new_copy(&mut self, v: u32, h: u32, tc: i64) -> bool {
        let c = self.c(tc);
        self.slot_use[c] += 1;
        self.trail.push(Undo::Slot(c));
        if self.slot_use[c] > self.slots {
            return false;
        }
        let hb = self.vbank[h as usize] as usize;
        if !self.read(hb, tc, h) || !self.extend(h, tc) {
            return false;
        }
        let key = self.copy_base + self.copy_src.len() as u32;
        let land = tc + i64::from(self.mov_lat);
        for b in self.bank_order() {
            if b == hb {
                continue;
            }
            let mark = self.trail.len();
            if self.put(key, b, land) {
                self.copy_src.push((v, h));
                self.copy_at.push(tc);
                self.trail.push(Undo::Copy);
                self.trail.push(Undo::Latest(v, self.latest[v as usize]));
                self.latest[v as usize] = key;
                return true;
            }
            self.undo_to(mark);
        }
        false
    }

    /// Banks for the preloads item `k` reads, from the `j`-th on.
    fn pres(&mut self, pos: usize, k: usize, t: i64, j: usize) {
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
        if p.copyable[v as usize] {
            return false;
        }
        for &r in &p.readers[v as usize] {
            let mut n = 1;
            for &w in &p.items[r].reads {
                if w != v
                    && !p.copyable[w as usize]
                    && self.start[p.producer[w as usize]] != NONE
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
    fn banks_for(&mut self, pos: usize, k: usize, t: i64, j: usize) {
        let p = self.p;
        let it = &p.items[k];
        if j == it.writes.len() {
            // The windows of this start (a sibling's search below overwrote them).
            self.lo.copy_from_slice(&self.saved[pos].0);
            self.hi.copy_from_slice(&self.saved[pos].1);
            if self.registers_fit() {
                self.dfs(pos + 1);
            }
            return;
        }
        let v = it.writes[j];
        let land = t + i64::from(it.delay);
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
        let first = self.start.iter().copied().min().unwrap_or(0);
        let end = p
            .items
            .iter()
            .enumerate()
            .map(|(k, it)| {
                self.start[k]
                    + i64::from(match it.kind {
                        Kind::Input { .. } => 2,
                        Kind::Node { lat, .. } => lat + 1,
                        Kind::Output { .. } => 1,
                    })
            })
            .max()
            .unwrap_or(0);
        let lat = i64::from(self.mov_lat);
        let end = self
            .copy_at
            .iter()
            .map(|&t| t + lat + 1)
            .fold(end, i64::max);
        let length = end - first;
        if length > self.limit {
            return;
        }
        let Some((reg, pre_regs)) = self.colour() else {
            return;
        };
        let ii = i64::from(self.ii);
        let keys =
            (0..p.values as u32).chain(self.copy_base..self.copy_base + self.copy_src.len() as u32);
        let preload_regs: u32 = self.pre_count.iter().sum();
        let mut live = vec![preload_regs; self.ii as usize];
        let mut named = preload_regs;
        for key in keys {
            let ki = key as usize;
            named += 1;
            for x in self.vland[ki]..=self.vlast[ki] {
                live[x.rem_euclid(ii) as usize] += 1;
            }
        }
        self.best = Some(Solution {
            max_live: live.iter().copied().max().unwrap_or(0),
            named,
            ii: self.ii,
            length: length as u32,
            start: self.start.iter().map(|&t| (t - first) as u32).collect(),
            reg,
            copies: self
                .copy_src
                .iter()
                .zip(&self.copy_at)
                .enumerate()
                .map(|(i, (&(_, h), &t))| (h, (t - first) as u32, self.copy_base + i as u32))
                .collect(),
            sel: self.sel.clone(),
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
        let copies = self.copy_base..self.copy_base + self.copy_src.len() as u32;
        let mut reg = vec![(0u8, 0u8); copies.end as usize];
        let ii = i64::from(self.ii);
        for (b, &first) in next.iter().enumerate() {
            let mut vals: Vec<u32> = (0..p.values as u32)
                .chain(copies.clone())
                .filter(|&v| self.vbank[v as usize] as usize == b)
                .collect();
            vals.sort_by_key(|&v| (self.vland[v as usize].rem_euclid(ii), v));
            let arcs: Vec<(u32, u32)> = vals
                .iter()
                .map(|&v| {
                    let vi = v as usize;
                    (
                        self.vland[vi].rem_euclid(ii) as u32,
                        (self.vlast[vi] - self.vland[vi] + 1) as u32,
                    )
                })
                .collect();
            let k = self.per_bank.saturating_sub(first) as usize;
            let mut steps = 0u64;
            let Some(colours) = colour_arcs(&arcs, self.ii, k, &mut steps) else {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scalar::fixtures::{inp, node, tex};
    use crate::scalar::{Operand, ScalarStage};
    use texshade_vm::ScalarOp;

    #[test]
    fn the_rows_refuse_what_the_windows_allow() {
        // `in0.r * in1.r` on the default machine, II 8, the first input at 0 (rows 0..3
        // of the 1-wide bus). Within length 7 the second must start in -3 ..= 3 (its
        // transfer, the mul's 2 cycles and the output's 1 follow it; the first input's
        // do too), and no start there finds 4 free rows in a row: only 4, -4, ... do.
        // (Within 8 the window is -4 ..= 4.)
        // The windows alone do not see it; the rows do. Length 8 fits (start 4).
        let st = ScalarStage {
            name: "mul2".into(),
            inputs: vec![tex(0), tex(1)],
            nodes: vec![node(ScalarOp::Mul, &[inp(0, 0), inp(1, 0)], Some(0))],
            results: vec![[Some(Operand::Node(0)), None, None, None]],
            ..ScalarStage::default()
        };
        let m = Machine::default();
        let p = Problem::new(&st, &m).unwrap();
        let first = |limit: u32| {
            let mut s = Solver::new(&p, &m, 8, limit, 0);
            assert!(s.book(0, 0) && s.propagate());
            let l = i64::from(limit);
            assert_eq!((s.lo[1], s.hi[1]), (4 - l, l - 4));
            s.rows_fit()
        };
        assert!(!first(7));
        assert!(first(8));
    }
}
