//! Register allocation: each value gets one register in the bank it was given (the
//! banks' ports are scheduling resources, so banks are chosen before allocation). The
//! allocator knows nothing of the scheduler: it reads a [`Lifetimes`] description
//! (values by dense key, each value's bank, def and last use, the II) and answers with a
//! register per value.
//!
//! A value occupies its register from the cycle it lands through its last read
//! (inclusive); a new value may land in the cycle after. Under a modulo schedule with
//! initiation interval II, fragment `f`'s copy of a value occupies the same cycles shifted
//! by `f * II`, so a register is a circle of II cycles and a value an arc on it; arcs in
//! one register must not overlap. Here an arc longer than II cannot be allocated
//! ([`AllocError::Lifetime`]); [`mve`] unrolls the kernel so that it can (modulo variable
//! expansion), and the caller raises II when that does not fit either. Permanent values (constants and params) own a register for ever, taken in
//! the order [`Lifetimes::permanent`] lists them. Within a bank, values are taken by
//! landing cycle (then last read, then key) and given the first register whose arc is free (first
//! fit, which is optimal when nothing wraps, i.e. when II >= length); when arcs wrap,
//! each row is tried as the starting point and the fewest registers kept.
//!
//! MaxLive is the largest number of values live in one cycle of the steady state (all
//! overlapping fragments counted), permanent values included.
//!
//! What was measured is in `docs/perf.md`.

pub mod mve;

use std::fmt;

use crate::entity::{EntityRef, SecondaryMap};
use crate::machine::Machine;
use crate::timing::Reg;

/// What the allocator needs to know of a schedule, and no more (in the spirit of
/// regalloc2's `Function`): values by dense key, each value's bank, when the values the
/// schedule writes are defined and last used, which values are held for ever, and the
/// initiation interval.
pub trait Lifetimes {
    /// A dense key: values are `Value::new(0..values())`.
    type Value: EntityRef + Ord;
    /// The initiation interval: a register's cycles are a circle of `ii()` rows.
    fn ii(&self) -> u32;
    /// The number of keys (not all of them need be values in registers).
    fn values(&self) -> usize;
    /// Values held in a register for ever (constants and params), in the order they
    /// take registers.
    fn permanent(&self) -> &[Self::Value];
    /// `Some((def, last_use))` for a value the schedule writes: it lands at cycle `def`
    /// and is read last at `last_use >= def`. `None` for the others.
    fn lifetime(&self, v: Self::Value) -> Option<(u32, u32)>;
    /// The bank of a permanent or written value.
    fn bank(&self, v: Self::Value) -> u8;
    /// The value as a message names it.
    fn describe(&self, v: Self::Value) -> String;
}

/// The register of every value, and the register pressure.
#[derive(Clone, Debug, PartialEq)]
pub struct Allocation<V> {
    /// The register of each permanent or written value.
    pub reg: SecondaryMap<V, Option<Reg>>,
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

/// Allocate a register for every permanent and written value of `f`.
pub fn allocate<F: Lifetimes>(
    f: &F,
    machine: &Machine,
) -> Result<Allocation<F::Value>, AllocError> {
    let ii = f.ii().max(1);
    let rows = ii as usize;
    let per_bank = machine.registers_per_bank as usize;
    let banks = machine.register_banks as usize;
    // Rows of each register as bit sets: occupied[bank][reg * words + row / 64].
    let words = rows.div_ceil(64);
    let mut occupied = vec![vec![0u64; per_bank * words]; banks];
    let mut next_free = vec![0usize; banks];
    let mut reg: Vec<(F::Value, Reg)> = Vec::new();
    let preloads = f.permanent();

    let mut live = vec![0u32; rows];
    // (land, last, value, bank): the bank looked up once per value.
    let mut values: Vec<(u32, u32, F::Value, usize)> = Vec::new();
    for v in (0..f.values()).map(F::Value::new) {
        let Some((land, last)) = f.lifetime(v) else {
            continue;
        };
        if last - land + 1 > ii {
            return Err(AllocError::Lifetime {
                value: f.describe(v),
                cycles: last - land + 1,
                ii,
            });
        }
        arc(land, last, ii).for_each(|r| live[r] += 1);
        values.push((land, last, v, f.bank(v) as usize));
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

    for &v in preloads {
        let b = f.bank(v);
        let bi = b as usize;
        if next_free[bi] >= per_bank {
            return Err(full(b, 0, per_bank as u32 + 1));
        }
        let r = next_free[bi];
        occupied[bi][r * words..(r + 1) * words].fill(!0);
        reg.push((
            v,
            Reg {
                bank: b,
                index: r as u8,
            },
        ));
        next_free[bi] += 1;
    }

    // By landing cycle (values are distinct, so the bank never decides the order).
    values.sort_unstable();
    let mut bank_peaks = 0;
    let mut mine: Vec<(u32, u32, F::Value)> = Vec::new();
    // Each of `mine`'s arcs as a bit set of rows: arcs[k * words + row / 64].
    let mut arcs: Vec<u64> = Vec::new();
    let mut order: Vec<usize> = Vec::new();
    let mut base: Vec<usize> = Vec::new();
    let (mut nonzero, mut nonzero_at): (Vec<usize>, Vec<usize>) = (Vec::new(), Vec::new());
    let mut occ: Vec<u64> = Vec::new();
    let mut got: Vec<usize> = Vec::new();
    let mut best_got: Vec<usize> = Vec::new();
    for b in 0..banks {
        mine.clear();
        mine.extend(
            values
                .iter()
                .filter(|x| x.3 == b)
                .map(|&(land, last, v, _)| (land, last, v)),
        );
        let mut in_rows = vec![next_free[b] as u32; rows];
        arcs.clear();
        arcs.resize(mine.len() * words, 0);
        for (k, &(land, last, _)) in mine.iter().enumerate() {
            arc(land, last, ii).for_each(|r| {
                in_rows[r] += 1;
                arcs[k * words + r / 64] |= 1 << (r % 64);
            });
        }
        // The words of each arc that are not zero: an arc is one run of rows, so a fit
        // compares a few words, not II / 64 of them.
        nonzero.clear();
        nonzero_at.clear();
        nonzero_at.push(0);
        for k in 0..mine.len() {
            let a = &arcs[k * words..(k + 1) * words];
            nonzero.extend((0..words).filter(|&w| a[w] != 0));
            nonzero_at.push(nonzero.len());
        }
        let peak = in_rows.iter().copied().max().unwrap_or(0);
        if peak as usize > per_bank {
            // A row with more values live than the bank has registers: no start fits (each
            // would fail, the search below trying every distinct rotation to learn it).
            let land = mine.first().map_or(0, |m| m.0);
            return Err(full(b as u8, land, peak));
        }
        bank_peaks += peak;
        // First fit by landing cycle is optimal when nothing wraps around the II circle;
        // when arcs wrap, try each row as the starting point and keep the best. The
        // order from row `start` (by landing row counted from `start`, then landing
        // cycle) is the order from row 0 rotated to its first arc landing at or after
        // `start`, so the starts between two arcs' landing rows give the same order and
        // the same fit: only the first of them is tried (a later one could neither be
        // better, nor end the search sooner).
        base.clear();
        base.extend(0..mine.len());
        base.sort_by_key(|&k| (mine[k].0 % ii, mine[k].0));
        let mut best: Option<usize> = None;
        let mut last_turn = None;
        for start in 0..ii {
            let turn = base.partition_point(|&k| mine[k].0 % ii < start) % base.len().max(1);
            let before = last_turn.replace(turn);
            if before.is_some() && (turn == 0 || before == Some(turn)) {
                continue;
            }
            order.clear();
            order.extend_from_slice(&base[turn..]);
            order.extend_from_slice(&base[..turn]);
            occ.clear();
            occ.extend_from_slice(&occupied[b]);
            got.clear();
            got.resize(mine.len(), usize::MAX);
            let mut top = next_free[b];
            for &k in &order {
                let mask = &arcs[k * words..(k + 1) * words];
                let spans = &nonzero[nonzero_at[k]..nonzero_at[k + 1]];
                let free = (0..per_bank).find(|&r| {
                    let held = &occ[r * words..(r + 1) * words];
                    spans.iter().all(|&w| held[w] & mask[w] == 0)
                });
                let Some(r) = free else {
                    top = usize::MAX;
                    break;
                };
                let held = &mut occ[r * words..(r + 1) * words];
                spans.iter().for_each(|&w| held[w] |= mask[w]);
                got[k] = r;
                top = top.max(r + 1);
            }
            if top != usize::MAX && best.is_none_or(|t| top < t) {
                best = Some(top);
                std::mem::swap(&mut best_got, &mut got);
            }
            if best.is_some_and(|t| t as u32 <= peak) || mine.is_empty() {
                break;
            }
        }
        if best.is_none() {
            let (land, _, _) = mine[0];
            let live_in_bank = in_rows.iter().copied().max().unwrap_or(0);
            return Err(full(b as u8, land, live_in_bank));
        }
        for (k, &(_, _, v)) in mine.iter().enumerate() {
            reg.push((
                v,
                Reg {
                    bank: b as u8,
                    index: best_got[k] as u8,
                },
            ));
        }
    }
    let used = {
        let mut regs: Vec<Reg> = reg.iter().map(|&(_, r)| r).collect();
        regs.sort();
        regs.dedup();
        regs.len() as u32
    };
    let mut map = SecondaryMap::with_len(f.values(), None);
    for (v, r) in reg {
        map[v] = Some(r);
    }
    Ok(Allocation {
        reg: map,
        max_live,
        used,
        bank_peaks,
    })
}

/// Hand-written lifetimes for the allocator's tests and modulo variable expansion's
/// ([`mve`]): no scheduler involved.
#[cfg(test)]
mod hand {
    use super::{EntityRef, Lifetimes};

    crate::entity::entity_ref! {
        /// A value of the hand-written lifetimes below.
        pub struct V, "v";
    }

    /// Values `0..`: `(bank, Some((def, last_use)))`, or `(bank, None)` for a permanent
    /// one; no scheduler involved.
    pub struct Hand {
        pub ii: u32,
        pub values: Vec<(u8, Option<(u32, u32)>)>,
        pub permanent: Vec<V>,
    }

    impl Hand {
        pub fn new(ii: u32, values: Vec<(u8, Option<(u32, u32)>)>) -> Hand {
            let permanent = (0..values.len())
                .filter(|&i| values[i].1.is_none())
                .map(V::new)
                .collect();
            Hand {
                ii,
                values,
                permanent,
            }
        }
    }

    impl Lifetimes for Hand {
        type Value = V;

        fn ii(&self) -> u32 {
            self.ii
        }

        fn values(&self) -> usize {
            self.values.len()
        }

        fn permanent(&self) -> &[V] {
            &self.permanent
        }

        fn lifetime(&self, v: V) -> Option<(u32, u32)> {
            self.values[v.index()].1
        }

        fn bank(&self, v: V) -> u8 {
            self.values[v.index()].0
        }

        fn describe(&self, v: V) -> String {
            v.to_string()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::hand::{Hand, V};
    use super::*;

    fn reg(a: &Allocation<V>, v: usize) -> Reg {
        a.reg[V::new(v)].expect("a register")
    }

    #[test]
    fn arcs_that_do_not_overlap_share_a_register() {
        let m = Machine::default();
        // Bank 0: v0 lives 0..=2, v1 3..=5 (free after v0), v2 1..=4 (overlaps both).
        let f = Hand::new(
            8,
            vec![(0, Some((0, 2))), (0, Some((3, 5))), (0, Some((1, 4)))],
        );
        let a = allocate(&f, &m).unwrap();
        assert_eq!(reg(&a, 0), reg(&a, 1));
        assert_ne!(reg(&a, 0), reg(&a, 2));
        assert_eq!((a.used, a.max_live, a.bank_peaks), (2, 2, 2));
    }

    #[test]
    fn permanent_values_take_the_first_registers_in_their_order() {
        let m = Machine::default();
        let mut f = Hand::new(4, vec![(1, Some((0, 1))), (1, None), (1, None)]);
        f.permanent.reverse();
        let a = allocate(&f, &m).unwrap();
        assert_eq!([2, 1, 0].map(|v| reg(&a, v).index), [0, 1, 2]);
        assert!([0, 1, 2].iter().all(|&v| reg(&a, v).bank == 1));
        assert_eq!(a.max_live, 3);
    }

    #[test]
    fn an_arc_longer_than_ii_is_refused() {
        let f = Hand::new(4, vec![(0, Some((0, 4)))]);
        let e = allocate(&f, &Machine::default()).unwrap_err();
        assert_eq!(
            e,
            AllocError::Lifetime {
                value: "v0".into(),
                cycles: 5,
                ii: 4
            }
        );
    }

    #[test]
    fn a_bank_with_more_values_live_than_registers_is_full() {
        // Bank 1 of 2 registers: three arcs over row 2 (one wrapping), refused naming the
        // bank and the three values live; bank 0 fits.
        let m = Machine {
            registers_per_bank: 2,
            ..Machine::default()
        };
        let f = Hand::new(
            6,
            vec![
                (0, Some((0, 3))),
                (1, Some((1, 3))),
                (1, Some((2, 2))),
                (1, Some((4, 8))),
            ],
        );
        match allocate(&f, &m).unwrap_err() {
            AllocError::BankFull {
                bank,
                cycle,
                live_in_bank,
                ..
            } => assert_eq!((bank, cycle, live_in_bank), (1, 1, 3)),
            e => panic!("{e}"),
        }
    }

    #[test]
    fn arcs_wrap_around_the_ii_circle() {
        let m = Machine::default();
        // On a circle of 4: v0 rows 3, 0; v1 rows 1, 2: one register holds both.
        let f = Hand::new(4, vec![(2, Some((3, 4))), (2, Some((1, 2)))]);
        let a = allocate(&f, &m).unwrap();
        assert_eq!(reg(&a, 0), reg(&a, 1));
        assert_eq!(a.used, 1);
    }
}
