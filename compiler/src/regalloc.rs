//! Register allocation: each scalar value gets one register in the bank the scheduler
//! chose for it ([`crate::sched::modulo`] picks banks while placing, because the banks'
//! ports are scheduling resources).
//!
//! A value occupies its register from the cycle it lands through its last read
//! (inclusive); a new value may land in the cycle after. Under a modulo schedule with
//! initiation interval II, fragment `f`'s copy of a value occupies the same cycles shifted
//! by `f * II`, so a register is a circle of II cycles and a value an arc on it; arcs in
//! one register must not overlap. There is no modulo variable expansion: an arc longer
//! than II cannot be allocated, and the driver raises II instead. Constants and params
//! (preloads) own a register for ever. Within a bank, values are taken by landing cycle
//! and given the first register whose arc is free (first fit; optimal when nothing
//! wraps, i.e. when II >= length).
//!
//! MaxLive is the largest number of values live in one cycle of the steady state (all
//! overlapping fragments counted), preloads included.
//!
//! Measured (callgrind, instructions in `sched::schedule` of `texshade compile
//! tests/shaders/shadow4.tsh --emit bytecode -o /dev/null`, release): 26.7 M before
//! [`rebalance`] scored candidates on row bit sets, 16.8 M after (rebalance 19.7 M ->
//! 9.8 M; placement is most of the rest, 6.0 M). shadow3 9.3 M, brdf5 7.3 M, shadow2
//! 6.2 M, eq8 4.8 M, fig2 3.2 M. At the ~10 instructions per ns the criterion bench gave
//! on a quiet machine (shadow4's 26.7 M took 2.52 ms), shadow4 is still ~1.6 ms: over the
//! 1 ms target. After the placer moved from ordered maps to vectors (see
//! [`crate::sched::modulo`]): shadow4 13.6 M in `sched::schedule`, of which rebalance
//! 9.6 M (~1.4 ms at that rate; still over), shadow3 7.1 M (rebalance 4.3 M), brdf5
//! 4.8 M, fig2 2.4 M.

use std::collections::BTreeMap;
use std::fmt;

use crate::machine::Machine;
use crate::scalar::{Operand, ScalarStage};
use crate::sched::modulo::Timing;
use crate::sched::{is_preload, Reg};

/// The register of every value, and the register pressure.
#[derive(Clone, Debug, PartialEq)]
pub struct Allocation {
    pub reg: BTreeMap<Operand, Reg>,
    /// Peak live scalars in the steady state, preloads included.
    pub max_live: u32,
    /// Distinct registers used.
    pub used: u32,
    /// The sum over banks of each bank's peak of live values (a floor for `used`).
    pub bank_peaks: u32,
}

/// Why a timing could not be allocated.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AllocError {
    /// A value lives longer than II (needs modulo variable expansion).
    Lifetime { value: String, cycles: u32, ii: u32 },
    /// A bank has no free register for a value.
    BankFull {
        bank: u8,
        cycle: u32,
        live_in_bank: u32,
        max_live: u32,
        registers: u32,
        per_bank: u32,
    },
}

impl fmt::Display for AllocError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AllocError::Lifetime { value, cycles, ii } => {
                write!(f, "{value} lives {cycles} cycles, longer than II = {ii}")
            }
            AllocError::BankFull {
                bank,
                cycle,
                live_in_bank,
                max_live,
                registers,
                per_bank,
            } => write!(
                f,
                "too many live values: {live_in_bank} values want bank {bank} at cycle {cycle}, \
                 which has {per_bank} registers ({max_live} scalars live at the peak, the \
                 machine has {registers} registers)"
            ),
        }
    }
}

impl std::error::Error for AllocError {}

/// The cycles `land..=last` of a value, as rows of a circle of `ii`.
fn arc(land: u32, last: u32, ii: u32) -> impl Iterator<Item = usize> {
    (land..=last).map(move |c| (c % ii) as usize)
}

/// Allocate registers for a timing at initiation interval `ii` (>= 1).
pub fn allocate(
    stage: &ScalarStage,
    machine: &Machine,
    timing: &Timing,
    ii: u32,
) -> Result<Allocation, AllocError> {
    let ii = ii.max(1);
    let per_bank = machine.registers_per_bank as usize;
    let banks = machine.register_banks as usize;
    // occupied[bank][reg][row]
    let mut occupied = vec![vec![vec![false; ii as usize]; per_bank]; banks];
    let mut next_free = vec![0usize; banks];
    let mut reg = BTreeMap::new();
    let preloads = crate::sched::modulo::preload_values(stage);

    let mut live = vec![0u32; ii as usize];
    let mut values: Vec<(u32, u32, Operand)> = Vec::new();
    for (&v, &land) in &timing.land {
        let last = timing.last_read.get(&v).copied().unwrap_or(land).max(land);
        if last - land + 1 > ii {
            return Err(AllocError::Lifetime {
                value: format!("{v:?}"),
                cycles: last - land + 1,
                ii,
            });
        }
        arc(land, last, ii).for_each(|r| live[r] += 1);
        values.push((land, last, v));
    }
    let max_live = live.iter().copied().max().unwrap_or(0) + preloads.len() as u32;
    let full = |bank: u8, cycle: u32, live_in_bank: u32| AllocError::BankFull {
        bank,
        cycle,
        live_in_bank,
        max_live,
        registers: machine.registers(),
        per_bank: machine.registers_per_bank,
    };

    for &v in &preloads {
        let b = timing.bank.get(&v).copied().unwrap_or(0);
        let bi = b as usize;
        if next_free[bi] >= per_bank {
            return Err(full(b, 0, per_bank as u32 + 1));
        }
        occupied[bi][next_free[bi]]
            .iter_mut()
            .for_each(|x| *x = true);
        reg.insert(
            v,
            Reg {
                bank: b,
                index: next_free[bi] as u8,
            },
        );
        next_free[bi] += 1;
    }

    values.sort();
    let mut bank_peaks = 0;
    for b in 0..banks {
        let mine: Vec<(u32, u32, Operand)> = values
            .iter()
            .copied()
            .filter(|&(_, _, v)| timing.bank.get(&v).copied().unwrap_or(0) as usize == b)
            .collect();
        let mut rows = vec![next_free[b] as u32; ii as usize];
        for &(land, last, _) in &mine {
            arc(land, last, ii).for_each(|r| rows[r] += 1);
        }
        let peak = rows.iter().copied().max().unwrap_or(0);
        bank_peaks += peak;
        // First fit by landing cycle is optimal when nothing wraps around the II circle;
        // when arcs wrap, try each row as the starting point and keep the best.
        let mut best: Option<(usize, Vec<usize>)> = None;
        for start in 0..ii {
            let mut order: Vec<usize> = (0..mine.len()).collect();
            order.sort_by_key(|&k| ((mine[k].0 % ii + ii - start) % ii, mine[k].0));
            let mut occ = occupied[b].clone();
            let mut got = vec![usize::MAX; mine.len()];
            let mut top = next_free[b];
            for &k in &order {
                let (land, last, _) = mine[k];
                let free = (0..per_bank).find(|&r| arc(land, last, ii).all(|row| !occ[r][row]));
                let Some(r) = free else {
                    top = usize::MAX;
                    break;
                };
                arc(land, last, ii).for_each(|row| occ[r][row] = true);
                got[k] = r;
                top = top.max(r + 1);
            }
            if top != usize::MAX && best.as_ref().is_none_or(|(t, _)| top < *t) {
                best = Some((top, got));
            }
            if best.as_ref().is_some_and(|(t, _)| *t as u32 <= peak) || mine.is_empty() {
                break;
            }
        }
        let Some((_, got)) = best else {
            let (land, _, _) = mine[0];
            let live_in_bank = rows.iter().copied().max().unwrap_or(0);
            return Err(full(b as u8, land, live_in_bank));
        };
        for (k, &(_, _, v)) in mine.iter().enumerate() {
            reg.insert(
                v,
                Reg {
                    bank: b as u8,
                    index: got[k] as u8,
                },
            );
        }
    }
    let used = {
        let mut regs: Vec<Reg> = reg.values().copied().collect();
        regs.sort();
        regs.dedup();
        regs.len() as u32
    };
    debug_assert!(reg
        .keys()
        .all(|&o| is_preload(o) || timing.land.contains_key(&o)));
    Ok(Allocation {
        reg,
        max_live,
        used,
        bank_peaks,
    })
}

/// Per row of the II circle, per bank: values live, distinct values read, writes; and per
/// bank a histogram of the rows' live counts with its top level, so that a bank's score
/// (peak, rows at the peak) is known without a pass over the rows.
struct Pressure {
    live: Vec<Vec<u32>>,
    reads: Vec<Vec<u32>>,
    writes: Vec<Vec<u32>>,
    /// hist[b][x]: rows of bank `b` with `x` values live.
    hist: Vec<Vec<u32>>,
    /// top[b]: bank `b`'s peak (the highest non-empty level of `hist[b]`).
    top: Vec<u32>,
    /// at[b][x]: the rows of bank `b` with `x` values live, as a bit set (so that a
    /// candidate is scored a word of rows at a time).
    at: Vec<Vec<Bits>>,
    /// No rows (the length of every row set).
    zeros: Bits,
}

/// A set of rows of the II circle, 64 to a word.
type Bits = Vec<u64>;

fn bits_of(rows: &[usize], n: usize) -> Bits {
    let mut b = vec![0u64; n.div_ceil(64)];
    for &r in rows {
        b[r / 64] |= 1 << (r % 64);
    }
    b
}

/// Rows in both sets.
#[inline(always)]
fn common(a: &[u64], b: &[u64]) -> usize {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x & y).count_ones() as usize)
        .sum()
}

/// What one value uses: its land row, its read rows (distinct), its live rows.
struct Footprint {
    v: Operand,
    write: Option<usize>,
    reads: Vec<usize>,
    live: Vec<usize>,
}

fn footprints(stage: &ScalarStage, timing: &Timing, ii: u32) -> Vec<Footprint> {
    let mut reads: BTreeMap<Operand, Vec<usize>> = BTreeMap::new();
    let mut note = |o: Operand, c: u32| {
        let r = reads.entry(o).or_default();
        let row = (c % ii) as usize;
        if !r.contains(&row) {
            r.push(row);
        }
    };
    for (i, n) in stage.nodes.iter().enumerate() {
        let mut seen = Vec::new();
        for &a in &n.args[..n.op.arity()] {
            if !seen.contains(&a) {
                seen.push(a);
                note(a, timing.issue[i]);
            }
        }
    }
    for (r, res) in stage.results.iter().enumerate() {
        for &o in res.iter().flatten() {
            note(o, timing.output[r]);
        }
    }
    timing
        .bank
        .keys()
        .map(|&v| {
            let land = timing.land.get(&v).copied();
            let live = match land {
                Some(l) => {
                    let last = timing.last_read.get(&v).copied().unwrap_or(l).max(l);
                    arc(l, last, ii).collect()
                }
                None => (0..ii as usize).collect(),
            };
            Footprint {
                v,
                write: land.map(|l| (l % ii) as usize),
                reads: reads.remove(&v).unwrap_or_default(),
                live,
            }
        })
        .collect()
}

impl Pressure {
    fn new(rows: usize, banks: usize, levels: usize) -> Pressure {
        let mut hist = vec![vec![0; levels + 2]; banks];
        hist.iter_mut().for_each(|h| h[0] = rows as u32);
        let all: Vec<usize> = (0..rows).collect();
        let mut at = vec![vec![vec![0u64; rows.div_ceil(64)]; levels + 2]; banks];
        at.iter_mut().for_each(|a| a[0] = bits_of(&all, rows));
        Pressure {
            live: vec![vec![0; rows]; banks],
            reads: vec![vec![0; banks]; rows],
            writes: vec![vec![0; banks]; rows],
            hist,
            top: vec![0; banks],
            at,
            zeros: vec![0; rows.div_ceil(64)],
        }
    }

    /// Bank `b`'s (peak, rows at the peak).
    fn score(&self, b: usize) -> (u32, usize) {
        let t = self.top[b];
        (t, self.hist[b][t as usize] as usize)
    }

    /// True when the value with live rows `rows`, held in bank `b`, is live in one of
    /// `b`'s peak rows.
    fn touches_peak(&self, rows: &[u64], b: usize) -> bool {
        let top = &self.at[b][self.top[b] as usize];
        rows.iter().zip(top).any(|(x, y)| x & y != 0)
    }

    fn apply(&mut self, f: &Footprint, b: usize, add: bool) {
        let d = |x: &mut u32| {
            if add {
                *x += 1
            } else {
                *x -= 1
            }
        };
        for &r in &f.live {
            let x = &mut self.live[b][r];
            let h = &mut self.hist[b];
            let at = &mut self.at[b];
            h[*x as usize] -= 1;
            at[*x as usize][r / 64] &= !(1 << (r % 64));
            d(x);
            let nx = *x as usize;
            if nx >= h.len() {
                h.resize(nx + 2, 0);
            }
            if nx >= at.len() {
                let words = at[0].len();
                at.resize(nx + 2, vec![0; words]);
            }
            h[nx] += 1;
            at[nx][r / 64] |= 1 << (r % 64);
            if *x > self.top[b] {
                self.top[b] = *x;
            }
        }
        while self.top[b] > 0 && self.hist[b][self.top[b] as usize] == 0 {
            self.top[b] -= 1;
        }
        f.reads.iter().for_each(|&r| d(&mut self.reads[r][b]));
        if let Some(r) = f.write {
            d(&mut self.writes[r][b]);
        }
    }
}

/// Bank `b`'s (peak, rows at the peak) if the value with live rows `minus` left it and
/// the one with live rows `plus` joined it (bit sets; empty for none). Only the rows of
/// the two values move, each by one level, so the new peak is within one of the old and
/// only three levels need counting: the rows at `top`, `top - 1` and `top - 2` that only
/// one of the two values holds, a word at a time.
#[inline(always)]
fn score_with(p: &Pressure, b: usize, minus: &[u64], plus: &[u64]) -> (u32, usize) {
    let top = p.top[b];
    let h = &p.hist[b];
    let level = |x: u32| h.get(x as usize).map_or(0, |&n| i64::from(n));
    // The rows at a level, all of the same length as `minus` and `plus` (no rows for
    // a level below 0).
    let at = |x: Option<u32>| -> &[u64] {
        x.and_then(|x| p.at[b].get(x as usize))
            .map_or(&p.zeros[..], |v| &v[..])
    };
    let (t0, t1, t2) = (
        at(Some(top)),
        at(top.checked_sub(1)),
        at(top.checked_sub(2)),
    );
    // Counts at top + 1, top, top - 1 after the move (a row moves by one level).
    let (mut c0, mut c1) = (0i64, level(top));
    let mut c2 = if top > 0 { level(top - 1) } else { 0 };
    let words = minus.iter().zip(plus).zip(t0.iter().zip(t1).zip(t2));
    for ((&m, &q), ((&a0, &a1), &a2)) in words {
        let (joins, leaves) = (q & !m, m & !q);
        if joins | leaves == 0 {
            continue;
        }
        let n = |x: u64| i64::from(x.count_ones());
        let (j0, j1, l0) = (n(joins & a0), n(joins & a1), n(leaves & a0));
        // Joining rows at top go to top + 1, at top - 1 to top, at top - 2 to top - 1;
        // leaving rows at top go to top - 1, at top - 1 below it.
        c0 += j0;
        c1 += j1 - j0 - l0;
        c2 += n(joins & a2) - j1 + l0 - n(leaves & a1);
    }
    if c0 > 0 {
        (top + 1, c0 as usize)
    } else if c1 > 0 || top == 0 {
        (top, c1 as usize)
    } else {
        (top - 1, c2 as usize)
    }
}

/// A lower bound on bank `b`'s score when the value with live rows `rows` leaves it and
/// any other joins: the peak rows it does not hold cannot go down, and some row is
/// always at the peak.
#[inline(always)]
fn floor(p: &Pressure, b: usize, rows: &[u64]) -> (u32, usize) {
    let (pk, at) = p.score(b);
    let held = common(rows, &p.at[b][pk as usize]);
    if held == 0 {
        (pk, at)
    } else if held >= at {
        (pk.saturating_sub(1), 1)
    } else {
        (pk, at - held)
    }
}

/// Lexicographic sum of two banks' scores (lower is better).
fn total(a: (u32, usize), b: (u32, usize)) -> (u32, usize) {
    (a.0 + b.0, a.1 + b.1)
}

/// Move values between banks, keeping every port count within the machine, so that the
/// banks' peaks add up to as little as possible: registers are named per bank, so the
/// number used is at least the sum of the per-bank peaks, while MaxLive is the peak of
/// the sum. Returns the resource that blocked the last improving move (`None`: none was
/// blocked).
///
/// Speed (debug builds run the quality corpus in CI): a candidate is scored without
/// touching the pressure tables (a pass over the bit sets of three levels, a word of 64
/// rows at a time, with `popcnt` where the CPU has it), the passes stop once the banks'
/// peaks add up to the peak of the sum, only
/// values live at their bank's peak are considered for leaving it, and one pass makes
/// every improving swap it finds.
pub fn rebalance(
    stage: &ScalarStage,
    machine: &Machine,
    timing: &mut Timing,
    ii: u32,
) -> Option<crate::sched::Resource> {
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
        ) -> Option<crate::sched::Resource> {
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
) -> Option<crate::sched::Resource> {
    use crate::sched::Resource;
    let ii = ii.max(1);
    let rows = ii as usize;
    let banks = machine.register_banks as usize;
    let prints = footprints(stage, timing, ii);
    let mut p = Pressure::new(rows, banks, prints.len());
    // Each value's live rows as a bit set.
    let sets: Vec<Bits> = prints.iter().map(|f| bits_of(&f.live, rows)).collect();
    let nothing: Bits = vec![0; rows.div_ceil(64)];
    let mut bank: Vec<usize> = prints.iter().map(|f| timing.bank[&f.v] as usize).collect();
    for (f, &b) in prints.iter().zip(&bank) {
        p.apply(f, b, true);
    }
    // The sum of the banks' peaks is at least the peak of the sum, which no move
    // changes (a move keeps every row's total): once there, only the rows-at-peak
    // counts could still fall, and they do not change how many registers are named.
    let rows_total = (0..rows).map(|r| (0..banks).map(|b| p.live[b][r]).sum::<u32>());
    let least = rows_total.max().unwrap_or(0);
    let at_least = |p: &Pressure| (0..banks).map(|b| p.top[b]).sum::<u32>() <= least;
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
            if !p.touches_peak(&sets[k], from) {
                continue;
            }
            let mine = &sets[k][..];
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
                let reads_ok = f.reads.iter().all(|&r| p.reads[r][to] < machine.read_ports);
                let write_ok = f
                    .write
                    .is_none_or(|r| p.writes[r][to] < machine.write_ports);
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
            improved = swap_pass(machine, &prints, &sets, &mut bank, &mut p);
        }
        if !improved {
            break;
        }
    }
    for (f, &b) in prints.iter().zip(&bank) {
        timing.bank.insert(f.v, b as u8);
    }
    blocked
}

/// Exchange the banks of pairs of values when that lowers the banks' peaks and every
/// port count stays within the machine. True when a swap was made.
#[inline(always)]
fn swap_pass(
    machine: &Machine,
    prints: &[Footprint],
    sets: &[Bits],
    bank: &mut [usize],
    p: &mut Pressure,
) -> bool {
    // Port counts in bank `to` if `f` joined it and `g` left it.
    let fits = |p: &Pressure, f: &Footprint, g: &Footprint, to: usize| {
        f.reads
            .iter()
            .all(|&r| p.reads[r][to] + 1 - u32::from(g.reads.contains(&r)) <= machine.read_ports)
            && f.write.is_none_or(|r| {
                p.writes[r][to] + 1 - u32::from(g.write == Some(r)) <= machine.write_ports
            })
    };
    let mut swapped = false;
    for i in 0..prints.len() {
        // A swap lowers the scores only if one of the two values is live at its bank's
        // peak; take that one as `i` and any value of another bank as `j`.
        if !p.touches_peak(&sets[i], bank[i]) {
            continue;
        }
        // A floor for bank a's score once i has left it (see `floor`): cheaper than the
        // exact score after leaving, which pruned no more pairs and cost more (shadow4:
        // 17.6 against 16.9 million instructions).
        let mut floor_a = None;
        for j in 0..prints.len() {
            let (a, b) = (bank[i], bank[j]);
            if a == b {
                continue;
            }
            let before = total(p.score(a), p.score(b));
            // Floors for the two banks' scores: no swap is missed by skipping when even
            // the floors gain nothing.
            let fa = *floor_a.get_or_insert_with(|| floor(p, a, &sets[i]));
            let floor_b = floor(p, b, &sets[j]);
            if total(fa, floor_b) >= before {
                continue;
            }
            let (vi, vj) = (&sets[i][..], &sets[j][..]);
            let sa = score_with(p, a, vi, vj);
            if sa.0 > machine.registers_per_bank || total(sa, floor_b) >= before {
                continue;
            }
            let sb = score_with(p, b, vj, vi);
            if total(sa, sb) >= before
                || sa.0 > machine.registers_per_bank
                || sb.0 > machine.registers_per_bank
                || !fits(p, &prints[i], &prints[j], b)
                || !fits(p, &prints[j], &prints[i], a)
            {
                continue;
            }
            p.apply(&prints[i], a, false);
            p.apply(&prints[j], b, false);
            p.apply(&prints[i], b, true);
            p.apply(&prints[j], a, true);
            bank[i] = b;
            bank[j] = a;
            floor_a = None;
            swapped = true;
            if !p.touches_peak(&sets[i], bank[i]) {
                break;
            }
        }
    }
    swapped
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `score_with` is the score the tables would have after the move, for moves of
    /// arcs over several words of rows.
    #[test]
    fn a_candidate_scores_as_the_move_would() {
        let rows = 150;
        let arc_rows = |land: usize, len: usize| -> Vec<usize> {
            (land..land + len).map(|c| c % rows).collect()
        };
        let print = |k: usize, live: Vec<usize>| Footprint {
            v: Operand::Node(k as u32),
            write: None,
            reads: Vec::new(),
            live,
        };
        let mut seed = 12345u32;
        let mut next = |m: usize| {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as usize % m
        };
        let prints: Vec<Footprint> = (0..40)
            .map(|k| print(k, arc_rows(next(rows), 1 + next(rows))))
            .collect();
        let mut p = Pressure::new(rows, 2, prints.len());
        for (k, f) in prints.iter().enumerate() {
            p.apply(f, k % 2, true);
        }
        let none: Bits = vec![0; rows.div_ceil(64)];
        for _ in 0..200 {
            let (i, j) = (next(prints.len()), next(prints.len()));
            let b = i % 2;
            let (si, sj) = (
                bits_of(&prints[i].live, rows),
                bits_of(&prints[j].live, rows),
            );
            // i leaves b and j (of the other bank, or none) joins it.
            for (minus, plus, joiner) in [(&si, &sj, Some(j)), (&si, &none, None)] {
                if joiner.is_some_and(|j| j % 2 == b) {
                    continue;
                }
                let want = {
                    let mut q = Pressure::new(rows, 2, prints.len());
                    for (k, f) in prints.iter().enumerate() {
                        let in_b = (k % 2 == b && k != i) || Some(k) == joiner;
                        q.apply(f, if in_b { b } else { 1 - b }, true);
                    }
                    q.score(b)
                };
                assert_eq!(score_with(&p, b, minus, plus), want, "{i} {j}");
                let f = floor(&p, b, minus);
                assert!(f <= want, "floor {f:?} above {want:?}");
            }
        }
    }
}
