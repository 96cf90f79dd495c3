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
//! are counted on bit sets of rows (64 to a word, with `popcnt` where the CPU has it),
//! on the words the values are live in only.
//!
//! Invariants: `Pressure` is the exact sum of the footprints of the values in each
//! bank, with `top[b]` the highest level of bank `b` that holds a row; the decisions
//! (which moves and swaps, in which order) are those of a plain scan of all candidates
//! in value order, scored exactly. The swap pass only skips partners that cannot pass,
//! by an argument on the move of the same value ([`swap_partners`]): with `i` in bank
//! `a`, a swap with `j` of bank `b` is the move of `i` to `b` plus `j` leaving `b` and
//! joining `a`; joining never lowers a score and leaving lowers one only from a peak row,
//! so where the move fails a swap can pass only with a `j` live in a peak row of `b`
//! with `i` in it (or, where the move fails on a port, a `j` using that port). Those are
//! found from tables of the values live, read and written in each row, so that a pass
//! costs about the values times the members of the peak rows, not the values squared.
//!
//! The footprints are gathered in value order and every scan runs in it, so the
//! decisions are those of the plain scan whatever the data structures. What was
//! measured and tried is in `docs/perf.md`.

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

/// For each row of the circle, a value's live rows pass it this many times (twice or more
/// when the value lives longer than II): the row's total over all banks.
fn row_totals(rows: usize, prints: &[Footprint]) -> Vec<u32> {
    let mut diff = vec![0i64; rows + 1];
    let mut all = 0i64;
    for f in prints {
        let Arc { start, len, .. } = f.live;
        all += (len / rows) as i64;
        let rem = len % rows;
        let end = start + rem;
        diff[start] += 1;
        if end <= rows {
            diff[end] -= 1;
        } else {
            diff[rows] -= 1;
            diff[0] += 1;
            diff[end - rows] -= 1;
        }
    }
    let mut run = 0i64;
    (0..rows)
        .map(|r| {
            run += diff[r];
            (run + all) as u32
        })
        .collect()
}

/// One word of a bit set over rows: its index and its bits.
type Word = (usize, u64);

/// Each value's live rows as the words of a bit set over the rows that are not zero, in
/// word order: a value is live in one arc of the II circle, a few words of the `II / 64`.
struct RowSets {
    starts: Vec<usize>,
    words: Vec<Word>,
}

impl RowSets {
    fn of(prints: &[Footprint], rows: usize) -> RowSets {
        let mut starts = Vec::with_capacity(prints.len() + 1);
        let mut words: Vec<Word> = Vec::new();
        starts.push(0);
        let mut scratch: Vec<Word> = Vec::new();
        for f in prints {
            scratch.clear();
            let Arc { start, len, .. } = f.live;
            // The rows as at most two runs, `lo..hi` each.
            let mut runs = [(0, 0); 2];
            if len >= rows {
                runs[0] = (0, rows);
            } else if start + len <= rows {
                runs[0] = (start, start + len);
            } else {
                runs[0] = (0, start + len - rows);
                runs[1] = (start, rows);
            }
            for (lo, hi) in runs.into_iter().filter(|(lo, hi)| lo < hi) {
                for w in lo / 64..=(hi - 1) / 64 {
                    let from = lo.max(w * 64) - w * 64;
                    let to = hi.min(w * 64 + 64) - w * 64;
                    let bits = if to - from == 64 {
                        !0
                    } else {
                        ((1u64 << (to - from)) - 1) << from
                    };
                    match scratch.last_mut() {
                        Some(last) if last.0 == w => last.1 |= bits,
                        _ => scratch.push((w, bits)),
                    }
                }
            }
            words.extend_from_slice(&scratch);
            starts.push(words.len());
        }
        RowSets { starts, words }
    }

    fn get(&self, k: usize) -> &[Word] {
        &self.words[self.starts[k]..self.starts[k + 1]]
    }
}

/// For each row, a list of values (in value order): compressed, `at[starts[r]..starts[r +
/// 1]]`.
struct PerRow {
    starts: Vec<usize>,
    at: Vec<usize>,
}

impl PerRow {
    /// `rows_of(k)` lists the distinct rows of value `k`.
    fn new<I: Iterator<Item = usize>>(
        rows: usize,
        count: usize,
        rows_of: impl Fn(usize) -> I,
    ) -> PerRow {
        let mut starts = vec![0usize; rows + 1];
        for k in 0..count {
            for r in rows_of(k) {
                starts[r + 1] += 1;
            }
        }
        for r in 0..rows {
            starts[r + 1] += starts[r];
        }
        let mut fill = starts.clone();
        let mut at = vec![0; starts[rows]];
        for k in 0..count {
            for r in rows_of(k) {
                at[fill[r]] = k;
                fill[r] += 1;
            }
        }
        PerRow { starts, at }
    }

    fn get(&self, r: usize) -> &[usize] {
        &self.at[self.starts[r]..self.starts[r + 1]]
    }
}

/// The rows of a set of words, in order.
fn rows_of(words: &[Word]) -> impl Iterator<Item = usize> + '_ {
    words.iter().flat_map(|&(w, bits)| {
        let mut b = bits;
        std::iter::from_fn(move || {
            (b != 0).then(|| {
                let t = b.trailing_zeros() as usize;
                b &= b - 1;
                w * 64 + t
            })
        })
    })
}

/// Which values are live, read and written in each row of the circle (fixed: the timing
/// does not change here; only the banks do).
struct Rows {
    live: PerRow,
    reads: PerRow,
    writes: PerRow,
}

impl Rows {
    fn new(prints: &[Footprint], sets: &RowSets, rows: usize) -> Rows {
        let n = prints.len();
        Rows {
            live: PerRow::new(rows, n, |k| rows_of(sets.get(k))),
            reads: PerRow::new(rows, n, |k| prints[k].reads.iter().copied()),
            writes: PerRow::new(rows, n, |k| prints[k].write.into_iter()),
        }
    }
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
    /// Tables for `prints`, all in no bank yet. No row of a bank can hold more values
    /// than the row holds in all banks, which no move changes (a value adds one to a row
    /// for each time its arc passes it: twice when it lives longer than II, which the
    /// allocator refuses later), so that total bounds every level. (A bound of one level
    /// per value made the level sets `banks x values x II / 64` words: 97 MB zeroed per
    /// call at 8,000 instructions.)
    fn new(rows: usize, banks: usize, prints: &[Footprint]) -> Pressure {
        let rows = rows.max(1);
        let levels = 2 + row_totals(rows, prints).into_iter().max().unwrap_or(0) as usize;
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
    fn touches_peak(&self, rows: &[Word], b: usize) -> bool {
        let (top, _) = self.level(b, Some(self.top[b]));
        rows.iter().any(|&(w, x)| x & top[w] != 0)
    }

    /// True when row `r` of bank `b` is at level `x`.
    fn at_level(&self, b: usize, r: usize, x: u32) -> bool {
        self.live[b * self.rows + r] == x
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

/// Lexicographic sum of two banks' scores (lower is better).
fn total(a: Score, b: Score) -> Score {
    (a.0 + b.0, a.1 + b.1)
}

/// Bank `b`'s score if the value with live rows `minus` left it and the one with live
/// rows `plus` joined it (either may be empty): the rows at `top`, `top - 1` and
/// `top - 2` that only one of the two values holds, counted a word at a time on the
/// words either is live in.
#[inline(always)]
fn score_with(p: &Pressure, b: usize, minus: &[Word], plus: &[Word]) -> Score {
    let top = p.top[b];
    let (t0, n0) = p.level(b, Some(top));
    let (t1, n1) = p.level(b, top.checked_sub(1));
    let (t2, _) = p.level(b, top.checked_sub(2));
    // Counts at top + 1, top, top - 1 after the move.
    let (mut c0, mut c1, mut c2) = (0i64, n0, n1);
    let mut word = |w: usize, m: u64, q: u64| {
        let (joins, leaves) = (q & !m, m & !q);
        let n = |x: u64| i64::from(x.count_ones());
        let (a0, a1, a2) = (t0[w], t1[w], t2[w]);
        let (j0, j1, l0) = (n(joins & a0), n(joins & a1), n(leaves & a0));
        // Joining rows at top go to top + 1, at top - 1 to top, at top - 2 to top - 1;
        // leaving rows at top go to top - 1, at top - 1 below it.
        c0 += j0;
        c1 += j1 - j0 - l0;
        c2 += n(joins & a2) - j1 + l0 - n(leaves & a1);
    };
    let (mut x, mut y) = (0, 0);
    while x < minus.len() || y < plus.len() {
        let wm = minus.get(x).map_or(usize::MAX, |m| m.0);
        let wq = plus.get(y).map_or(usize::MAX, |q| q.0);
        if wm == wq {
            word(wm, minus[x].1, plus[y].1);
            (x, y) = (x + 1, y + 1);
        } else if wm < wq {
            word(wm, minus[x].1, 0);
            x += 1;
        } else {
            word(wq, 0, plus[y].1);
            y += 1;
        }
    }
    pick(top, c0, c1, c2)
}

/// What the swap pass keeps across its values: the bank members as bit sets over values,
/// each bank's members live in its peak rows (rebuilt when the bank changes), and
/// scratch lists.
struct SwapState {
    /// `members.get(b)`: the values in bank `b`.
    members: BitSets,
    /// The values of bank `b` live in one of its peak rows, in value order; `None` until
    /// asked for after a change of the bank.
    at_peak: Vec<Option<Vec<usize>>>,
    /// Per bank, the partners of the value being swapped.
    partners: Vec<Vec<usize>>,
}

impl SwapState {
    fn new(bank: &[usize], banks: usize) -> SwapState {
        let mut members = BitSets::new(bank.len(), banks);
        for (k, &b) in bank.iter().enumerate() {
            members.insert(b, k);
        }
        SwapState {
            members,
            at_peak: vec![None; banks],
            partners: vec![Vec::new(); banks],
        }
    }

    fn moved(&mut self, k: usize, from: usize, to: usize) {
        self.members.remove(from, k);
        self.members.insert(to, k);
        self.at_peak[from] = None;
        self.at_peak[to] = None;
    }
}

/// Which partners `j` of bank `b` a swap with `i` (of bank `a`) could pass with, as
/// `partners` (in value order, from `next` on), or `None` when any member of `b` could.
///
/// Let the move be `i` alone going to `b`. A swap is that move with `j` leaving `b` and
/// joining `a`: `a`'s score is at least the move's (joining never lowers a row) and
/// `b`'s at most (leaving never raises one), lower only if `j` is live in a peak row of
/// `b` after the move. So when the move fails on the scores or on the registers of
/// `b`, only such a `j` can pass: one live in a peak row of `b` (when `i` is live in
/// none of them), or in a row of `i` at `b`'s peak (when it is, raising the peak) or
/// just below it (when it is not). When the move fails on a read port of `b` in row
/// `r`, or the write port, the swap fits only if `j` frees it: a `j` reading `r` (or
/// writing there). When the move passes, any `j` might.
#[allow(clippy::too_many_arguments)]
fn swap_partners(
    machine: &Machine,
    prints: &[Footprint],
    sets: &RowSets,
    rows: &Rows,
    bank: &[usize],
    p: &Pressure,
    state: &mut SwapState,
    i: usize,
    b: usize,
    next: usize,
) -> bool {
    let a = bank[i];
    let banks = p.banks;
    let f = &prints[i];
    let vi = sets.get(i);
    let mut out = std::mem::take(&mut state.partners[b]);
    out.clear();
    let from_rows = |list: &[usize], out: &mut Vec<usize>| {
        out.extend(list.iter().copied().filter(|&j| j >= next && bank[j] == b));
    };
    let read_block = f
        .reads
        .iter()
        .find(|&&r| p.reads[r * banks + b] >= machine.read_ports);
    let write_block = f
        .write
        .filter(|&r| p.writes[r * banks + b] >= machine.write_ports);
    let any = if let Some(&r) = read_block {
        from_rows(rows.reads.get(r), &mut out);
        false
    } else if let Some(r) = write_block {
        from_rows(rows.writes.get(r), &mut out);
        false
    } else {
        let joined = score_with(p, b, &[], vi);
        let left = score_with(p, a, vi, &[]);
        let gains = total(left, joined) < total(p.score(a), p.score(b));
        if gains && joined.0 <= machine.registers_per_bank {
            true
        } else {
            let top = p.top[b];
            let raises = p.touches_peak(vi, b);
            if !raises {
                let peak = state.at_peak[b].get_or_insert_with(|| {
                    let (set, _) = p.level(b, Some(top));
                    let words: Vec<Word> = set.iter().copied().enumerate().collect();
                    let mut v: Vec<usize> = rows_of(&words)
                        .flat_map(|r| rows.live.get(r).iter().copied())
                        .filter(|&j| bank[j] == b)
                        .collect();
                    v.sort_unstable();
                    v.dedup();
                    v
                });
                let from = peak.partition_point(|&j| j < next);
                out.extend_from_slice(&peak[from..]);
            }
            // Rows of `i` at b's peak (it raises it) or just below (it does not).
            let level = if raises {
                Some(top)
            } else {
                top.checked_sub(1)
            };
            if let Some(level) = level {
                for r in rows_of(vi).filter(|&r| p.at_level(b, r, level)) {
                    from_rows(rows.live.get(r), &mut out);
                }
            }
            false
        }
    };
    if !any {
        out.sort_unstable();
        out.dedup();
    }
    state.partners[b] = out;
    any
}

/// Exchange the banks of pairs of values when that lowers the banks' peaks and every
/// port count stays within the machine. True when a swap was made.
///
/// For each `i` live at its bank's peak, the first `j` in value order (from the one after
/// the last swap of `i` on) of another bank whose swap lowers the two banks' scores, keeps
/// both peaks within the registers and fits the ports is taken, as a plain scan of every
/// `j` would; the scan looks only at the partners [`swap_partners`] leaves.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn swap_pass(
    machine: &Machine,
    prints: &[Footprint],
    sets: &RowSets,
    rows: &Rows,
    bank: &mut [usize],
    p: &mut Pressure,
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
    let mut state = SwapState::new(bank, banks);
    let mut swapped = false;
    for i in 0..prints.len() {
        // A swap lowers the scores only if one of the two values is live at its bank's
        // peak; take that one as `i` and any value of another bank as `j`.
        if !p.touches_peak(sets.get(i), bank[i]) {
            continue;
        }
        let mut next = 0;
        loop {
            let a = bank[i];
            let vi = sets.get(i);
            let before_a = p.score(a);
            // The ports first: a few rows each, where the scores count every word the
            // two values are live in (all II / 64 of them for a constant).
            let passes = |p: &Pressure, j: usize, b: usize| {
                if !(fits(p, &prints[i], &prints[j], b) && fits(p, &prints[j], &prints[i], a)) {
                    return false;
                }
                let vj = sets.get(j);
                let x = score_with(p, a, vi, vj);
                if x.0 > cap {
                    return false;
                }
                let y = score_with(p, b, vj, vi);
                total(x, y) < total(before_a, p.score(b)) && y.0 <= cap
            };
            let mut first: Option<usize> = None;
            for b in (0..banks).filter(|&b| b != a) {
                let any =
                    swap_partners(machine, prints, sets, rows, bank, p, &mut state, i, b, next);
                if any {
                    // Every member of b from `next` on, in value order.
                    let m = state.members.get(b);
                    'scan: for (w, &bits) in m.iter().enumerate().skip(next / 64) {
                        let mut c = if w == next / 64 {
                            bits & (!0u64 << (next % 64))
                        } else {
                            bits
                        };
                        while c != 0 {
                            let j = w * 64 + c.trailing_zeros() as usize;
                            c &= c - 1;
                            if first.is_some_and(|f| j > f) {
                                break 'scan;
                            }
                            if passes(p, j, b) {
                                first = Some(j);
                                break 'scan;
                            }
                        }
                    }
                } else {
                    for &j in &state.partners[b] {
                        if first.is_some_and(|f| j > f) {
                            break;
                        }
                        if passes(p, j, b) {
                            first = Some(j);
                            break;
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
            state.moved(i, a, b);
            state.moved(j, b, a);
            swapped = true;
            if !p.touches_peak(sets.get(i), bank[i]) {
                break;
            }
        }
    }
    swapped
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
    // Each value's live rows as a bit set (its words that are not zero).
    let sets = RowSets::of(&prints, rows);
    let mut index: Option<Rows> = None;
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
            let after_from = score_with(&p, from, mine, &[]);
            // Joining a bank never lowers its score, so a move gains only if leaving
            // lowers this one's.
            if after_from >= before_from {
                continue;
            }
            for to in 0..banks {
                if to == from {
                    continue;
                }
                let after_to = score_with(&p, to, &[], mine);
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
            let table = index.get_or_insert_with(|| Rows::new(&prints, &sets, p.rows));
            improved = swap_pass(machine, &prints, &sets, table, &mut bank, &mut p);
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

#[cfg(test)]
mod tests {
    use super::*;

    struct Lcg(u32);

    impl Lcg {
        fn below(&mut self, m: usize) -> usize {
            self.0 = self.0.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (self.0 >> 8) as usize % m
        }
    }

    /// Random arcs on a circle of `rows` over several words, as footprints; with `ports`,
    /// a land row and one to three read rows each; with `long`, a tenth of them longer
    /// than the circle. (Scores count a value once per row, as the allocator's refusal of
    /// such timings makes harmless, while the tables count each pass of an arc: only the
    /// bit sets are checked on long arcs.)
    fn random_prints(
        rows: usize,
        count: usize,
        ports: bool,
        long: bool,
        seed: &mut Lcg,
    ) -> Vec<Footprint> {
        (0..count)
            .map(|_| {
                let start = seed.below(rows);
                let len = if long && seed.below(10) == 0 {
                    rows + seed.below(rows)
                } else {
                    1 + seed.below(rows)
                };
                let live = Arc { start, len, rows };
                let (write, reads) = if ports {
                    let mut reads: Vec<usize> = (0..1 + seed.below(3))
                        .map(|_| (start + seed.below(len)) % rows)
                        .collect();
                    reads.sort_unstable();
                    reads.dedup();
                    (Some(start), reads)
                } else {
                    (None, Vec::new())
                };
                Footprint { write, reads, live }
            })
            .collect()
    }

    /// A value's live rows as a full bit set.
    fn bits(f: &Footprint, rows: usize) -> Vec<u64> {
        let mut s = BitSets::new(rows, 1);
        f.live.rows().for_each(|r| s.insert(0, r));
        s.get(0).to_vec()
    }

    fn tables(prints: &[Footprint], rows: usize, banks: usize, bank: &[usize]) -> Pressure {
        let mut q = Pressure::new(rows, banks, prints);
        for (f, &b) in prints.iter().zip(bank) {
            q.apply(f, b, true);
        }
        q
    }

    #[test]
    fn row_sets_hold_the_rows_of_each_arc() {
        let mut seed = Lcg(99);
        for rows in [1, 7, 64, 65, 150, 300] {
            let prints = random_prints(rows, 60, false, true, &mut seed);
            let sets = RowSets::of(&prints, rows);
            for (k, f) in prints.iter().enumerate() {
                let want: Vec<Word> = bits(f, rows)
                    .into_iter()
                    .enumerate()
                    .filter(|&(_, x)| x != 0)
                    .collect();
                assert_eq!(sets.get(k), want, "{rows} rows, arc {k}");
            }
            // Every row's total over the values bounds the levels.
            let q = tables(&prints, rows, 1, &vec![0; prints.len()]);
            let totals = row_totals(rows, &prints);
            assert_eq!(totals, q.live, "{rows} rows");
            assert!(q.top[0] as usize + 2 <= q.levels);
        }
    }

    /// The swap pass makes the swaps a plain scan makes: for each `i` live at its bank's
    /// peak, the pairs `(i, j)` in value order, each scored on fresh tables, the first
    /// that lowers the two banks' scores, keeps both peaks within the registers and fits
    /// the ports taken, and the scan going on from the next `j`. From random starts
    /// (where a move may gain, so every pruning of the pass is exercised), on machines
    /// with one and two ports and with few registers.
    #[test]
    fn the_swap_pass_swaps_as_a_plain_scan_would() {
        let mut seed = Lcg(777);
        let mut swaps = 0;
        let cases = [
            (80, 32, 4, false, 128, 1),
            (150, 32, 6, false, 128, 1),
            (20, 20, 3, false, 128, 1),
            (64, 24, 8, false, 128, 1),
            (90, 40, 4, true, 128, 1),
            (90, 40, 4, true, 128, 2),
            (130, 48, 8, true, 6, 1),
            (70, 36, 3, true, 9, 2),
            (160, 40, 5, false, 10, 1),
        ];
        for (rows, count, banks, ports, cap, width) in cases {
            for round in 0..2 {
                let machine = Machine {
                    registers_per_bank: cap,
                    read_ports: width,
                    write_ports: width,
                    ..Machine::default()
                };
                let prints = random_prints(rows, count, ports, false, &mut seed);
                let start: Vec<usize> = (0..count).map(|_| seed.below(banks)).collect();
                let sets = RowSets::of(&prints, rows);
                let index = Rows::new(&prints, &sets, rows);
                let mut bank = start.clone();
                let mut p = tables(&prints, rows, banks, &bank);
                swap_pass(&machine, &prints, &sets, &index, &mut bank, &mut p);

                let fits = |q: &Pressure, f: &Footprint, g: &Footprint, to: usize| {
                    f.reads.iter().all(|&r| {
                        q.reads[r * banks + to] + 1 - u32::from(g.reads.contains(&r)) <= width
                    }) && f.write.is_none_or(|r| {
                        q.writes[r * banks + to] + 1 - u32::from(g.write == Some(r)) <= width
                    })
                };
                let mut want = start.clone();
                for i in 0..count {
                    let mut next = 0;
                    'scan: loop {
                        let (a, q) = (want[i], tables(&prints, rows, banks, &want));
                        if !q.touches_peak(sets.get(i), a) {
                            break;
                        }
                        for j in (next..count).filter(|&j| want[j] != a) {
                            let b = want[j];
                            let mut after = want.clone();
                            (after[i], after[j]) = (b, a);
                            let r = tables(&prints, rows, banks, &after);
                            let (x, y) = (r.score(a), r.score(b));
                            if total(x, y) < total(q.score(a), q.score(b))
                                && x.0 <= cap
                                && y.0 <= cap
                                && fits(&q, &prints[i], &prints[j], b)
                                && fits(&q, &prints[j], &prints[i], a)
                            {
                                want = after;
                                next = j + 1;
                                swaps += 1;
                                continue 'scan;
                            }
                        }
                        break;
                    }
                }
                assert_eq!(
                    bank, want,
                    "{rows} rows, {count} values, {banks} banks, {round}"
                );
                // The tables followed the swaps.
                assert_eq!(p.live, tables(&prints, rows, banks, &bank).live);
            }
        }
        assert!(swaps > 40, "only {swaps} swaps");
    }

    /// `score_with` gives the score the tables would have after the move or the swap, for
    /// arcs over several words of rows (and the one-word case).
    #[test]
    fn a_candidate_scores_as_the_move_would() {
        let mut seed = Lcg(12345);
        let mut moved = [0u32; 3];
        for rows in [150, 64, 7] {
            let prints = random_prints(rows, 40, false, false, &mut seed);
            let bank: Vec<usize> = (0..prints.len()).map(|k| k % 2).collect();
            let p = tables(&prints, rows, 2, &bank);
            let sets = RowSets::of(&prints, rows);
            let score_of = |bank: &[usize], b: usize| tables(&prints, rows, 2, bank).score(b);
            for i in 0..prints.len() {
                let (a, b) = (bank[i], 1 - bank[i]);
                let mut gone = bank.clone();
                gone[i] = 2;
                let with = |b: usize| -> Vec<usize> {
                    let mut v = gone.clone();
                    v[i] = b;
                    v
                };
                // i leaves a (a third bank stands for "nowhere"), i joins b.
                let three = |v: &[usize], k: usize| {
                    let mut q = Pressure::new(rows, 3, &prints);
                    for (f, &x) in prints.iter().zip(v) {
                        q.apply(f, x, true);
                    }
                    q.score(k)
                };
                assert_eq!(score_with(&p, a, sets.get(i), &[]), three(&gone, a));
                assert_eq!(score_with(&p, b, &[], sets.get(i)), three(&with(b), b));
                // i and j exchange banks.
                for j in (0..prints.len()).filter(|&j| bank[j] == b) {
                    let mut after = bank.clone();
                    (after[i], after[j]) = (b, a);
                    let (x, y) = (score_of(&after, a), score_of(&after, b));
                    assert_eq!(score_with(&p, a, sets.get(i), sets.get(j)), x);
                    assert_eq!(score_with(&p, b, sets.get(j), sets.get(i)), y);
                    moved[(x.0 as i64 - p.score(a).0 as i64 + 1) as usize] += 1;
                }
            }
        }
        assert!(moved.iter().all(|&n| n > 0), "peak moves seen {moved:?}");
    }
}
