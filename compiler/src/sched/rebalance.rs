//! Moving values between banks before allocation, so that the banks' peaks of live values
//! add up to as little as possible: registers are named per bank, so the number used is
//! at least the sum of the per-bank peaks, while MaxLive is the peak of the sum.
//!
//! Each value's bank was chosen by the placer ([`super::modulo`]) for the ports;
//! a move or a swap here keeps every read and write port count of every row within the
//! machine. Moves come first (one value to another bank); when no move gains, a pass of
//! swaps (two values of different banks exchange banks); the rounds stop when neither
//! gains or the banks' peaks add up to the peak of the sum (no move changes a row's
//! total, so nothing can go lower).
//!
//! A bank's score is (peak, rows at the peak), lower is better, and two banks' scores
//! are added component-wise and compared lexicographically. A candidate is scored
//! without touching the tables: a move shifts each row it touches by one level, so only
//! the rows at the three levels below and at the peak decide the new score, and those
//! are counted on bit sets of rows (64 to a word, with `popcnt` where the CPU has it).
//!
//! Invariants: `Pressure` is the exact sum of the footprints of the values in each
//! bank, with `top[b]` the highest level of bank `b` that holds a row; the decisions
//! (which moves and swaps, in which order) are those of a plain scan of all candidates
//! in value order, scored exactly. The prunings below only skip candidates that cannot
//! pass.
//!
//! The footprints are gathered in value order and every scan runs in it, so the
//! decisions are those of the plain scan whatever the data structures. What was
//! measured and tried (the bit sets, [`SwapView`], [`Partners`], and the prunings that
//! were dropped) is in `docs/perf.md`.

use crate::entity::SecondaryMap;
use crate::machine::Machine;
use crate::scalar::{Operand, ScalarStage, Value};
use crate::timing::{Resource, Timing};

/// A bank's score: (peak of live values, rows at the peak). Lower is better.
type Score = (u32, usize);

/// Bit sets over `0..len` (rows of the II circle, or values), 64 to a word, `words`
/// words each, back to back.
struct BitSets {
    words: usize,
    bits: Vec<u64>,
}

impl BitSets {
    fn new(len: usize, sets: usize) -> BitSets {
        let words = len.div_ceil(64).max(1);
        BitSets {
            words,
            bits: vec![0; words * sets],
        }
    }

    fn get(&self, k: usize) -> &[u64] {
        &self.bits[k * self.words..(k + 1) * self.words]
    }

    fn insert(&mut self, k: usize, x: usize) {
        self.bits[k * self.words + x / 64] |= 1 << (x % 64);
    }

    fn remove(&mut self, k: usize, x: usize) {
        self.bits[k * self.words + x / 64] &= !(1 << (x % 64));
    }
}

/// The words of each set of a [`BitSets`] that are not zero, in order. A value is live in
/// one arc of the II circle, so its rows fill a few words of the `II / 64`: scoring a swap
/// on those alone makes a pair cost the value's lifetime rather than II (on a stage of
/// thousands of ops, II is in the thousands and a lifetime a few dozen rows).
struct NonZero {
    starts: Vec<usize>,
    words: Vec<usize>,
}

impl NonZero {
    fn of(sets: &BitSets, count: usize) -> NonZero {
        let mut starts = Vec::with_capacity(count + 1);
        let mut words = Vec::new();
        starts.push(0);
        for k in 0..count {
            let set = sets.get(k);
            words.extend((0..set.len()).filter(|&w| set[w] != 0));
            starts.push(words.len());
        }
        NonZero { starts, words }
    }

    fn get(&self, k: usize) -> &[usize] {
        &self.words[self.starts[k]..self.starts[k + 1]]
    }
}

/// What one value uses: its land row, its read rows (distinct), its live rows.
struct Footprint {
    write: Option<usize>,
    reads: Vec<usize>,
    live: Arc,
}

/// The rows of `len` successive cycles from row `start` on a circle of `rows`: a
/// value's live rows (a row twice if it lives longer than the circle), without a vector
/// per value.
#[derive(Clone, Copy)]
struct Arc {
    start: usize,
    len: usize,
    rows: usize,
}

impl Arc {
    fn len(self) -> usize {
        self.len
    }

    fn rows(self) -> impl Iterator<Item = usize> {
        let mut r = self.start;
        (0..self.len).map(move |_| {
            let row = r;
            r = if r + 1 == self.rows { 0 } else { r + 1 };
            row
        })
    }
}

/// The footprints of every value with a bank, in value order, each value's bank, and
/// the values themselves. Reads are found by position, not by map.
fn footprints(
    stage: &ScalarStage,
    timing: &Timing,
    ii: u32,
) -> (Vec<Footprint>, Vec<usize>, Vec<Value>) {
    let values = &timing.values;
    let keys: Vec<Value> = timing
        .bank
        .iter()
        .filter_map(|(v, b)| b.map(|_| v))
        .collect();
    let mut at: SecondaryMap<Value, Option<usize>> = SecondaryMap::with_len(values.len(), None);
    for (k, &v) in keys.iter().enumerate() {
        at[v] = Some(k);
    }
    let mut reads: Vec<Vec<usize>> = vec![Vec::new(); keys.len()];
    let mut note = |o: Operand, c: u32| {
        if let Some(k) = at[values.of(o)] {
            let r = &mut reads[k];
            let row = (c % ii) as usize;
            if !r.contains(&row) {
                r.push(row);
            }
        }
    };
    for (i, n) in stage.nodes.iter().enumerate() {
        let args = &n.args[..n.op.arity()];
        for (x, &a) in args.iter().enumerate() {
            if !args[..x].contains(&a) {
                note(a, timing.issue[i]);
            }
        }
    }
    for (r, res) in stage.results.iter().enumerate() {
        for &o in res.iter().flatten() {
            note(o, timing.output[r]);
        }
    }
    let rows = ii as usize;
    let mut banks = Vec::with_capacity(keys.len());
    let prints = keys
        .iter()
        .zip(reads)
        .map(|(&v, reads)| {
            banks.push(timing.bank[v].unwrap_or(0) as usize);
            let l = timing.land[v];
            let live = match l {
                Some(l) => {
                    let last = timing.last_read[v].unwrap_or(l).max(l);
                    Arc {
                        start: (l % ii) as usize,
                        len: (last - l) as usize + 1,
                        rows,
                    }
                }
                None => Arc {
                    start: 0,
                    len: rows,
                    rows,
                },
            };
            Footprint {
                write: l.map(|l| (l % ii) as usize),
                reads,
                live,
            }
        })
        .collect();
    (prints, banks, keys)
}

/// Per row of the II circle, per bank: values live, distinct values read, writes; and per
/// bank a histogram of the rows' live counts with its top level, so that a bank's score
/// is known without a pass over the rows. All flat: `live[b * rows + r]`,
/// `reads[r * banks + b]`, `hist[b * levels + x]`.
struct Pressure {
    rows: usize,
    banks: usize,
    /// More than any row's live count can reach (see [`Pressure::new`]).
    levels: usize,
    live: Vec<u32>,
    reads: Vec<u32>,
    writes: Vec<u32>,
    /// Rows of bank `b` with `x` values live.
    hist: Vec<u32>,
    /// Bank `b`'s peak: the highest non-empty level of its histogram.
    top: Vec<u32>,
    /// Set `b * levels + x`: the rows of bank `b` with `x` values live.
    at: BitSets,
    /// No rows (the level below 0).
    zeros: Vec<u64>,
}

impl Pressure {
    /// Tables for `prints`, all in no bank yet. A value adds at most `ceil(live / rows)`
    /// to one row (its arc may wrap the circle when it lives longer than II; the
    /// allocator refuses such a timing later), so their sum bounds every level.
    fn new(rows: usize, banks: usize, prints: &[Footprint]) -> Pressure {
        let rows = rows.max(1);
        let levels = 2 + prints
            .iter()
            .map(|f| f.live.len().div_ceil(rows))
            .sum::<usize>();
        let mut hist = vec![0; banks * levels];
        let mut at = BitSets::new(rows, banks * levels);
        for b in 0..banks {
            hist[b * levels] = rows as u32;
            for r in 0..rows {
                at.insert(b * levels, r);
            }
        }
        Pressure {
            rows,
            banks,
            levels,
            live: vec![0; banks * rows],
            reads: vec![0; rows * banks],
            writes: vec![0; rows * banks],
            hist,
            top: vec![0; banks],
            zeros: vec![0; at.words],
            at,
        }
    }

    fn score(&self, b: usize) -> Score {
        let t = self.top[b];
        (t, self.hist[b * self.levels + t as usize] as usize)
    }

    /// Rows of bank `b` at level `x` (none below 0).
    fn level(&self, b: usize, x: Option<u32>) -> (&[u64], i64) {
        match x {
            Some(x) => {
                let k = b * self.levels + x as usize;
                (self.at.get(k), i64::from(self.hist[k]))
            }
            None => (&self.zeros, 0),
        }
    }

    /// True when the value with live rows `rows`, held in bank `b`, is live in one of
    /// `b`'s peak rows.
    fn touches_peak(&self, rows: &[u64], b: usize) -> bool {
        let (top, _) = self.level(b, Some(self.top[b]));
        rows.iter().zip(top).any(|(x, y)| x & y != 0)
    }

    fn apply(&mut self, f: &Footprint, b: usize, add: bool) {
        let step = |x: &mut u32| {
            if add {
                *x += 1
            } else {
                *x -= 1
            }
        };
        let base = b * self.levels;
        for r in f.live.rows() {
            let x = &mut self.live[b * self.rows + r];
            self.hist[base + *x as usize] -= 1;
            self.at.remove(base + *x as usize, r);
            step(x);
            self.hist[base + *x as usize] += 1;
            self.at.insert(base + *x as usize, r);
            self.top[b] = self.top[b].max(*x);
        }
        while self.top[b] > 0 && self.hist[base + self.top[b] as usize] == 0 {
            self.top[b] -= 1;
        }
        for &r in &f.reads {
            step(&mut self.reads[r * self.banks + b]);
        }
        if let Some(r) = f.write {
            step(&mut self.writes[r * self.banks + b]);
        }
    }
}

/// The score from the counts after a move at `top + 1`, `top` and `top - 1`: a row moves
/// by one level, so the new peak is within one of the old.
#[inline(always)]
fn pick(top: u32, c0: i64, c1: i64, c2: i64) -> Score {
    if c0 > 0 {
        (top + 1, c0 as usize)
    } else if c1 > 0 || top == 0 {
        (top, c1 as usize)
    } else {
        (top - 1, c2 as usize)
    }
}

/// Bank `b`'s score if the value with live rows `minus` left it and the one with live
/// rows `plus` joined it (bit sets; all zero for none): the rows at `top`, `top - 1` and
/// `top - 2` that only one of the two values holds, counted a word at a time.
#[inline(always)]
fn score_with(p: &Pressure, b: usize, minus: &[u64], plus: &[u64]) -> Score {
    let top = p.top[b];
    let (t0, n0) = p.level(b, Some(top));
    let (t1, n1) = p.level(b, top.checked_sub(1));
    let (t2, _) = p.level(b, top.checked_sub(2));
    // Counts at top + 1, top, top - 1 after the move.
    let (mut c0, mut c1, mut c2) = (0i64, n0, n1);
    let words = minus.iter().zip(plus).zip(t0.iter().zip(t1).zip(t2));
    for ((&m, &q), ((&a0, &a1), &a2)) in words {
        let (joins, leaves) = (q & !m, m & !q);
        let n = |x: u64| i64::from(x.count_ones());
        let (j0, j1, l0) = (n(joins & a0), n(joins & a1), n(leaves & a0));
        // Joining rows at top go to top + 1, at top - 1 to top, at top - 2 to top - 1;
        // leaving rows at top go to top - 1, at top - 1 below it.
        c0 += j0;
        c1 += j1 - j0 - l0;
        c2 += n(joins & a2) - j1 + l0 - n(leaves & a1);
    }
    pick(top, c0, c1, c2)
}

/// Lexicographic sum of two banks' scores (lower is better).
fn total(a: Score, b: Score) -> Score {
    (a.0 + b.0, a.1 + b.1)
}

/// One bank seen from a value `i` about to swap: its score, the rows at its three top
/// levels, and how many of those `i` holds.
#[derive(Clone, Copy, Default)]
struct Side {
    top: u32,
    /// Rows at `top` and at `top - 1`.
    n0: i64,
    n1: i64,
    /// Rows at `top`, `top - 1`, `top - 2` that `i` is live in.
    held: [i64; 3],
    /// The peak can fall when `i` leaves (it holds every peak row) ...
    falls_leaving: bool,
    /// ... or when `i` joins (it holds none of them).
    falls_joining: bool,
}

/// Everything a swap pass needs to score swapping a value `i` with any value `j` of
/// another bank, prepared once per `i` (and again after each swap it makes): per bank and
/// word, the rows at each of the three top levels split into those `i` holds (`in`) and
/// those it does not (`out`). With `i` leaving bank `a` and `j` joining it, rows `j`
/// holds move up unless `i` held them, and rows `i` holds move down unless `j` does;
/// bank `b` the other way round. So every count [`score_with`] takes for the two banks
/// is a constant of the view plus or minus the rows of `j` in one of the masks.
struct SwapView {
    words: usize,
    sides: Vec<Side>,
    /// `masks[b * words + w]`: `[in0, in1, in2, out0, out1, out2]` of bank `b`, word `w`.
    masks: Vec<[u64; 6]>,
    /// `steps[b * words + w]`: the row sets that decide how the peaks move (see
    /// [`Partners`]) and the counts of a swap that moves neither ([`SwapView::level_gain`]):
    /// `[out0, in0 | out1, in0, l0 | in1, in1 | out0]` (`l0` all peak rows).
    steps: Vec<[u64; 5]>,
}

impl SwapView {
    fn new(banks: usize, words: usize) -> SwapView {
        SwapView {
            words,
            sides: vec![Side::default(); banks],
            masks: vec![[0; 6]; banks * words],
            steps: vec![[0; 5]; banks * words],
        }
    }

    /// Prepare for the value with live rows `vi`. Inlined into the caller so that its
    /// bit counts use `popcnt` where [`rebalance`] enabled it.
    #[inline(always)]
    fn prepare(&mut self, p: &Pressure, vi: &[u64]) {
        for (b, side) in self.sides.iter_mut().enumerate() {
            let top = p.top[b];
            let (l0, n0) = p.level(b, Some(top));
            let (l1, n1) = p.level(b, top.checked_sub(1));
            let (l2, _) = p.level(b, top.checked_sub(2));
            let mut held = [0i64; 3];
            let words = b * self.words..(b + 1) * self.words;
            let masks = self.masks[words.clone()].iter_mut();
            let rows = vi.iter().zip(l0).zip(l1.iter().zip(l2));
            for ((m, q), ((&v, &l0), (&l1, &l2))) in masks.zip(&mut self.steps[words]).zip(rows) {
                *m = [l0 & v, l1 & v, l2 & v, l0 & !v, l1 & !v, l2 & !v];
                *q = [m[3], m[0] | m[4], m[0], l0 | m[1], m[1] | m[3]];
                for k in 0..3 {
                    held[k] += i64::from(m[k].count_ones());
                }
            }
            *side = Side {
                top,
                n0,
                n1,
                held,
                falls_leaving: top > 0 && held[0] == n0,
                falls_joining: top > 0 && held[0] == 0,
            };
        }
    }

    /// The two banks' scores before the swap of `i` (in `a`) and `j` (in `b`).
    fn before(&self, a: usize, b: usize) -> Score {
        let (sa, sb) = (&self.sides[a], &self.sides[b]);
        (sa.top + sb.top, (sa.n0 + sb.n0) as usize)
    }

    /// Bank `a`'s and bank `b`'s scores after `i` (in `a`) and `j` (rows `vj`, in `b`)
    /// exchange banks: what [`score_with`] gives for `(a, vi, vj)` and `(b, vj, vi)`.
    #[cfg(test)]
    fn scores(&self, a: usize, vj: &[u64], b: usize) -> (Score, Score) {
        let all: Vec<usize> = (0..vj.len()).collect();
        self.scores_on(a, vj, &all, b)
    }

    /// [`SwapView::scores`] given the words of `vj` that are not zero (the others count
    /// nothing).
    #[inline(always)]
    fn scores_on(&self, a: usize, vj: &[u64], nonzero: &[usize], b: usize) -> (Score, Score) {
        let w = self.words;
        let (ma, mb) = (
            &self.masks[a * w..(a + 1) * w],
            &self.masks[b * w..(b + 1) * w],
        );
        // Rows of j in: a's in0, in1, out0, out1, out2; b's in0, in1, in2, out0, out1.
        let mut n = [0i64; 10];
        for &x in nonzero {
            let (v, ma, mb) = (vj[x], &ma[x], &mb[x]);
            let c = |x: u64| i64::from((v & x).count_ones());
            n[0] += c(ma[0]);
            n[1] += c(ma[1]);
            n[2] += c(ma[3]);
            n[3] += c(ma[4]);
            n[4] += c(ma[5]);
            n[5] += c(mb[0]);
            n[6] += c(mb[1]);
            n[7] += c(mb[2]);
            n[8] += c(mb[3]);
            n[9] += c(mb[4]);
        }
        let [y0, y1, x0, x1, x2, u0, u1, u2, w0, w1] = n;
        // Bank a: j joins (rows of j outside i), i leaves (rows of i outside j).
        let sa = &self.sides[a];
        let [h0, h1, _] = sa.held;
        let after_a = pick(
            sa.top,
            x0,
            sa.n0 + x1 - x0 - (h0 - y0),
            sa.n1 + x2 - x1 + (h0 - y0) - (h1 - y1),
        );
        // Bank b: i joins (rows of i outside j), j leaves (rows of j outside i).
        let sb = &self.sides[b];
        let [g0, g1, g2] = sb.held;
        let (j0, j1, j2) = (g0 - u0, g1 - u1, g2 - u2);
        let after_b = pick(sb.top, j0, sb.n0 + j1 - j0 - w0, sb.n1 + j2 - j1 + w0 - w1);
        (after_a, after_b)
    }

    /// For a swap of `i` (in `a`) and `j` (rows `vj`, in `b`) that moves neither peak
    /// (see [`Partners`]): true when the rows at the two peaks become fewer. Bank `a`
    /// keeps its peak rows that `i` does not hold and gains those of `j` among the ones
    /// `i` holds (`in0`) and among the rows below the peak outside `i` (`out1`); bank
    /// `b` keeps its peak rows except those `j` holds outside `i` (`out0`) and gains the
    /// rows of `i` below the peak that `j` does not hold (`in1`). So the total falls by
    /// `held0(a) - held1(b)` plus `j`'s rows in `out0(b) | in1(b)`, less its rows in
    /// `in0(a) | out1(a)`.
    #[cfg(test)]
    fn level_gain(&self, a: usize, vj: &[u64], b: usize) -> bool {
        let w = self.words;
        let lim = self.sides[a].held[0] - self.sides[b].held[1];
        let all: Vec<usize> = (0..vj.len()).collect();
        even_gain(
            &self.steps[a * w..(a + 1) * w],
            &self.steps[b * w..(b + 1) * w],
            vj,
            &all,
            lim,
        )
    }
}

/// `SwapView::level_gain` with the two banks' `steps` and `held0(a) - held1(b)` taken
/// once per bank rather than per pair.
#[inline(always)]
fn even_gain(qa: &[[u64; 5]], qb: &[[u64; 5]], vj: &[u64], nonzero: &[usize], lim: i64) -> bool {
    let mut more = 0i64;
    for &x in nonzero {
        let (v, qa, qb) = (vj[x], &qa[x], &qb[x]);
        more += i64::from((v & qa[1]).count_ones()) - i64::from((v & qb[4]).count_ones());
    }
    more < lim
}

/// The values `j` that a swap with `i` does not raise the two banks' peaks' sum for, as
/// bit sets over values, computed from the rows each value is live in (fixed) and the
/// banks' members (kept up to date by the swap pass); the others are refused on the
/// peaks alone, whatever the counts.
///
/// With `i` in bank `a` and `j` in bank `b`: bank `a`'s peak rises iff `j` is live in a
/// peak row of `a` that `i` is not (`out0`), and falls iff `i` holds every peak row of
/// `a` and `j` none of them nor any row at `top - 1` outside `i` (`in0 | out1`); bank
/// `b`'s rises iff `i` holds one of `b`'s peak rows that `j` does not (`in0`), and falls
/// iff `i` holds none of them and `j` every one, and every row of `i` at `top - 1`
/// (`l0 | in1`). A set of rows becomes a set of values by a union or an intersection of
/// the values live in each of its rows.
struct Partners {
    /// `holders.get(r)`: the values live in row `r`.
    holders: BitSets,
    /// `banks.get(b)`: the values in bank `b`.
    banks: BitSets,
    /// Swaps that move neither peak: decided by [`SwapView::level_gain`].
    even: Vec<u64>,
    /// Swaps where a peak falls (and the other does not rise more): scored in full.
    other: Vec<u64>,
    rises_a: Vec<u64>,
    falls_a: Vec<u64>,
    scratch: Vec<u64>,
    scratch2: Vec<u64>,
}

impl Partners {
    fn new(prints: &[Footprint], rows: usize, bank: &[usize], banks: usize) -> Partners {
        let mut holders = BitSets::new(prints.len(), rows);
        let mut members = BitSets::new(prints.len(), banks);
        for (k, f) in prints.iter().enumerate() {
            f.live.rows().for_each(|r| holders.insert(r, k));
            members.insert(bank[k], k);
        }
        let words = holders.words;
        Partners {
            holders,
            banks: members,
            even: vec![0; words],
            other: vec![0; words],
            rises_a: vec![0; words],
            falls_a: vec![0; words],
            scratch: vec![0; words],
            scratch2: vec![0; words],
        }
    }

    /// `out` |= the values live in some row of mask `k` of bank `b`'s `steps`.
    fn union(&self, view: &SwapView, b: usize, k: usize, out: &mut [u64]) {
        let steps = &view.steps[b * view.words..(b + 1) * view.words];
        for (w, q) in steps.iter().enumerate() {
            let mut rows = q[k];
            while rows != 0 {
                let held = self.holders.get(w * 64 + rows.trailing_zeros() as usize);
                rows &= rows - 1;
                out.iter_mut().zip(held).for_each(|(o, h)| *o |= h);
            }
        }
    }

    /// `out` &= the values live in every row of mask `k` of bank `b`'s `steps`; false
    /// when `out` ends empty.
    fn intersect(&self, view: &SwapView, b: usize, k: usize, out: &mut [u64]) -> bool {
        let steps = &view.steps[b * view.words..(b + 1) * view.words];
        for (w, q) in steps.iter().enumerate() {
            let mut rows = q[k];
            while rows != 0 {
                let held = self.holders.get(w * 64 + rows.trailing_zeros() as usize);
                rows &= rows - 1;
                let mut any = 0;
                out.iter_mut().zip(held).for_each(|(o, h)| {
                    *o &= h;
                    any |= *o;
                });
                if any == 0 {
                    return false;
                }
            }
        }
        true
    }

    /// Fill `even` and `other` for `i` in bank `a`, with `view` prepared for `i`.
    fn find(&mut self, view: &SwapView, a: usize) {
        let mut rises = std::mem::take(&mut self.rises_a);
        let mut falls = std::mem::take(&mut self.falls_a);
        let mut stays_b = std::mem::take(&mut self.scratch);
        let mut falls_b = std::mem::take(&mut self.scratch2);
        rises.fill(0);
        self.union(view, a, 0, &mut rises);
        falls.fill(0);
        if view.sides[a].falls_leaving {
            self.union(view, a, 1, &mut falls);
            falls
                .iter_mut()
                .zip(&rises)
                .for_each(|(f, r)| *f = !*f & !r);
        }
        self.even.fill(0);
        self.other.fill(0);
        for b in (0..view.sides.len()).filter(|&b| b != a) {
            let m = self.banks.get(b);
            // b's peak falls: any of a's moves is no worse.
            falls_b.fill(0);
            if view.sides[b].falls_joining {
                falls_b.copy_from_slice(m);
                self.intersect(view, b, 3, &mut falls_b);
            }
            // b's peak does not rise: with a's not moving, decided on the counts.
            stays_b.copy_from_slice(m);
            self.intersect(view, b, 2, &mut stays_b);
            let (ev, ot) = (self.even.iter_mut(), self.other.iter_mut());
            let sets = stays_b.iter().zip(&falls_b).zip(rises.iter().zip(&falls));
            for ((e, o), (((&s, &fb), (&r, &fa)), &m)) in ev.zip(ot).zip(sets.zip(m)) {
                *e |= s & !fb & !r & !fa;
                *o |= fb | (fa & m);
            }
        }
        self.rises_a = rises;
        self.falls_a = falls;
        self.scratch = stays_b;
        self.scratch2 = falls_b;
    }

    /// The first value worth scoring at or after `j`, and whether its swap moves neither
    /// peak (the swap pass walks the same sets bank by bank).
    #[cfg(test)]
    fn next(&self, j: usize) -> Option<(usize, bool)> {
        let (mut w, mut from) = (j / 64, !0u64 << (j % 64));
        while w < self.even.len() {
            let (e, o) = (self.even[w], self.other[w]);
            let any = (e | o) & from;
            if any != 0 {
                let bit = any.trailing_zeros();
                return Some((w * 64 + bit as usize, e >> bit & 1 == 1));
            }
            (w, from) = (w + 1, !0);
        }
        None
    }

    fn moved(&mut self, k: usize, from: usize, to: usize) {
        self.banks.remove(from, k);
        self.banks.insert(to, k);
    }
}

/// Move values between banks, keeping every port count within the machine, so that the
/// banks' peaks add up to as little as possible (see the module doc). Returns the
/// resource that blocked the last improving move (`None`: none was blocked).
pub fn rebalance(
    stage: &ScalarStage,
    machine: &Machine,
    timing: &mut Timing,
    ii: u32,
) -> Option<Resource> {
    #[cfg(target_arch = "x86_64")]
    {
        /// The same code with the `popcnt` instruction (baseline x86-64 counts bits
        /// with a dozen instructions; scoring is mostly bit counts).
        #[target_feature(enable = "popcnt")]
        unsafe fn with_popcnt(
            stage: &ScalarStage,
            machine: &Machine,
            timing: &mut Timing,
            ii: u32,
        ) -> Option<Resource> {
            rebalance_in(stage, machine, timing, ii)
        }
        if std::arch::is_x86_feature_detected!("popcnt") {
            // SAFETY: the CPU has just reported `popcnt`.
            return unsafe { with_popcnt(stage, machine, timing, ii) };
        }
    }
    rebalance_in(stage, machine, timing, ii)
}

#[inline(always)]
fn rebalance_in(
    stage: &ScalarStage,
    machine: &Machine,
    timing: &mut Timing,
    ii: u32,
) -> Option<Resource> {
    let ii = ii.max(1);
    let rows = ii as usize;
    let banks = machine.register_banks as usize;
    let (prints, mut bank, keys) = footprints(stage, timing, ii);
    let mut p = Pressure::new(rows, banks, &prints);
    // Each value's live rows as a bit set.
    let mut sets = BitSets::new(rows, prints.len());
    for (k, f) in prints.iter().enumerate() {
        f.live.rows().for_each(|r| sets.insert(k, r));
    }
    let nothing = vec![0u64; sets.words];
    for (f, &b) in prints.iter().zip(&bank) {
        p.apply(f, b, true);
    }
    // The sum of the banks' peaks is at least the peak of the sum, which no move
    // changes (a move keeps every row's total): once there, only the rows-at-peak
    // counts could still fall, and they do not change how many registers are named.
    let least = (0..rows)
        .map(|r| (0..banks).map(|b| p.live[b * rows + r]).sum::<u32>())
        .max()
        .unwrap_or(0);
    let at_least = |p: &Pressure| p.top.iter().sum::<u32>() <= least;
    let mut view = SwapView::new(banks, sets.words);
    let mut blocked = None;
    for _round in 0..64 {
        if at_least(&p) {
            break;
        }
        let mut improved = false;
        for (k, f) in prints.iter().enumerate() {
            if improved && at_least(&p) {
                break;
            }
            let from = bank[k];
            // Only a value live at its bank's peak can lower that bank's score by
            // leaving; adding a value never lowers the other bank's.
            let mine = sets.get(k);
            if !p.touches_peak(mine, from) {
                continue;
            }
            let before_from = p.score(from);
            let after_from = score_with(&p, from, mine, &nothing);
            // Joining a bank never lowers its score, so a move gains only if leaving
            // lowers this one's.
            if after_from >= before_from {
                continue;
            }
            for to in 0..banks {
                if to == from {
                    continue;
                }
                let after_to = score_with(&p, to, &nothing, mine);
                let gain = total(before_from, p.score(to)) > total(after_from, after_to);
                if !gain {
                    continue;
                }
                let reads_ok = f
                    .reads
                    .iter()
                    .all(|&r| p.reads[r * banks + to] < machine.read_ports);
                let write_ok = f
                    .write
                    .is_none_or(|r| p.writes[r * banks + to] < machine.write_ports);
                if reads_ok && write_ok && after_to.0 <= machine.registers_per_bank {
                    p.apply(f, from, false);
                    p.apply(f, to, true);
                    bank[k] = to;
                    improved = true;
                    break;
                }
                if !reads_ok {
                    blocked = Some(Resource::ReadPorts);
                } else if !write_ok {
                    blocked = Some(Resource::WritePorts);
                }
            }
        }
        if !improved {
            improved = swap_pass(machine, &prints, &sets, &mut bank, &mut p, &mut view);
        }
        if !improved {
            break;
        }
    }
    for (&v, &b) in keys.iter().zip(&bank) {
        timing.bank[v] = Some(b as u8);
    }
    blocked
}

/// Exchange the banks of pairs of values when that lowers the banks' peaks and every
/// port count stays within the machine. True when a swap was made.
#[inline(always)]
fn swap_pass(
    machine: &Machine,
    prints: &[Footprint],
    sets: &BitSets,
    bank: &mut [usize],
    p: &mut Pressure,
    view: &mut SwapView,
) -> bool {
    let banks = p.banks;
    // Port counts in bank `to` if `f` joined it and `g` left it.
    let fits = |p: &Pressure, f: &Footprint, g: &Footprint, to: usize| {
        f.reads.iter().all(|&r| {
            p.reads[r * banks + to] + 1 - u32::from(g.reads.contains(&r)) <= machine.read_ports
        }) && f.write.is_none_or(|r| {
            p.writes[r * banks + to] + 1 - u32::from(g.write == Some(r)) <= machine.write_ports
        })
    };
    let cap = machine.registers_per_bank;
    let mut partners = Partners::new(prints, p.rows, bank, banks);
    let nonzero = NonZero::of(sets, prints.len());
    let mut swapped = false;
    for i in 0..prints.len() {
        // A swap lowers the scores only if one of the two values is live at its bank's
        // peak; take that one as `i` and any value of another bank as `j`.
        if !p.touches_peak(sets.get(i), bank[i]) {
            continue;
        }
        // The pairs in value order, as a scan of every `j` would take them; those that
        // raise the sum of the two peaks are skipped, being refused whatever the counts.
        // The first pair at or after `next` that gains and fits is found bank by bank
        // (each bank's candidates in value order, the least of the banks' firsts taken),
        // so that what a bank's pairs share is looked up once per bank.
        let mut next = 0;
        loop {
            // Prepared afresh after each swap.
            view.prepare(p, sets.get(i));
            partners.find(view, bank[i]);
            let a = bank[i];
            let w = view.words;
            let (sa, qa) = (view.sides[a], &view.steps[a * w..(a + 1) * w]);
            let mut first: Option<usize> = None;
            for b in (0..banks).filter(|&b| b != a) {
                let (sb, qb) = (view.sides[b], &view.steps[b * w..(b + 1) * w]);
                let even_ok = sa.top <= cap && sb.top <= cap;
                let lim = sa.held[0] - sb.held[1];
                let words = partners.banks.get(b).iter();
                let sets_of = words.zip(partners.even.iter().zip(&partners.other));
                'bank: for (vw, (&m, (&e, &o))) in sets_of.enumerate().skip(next / 64) {
                    let from = if vw == next / 64 {
                        !0u64 << (next % 64)
                    } else {
                        !0
                    };
                    let mut cands = (e | o) & m & from;
                    while cands != 0 {
                        let t = cands.trailing_zeros();
                        cands &= cands - 1;
                        let j = vw * 64 + t as usize;
                        if first.is_some_and(|f| j > f) {
                            break 'bank;
                        }
                        let (vj, nz) = (sets.get(j), nonzero.get(j));
                        let gain = if e >> t & 1 == 1 {
                            even_ok && even_gain(qa, qb, vj, nz, lim)
                        } else {
                            let (x, y) = view.scores_on(a, vj, nz, b);
                            total(x, y) < view.before(a, b) && x.0 <= cap && y.0 <= cap
                        };
                        if gain
                            && fits(p, &prints[i], &prints[j], b)
                            && fits(p, &prints[j], &prints[i], a)
                        {
                            first = Some(j);
                            break 'bank;
                        }
                    }
                }
            }
            let Some(j) = first else {
                break;
            };
            next = j + 1;
            let b = bank[j];
            p.apply(&prints[i], a, false);
            p.apply(&prints[j], b, false);
            p.apply(&prints[i], b, true);
            p.apply(&prints[j], a, true);
            bank[i] = b;
            bank[j] = a;
            partners.moved(i, a, b);
            partners.moved(j, b, a);
            swapped = true;
            if !p.touches_peak(sets.get(i), bank[i]) {
                break;
            }
        }
    }
    swapped
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random arcs on a circle of `rows` over several words, as footprints.
    fn random_prints(rows: usize, count: usize, seed: &mut u32) -> Vec<Footprint> {
        let mut next = |m: usize| {
            *seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (*seed >> 8) as usize % m
        };
        (0..count)
            .map(|_| {
                let (land, len) = (next(rows), 1 + next(rows));
                Footprint {
                    write: None,
                    reads: Vec::new(),
                    live: Arc {
                        start: land,
                        len,
                        rows,
                    },
                }
            })
            .collect()
    }

    fn bits(f: &Footprint, rows: usize) -> BitSets {
        let mut s = BitSets::new(rows, 1);
        f.live.rows().for_each(|r| s.insert(0, r));
        s
    }

    /// The score bank `b` has with the values of `members` in it, from fresh tables.
    fn fresh_score(prints: &[Footprint], rows: usize, b: usize, members: &[usize]) -> Score {
        let mut q = Pressure::new(rows, 2, prints);
        for &k in members {
            q.apply(&prints[k], b, true);
        }
        q.score(b)
    }

    /// The swap pass makes the swaps a plain scan makes: for each `i` live at its bank's
    /// peak, the pairs `(i, j)` in value order, each scored on fresh tables, the first
    /// that lowers the two banks' scores taken and the scan going on from the next `j`
    /// (the pass finds that pair bank by bank, from bit sets).
    #[test]
    fn the_swap_pass_swaps_as_a_plain_scan_would() {
        let mut seed = 777u32;
        let machine = Machine {
            registers_per_bank: 128,
            ..Machine::default()
        };
        let mut swaps = 0;
        for (rows, count, banks) in [(80, 32, 4), (150, 32, 6), (20, 20, 3), (64, 24, 8)] {
            let prints = random_prints(rows, count, &mut seed);
            let start: Vec<usize> = (0..count).map(|k| (k * 7 + k / 3) % banks).collect();
            let tables = |bank: &[usize]| {
                let mut q = Pressure::new(rows, banks, &prints);
                for (f, &b) in prints.iter().zip(bank) {
                    q.apply(f, b, true);
                }
                q
            };
            let mut sets = BitSets::new(rows, count);
            for (k, f) in prints.iter().enumerate() {
                f.live.rows().for_each(|r| sets.insert(k, r));
            }
            let mut bank = start.clone();
            let mut p = tables(&bank);
            let mut view = SwapView::new(banks, sets.words);
            swap_pass(&machine, &prints, &sets, &mut bank, &mut p, &mut view);

            let mut want = start.clone();
            for i in 0..count {
                let mut next = 0;
                'scan: loop {
                    let (a, q) = (want[i], tables(&want));
                    if !q.touches_peak(sets.get(i), a) {
                        break;
                    }
                    for j in (next..count).filter(|&j| want[j] != a) {
                        let b = want[j];
                        let mut after = want.clone();
                        (after[i], after[j]) = (b, a);
                        let r = tables(&after);
                        if total(r.score(a), r.score(b)) < total(q.score(a), q.score(b)) {
                            want = after;
                            next = j + 1;
                            swaps += 1;
                            continue 'scan;
                        }
                    }
                    break;
                }
            }
            assert_eq!(bank, want, "{rows} rows, {count} values, {banks} banks");
        }
        assert!(swaps > 5, "only {swaps} swaps");
    }

    /// `score_with` and the swap view give the score the tables would have after the
    /// move or the swap, for arcs over several words of rows (and the one-word case).
    #[test]
    fn a_candidate_scores_as_the_move_would() {
        let mut seed = 12345u32;
        // How often each pair of peak moves (a, b) in -1..=1 came up.
        let mut seen = [0u32; 9];
        for rows in [150, 64, 7] {
            let prints = random_prints(rows, 40, &mut seed);
            let in_bank = |k: usize| k % 2;
            let mut p = Pressure::new(rows, 2, &prints);
            for (k, f) in prints.iter().enumerate() {
                p.apply(f, in_bank(k), true);
            }
            let members = |b: usize| -> Vec<usize> {
                (0..prints.len()).filter(|&k| in_bank(k) == b).collect()
            };
            let none = BitSets::new(rows, 1);
            let mut view = SwapView::new(2, none.words);
            let bank: Vec<usize> = (0..prints.len()).map(in_bank).collect();
            let mut partners = Partners::new(&prints, rows, &bank, 2);
            for i in 0..prints.len() {
                let (a, b) = (in_bank(i), 1 - in_bank(i));
                let si = bits(&prints[i], rows);
                // i leaves a.
                let mut left: Vec<usize> = members(a);
                left.retain(|&k| k != i);
                let want = fresh_score(&prints, rows, a, &left);
                assert_eq!(
                    score_with(&p, a, si.get(0), none.get(0)),
                    want,
                    "{rows} {i}"
                );
                // i joins b.
                let joined: Vec<usize> = members(b).into_iter().chain([i]).collect();
                let want = fresh_score(&prints, rows, b, &joined);
                assert_eq!(
                    score_with(&p, b, none.get(0), si.get(0)),
                    want,
                    "{rows} {i}"
                );
                // i and j exchange banks.
                view.prepare(&p, si.get(0));
                partners.find(&view, a);
                for j in (0..prints.len()).filter(|&j| in_bank(j) == b) {
                    let sj = bits(&prints[j], rows);
                    let swap = |from: usize, to: usize, m: Vec<usize>| -> Vec<usize> {
                        m.into_iter().filter(|&k| k != from).chain([to]).collect()
                    };
                    let want_a = fresh_score(&prints, rows, a, &swap(i, j, members(a)));
                    let want_b = fresh_score(&prints, rows, b, &swap(j, i, members(b)));
                    assert_eq!(
                        score_with(&p, a, si.get(0), sj.get(0)),
                        want_a,
                        "{rows} {i} {j}"
                    );
                    assert_eq!(
                        view.scores(a, sj.get(0), b),
                        (want_a, want_b),
                        "{rows} {i} {j}"
                    );
                    // Partners: worth scoring iff the peaks' sum does not rise; "even"
                    // iff neither peak moves, and then decided on the counts alone.
                    let rise = |after: Score, before: Score| after.0 as i64 - before.0 as i64;
                    let moved = (rise(want_a, p.score(a)), rise(want_b, p.score(b)));
                    let found = partners.next(j).filter(|&(k, _)| k == j);
                    assert_eq!(found.is_some(), moved.0 + moved.1 <= 0, "{rows} {i} {j}");
                    assert_eq!(found.is_some_and(|(_, e)| e), moved == (0, 0));
                    seen[(moved.0 + 1) as usize * 3 + (moved.1 + 1) as usize] += 1;
                    if moved == (0, 0) {
                        let gain = total(want_a, want_b) < total(p.score(a), p.score(b));
                        assert_eq!(view.level_gain(a, sj.get(0), b), gain, "{rows} {i} {j}");
                    }
                    assert_eq!(view.before(a, b), total(p.score(a), p.score(b)));
                }
            }
        }
        assert!(seen.iter().all(|&n| n > 0), "peak moves seen {seen:?}");
    }
}
