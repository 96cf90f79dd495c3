//! Modulo variable expansion (Lam 1988; the software form of Rau's rotating registers):
//! registers for a modulo schedule in which a value may live longer than II.
//!
//! Without expansion fragment `f + 1`'s copy of a value lands in the same register II
//! cycles after fragment `f`'s, so no value may live longer than II
//! ([`super::AllocError::Lifetime`]). With expansion the kernel is unrolled `k` times,
//! `k = max over values of ceil(lifetime / II)`: fragment `f` runs copy `f mod k` of the
//! schedule, the same ops in the same cycles and banks with registers of its own. Copy
//! `j` of a value occupies the cycles `land + j * II ..= last + j * II` of a circle of
//! `k * II` rows, which the plain allocator ([`super::allocate`]) packs like any other
//! circle: an arc is at most `k * II` long by the choice of `k`, copies of a value that
//! lives at most II land in one register (their arcs do not meet), and longer ones get
//! `ceil(lifetime / II)` or so registers that rotate through the copies. So the least
//! common unroll is the only one, and each value takes only the registers its own
//! lifetime needs (per-value expansion, Lam's register saving, falls out of the packing).
//!
//! Permanent values (constants and params) are shared by every copy: one register each.
//!
//! The cost is registers (reported as [`Expanded::used`], all copies counted) and code
//! size (`k` register names per operand in the bytecode); MaxLive is unchanged by the
//! unrolling (the live values of row `r` of the `k * II` circle are those of row
//! `r mod II` of the II circle).

use crate::entity::{EntityRef, SecondaryMap};
use crate::machine::Machine;
use crate::timing::Reg;

use super::{allocate, AllocError, Allocation, Lifetimes};

/// Copies of the kernel at most: II x copies must fit the bytecode's u16 cycles, and a
/// value that needs more is better served by a higher II.
pub const MAX_UNROLL: u32 = 16;

/// The copies of the kernel a timing needs: `max ceil(lifetime / II)` over its written
/// values (1 when every value lives at most II).
pub fn unroll_needed<F: Lifetimes>(f: &F) -> u32 {
    let ii = f.ii().max(1);
    (0..f.values())
        .map(F::Value::new)
        .filter_map(|v| f.lifetime(v))
        .map(|(land, last)| (last - land + 1).div_ceil(ii))
        .max()
        .unwrap_or(1)
        .max(1)
}

/// A register for every value in every copy of the kernel.
#[derive(Clone, Debug, PartialEq)]
pub struct Expanded<V> {
    /// Copies of the kernel: fragment `f` runs copy `f mod unroll`.
    pub unroll: u32,
    /// Per copy, the register of each permanent or written value.
    pub copies: Vec<SecondaryMap<V, Option<Reg>>>,
    /// Peak live scalars in the steady state (as [`Allocation::max_live`]).
    pub max_live: u32,
    /// Distinct registers over all copies: the register cost of the expansion.
    pub used: u32,
    /// The sum over banks of each bank's peak of live values.
    pub bank_peaks: u32,
}

impl<V: EntityRef> Expanded<V> {
    /// Copy `j`'s registers as a plain allocation (what the schedule builder reads).
    pub fn copy(&self, j: u32) -> Allocation<V> {
        Allocation {
            reg: self.copies[(j % self.unroll) as usize].clone(),
            max_live: self.max_live,
            used: self.used,
            bank_peaks: self.bank_peaks,
        }
    }
}

crate::entity::entity_ref! {
    /// Value `index % values` in copy `index / values` of the kernel.
    struct Copied, "c";
}

/// The lifetimes of `k` copies of the kernel on a circle of `k * II`.
struct Unrolled<'a, F: Lifetimes> {
    f: &'a F,
    k: u32,
    n: usize,
    permanent: Vec<Copied>,
}

impl<F: Lifetimes> Unrolled<'_, F> {
    fn split(&self, c: Copied) -> (F::Value, u32) {
        (
            F::Value::new(c.index() % self.n),
            (c.index() / self.n) as u32,
        )
    }
}

impl<F: Lifetimes> Lifetimes for Unrolled<'_, F> {
    type Value = Copied;

    fn ii(&self) -> u32 {
        self.f.ii().max(1) * self.k
    }

    fn values(&self) -> usize {
        self.n * self.k as usize
    }

    fn permanent(&self) -> &[Copied] {
        &self.permanent
    }

    fn lifetime(&self, c: Copied) -> Option<(u32, u32)> {
        let (v, j) = self.split(c);
        let shift = j * self.f.ii().max(1);
        self.f
            .lifetime(v)
            .map(|(land, last)| (land + shift, last + shift))
    }

    fn bank(&self, c: Copied) -> u8 {
        self.f.bank(self.split(c).0)
    }

    fn describe(&self, c: Copied) -> String {
        let (v, j) = self.split(c);
        format!("{} (copy {j})", self.f.describe(v))
    }
}

/// Allocate `f` with as many copies of the kernel as its longest lifetime needs
/// ([`unroll_needed`], at most [`MAX_UNROLL`]). With one copy this is [`allocate`].
pub fn allocate_expanded<F: Lifetimes>(
    f: &F,
    machine: &Machine,
) -> Result<Expanded<F::Value>, AllocError> {
    let k = unroll_needed(f);
    let ii = f.ii().max(1);
    if k > MAX_UNROLL || u64::from(k) * u64::from(ii) > u64::from(u16::MAX) {
        let (value, cycles) = (0..f.values())
            .map(F::Value::new)
            .filter_map(|v| f.lifetime(v).map(|(d, l)| (v, l - d + 1)))
            .max_by_key(|&(_, c)| c)
            .map(|(v, c)| (f.describe(v), c))
            .unwrap_or_default();
        return Err(AllocError::Lifetime {
            value: format!("{value} (would need {k} copies of the kernel)"),
            cycles,
            ii,
        });
    }
    let n = f.values();
    let u = Unrolled {
        f,
        k,
        n,
        permanent: f
            .permanent()
            .iter()
            .map(|&v| Copied::new(v.index()))
            .collect(),
    };
    let a = allocate(&u, machine)?;
    let mut copies = vec![SecondaryMap::with_len(n, None); k as usize];
    for (c, r) in a.reg.iter() {
        let (v, j) = u.split(c);
        copies[j as usize][v] = *r;
    }
    // Permanent values: copy 0's register in every copy.
    for &v in f.permanent() {
        let r = copies[0][v];
        for copy in &mut copies[1..] {
            copy[v] = r;
        }
    }
    Ok(Expanded {
        unroll: k,
        copies,
        max_live: a.max_live,
        used: a.used,
        bank_peaks: a.bank_peaks,
    })
}

#[cfg(test)]
mod tests {
    use super::super::hand::{Hand, V};
    use super::*;

    /// Every pair of (fragment, value) live in one cycle of the steady state holds
    /// distinct registers, fragment `f` using copy `f mod k`.
    fn no_collision(f: &Hand, e: &Expanded<V>) {
        let ii = f.ii;
        let span = f
            .values
            .iter()
            .filter_map(|v| v.1)
            .map(|(_, l)| l + 1)
            .max()
            .unwrap_or(1);
        let frags = span.div_ceil(ii) + 2 * e.unroll;
        for t in 0..frags * ii {
            let mut held: Vec<(Reg, u32, usize)> = Vec::new();
            for fr in 0..frags {
                for (i, v) in f.values.iter().enumerate() {
                    let r = e.copies[(fr % e.unroll) as usize][V::new(i)].unwrap();
                    let live = match v.1 {
                        None => true,
                        Some((d, l)) => (d + fr * ii..=l + fr * ii).contains(&t),
                    };
                    if live {
                        let who = if v.1.is_none() { u32::MAX } else { fr };
                        if let Some(o) = held.iter().find(|h| h.0 == r && (h.1, h.2) != (who, i)) {
                            panic!("cycle {t}: {r} holds {o:?} and (f{fr}, v{i})");
                        }
                        held.push((r, who, i));
                    }
                }
            }
        }
    }

    #[test]
    fn a_value_longer_than_ii_rotates_through_registers() {
        let m = Machine::default();
        // v0 lives 10 cycles at II 4: 3 copies, 3 registers for it; v1 is short.
        let f = Hand::new(4, vec![(0, Some((1, 10))), (0, Some((2, 3))), (0, None)]);
        let e = allocate_expanded(&f, &m).unwrap();
        assert_eq!(e.unroll, 3);
        let v0: Vec<Reg> = (0..3).map(|j| e.copies[j][V::new(0)].unwrap()).collect();
        assert!(v0[0] != v0[1] && v0[1] != v0[2] && v0[0] != v0[2]);
        // The short value's copies share one register; the constant is the same in all.
        let v1: Vec<Reg> = (0..3).map(|j| e.copies[j][V::new(1)].unwrap()).collect();
        assert!(v1.iter().all(|&r| r == v1[0]));
        let c: Vec<Reg> = (0..3).map(|j| e.copies[j][V::new(2)].unwrap()).collect();
        assert!(c.iter().all(|&r| r == c[0]));
        assert_eq!(e.used, 5);
        // MaxLive: v0's 10 cycles over a circle of 4 (3 live in some row), v1, the const.
        assert_eq!(e.max_live, 5);
        no_collision(&f, &e);
    }

    #[test]
    fn without_long_lifetimes_one_copy_is_the_plain_allocation() {
        let m = Machine::default();
        let f = Hand::new(
            8,
            vec![(0, Some((0, 2))), (0, Some((3, 5))), (0, Some((1, 4)))],
        );
        let e = allocate_expanded(&f, &m).unwrap();
        assert_eq!(e.unroll, 1);
        assert_eq!(e.copy(0), allocate(&f, &m).unwrap());
    }

    #[test]
    fn a_bank_too_small_for_the_copies_is_refused() {
        let m = Machine::from_toml("registers_per_bank = 2").unwrap();
        // Three copies of v0 live at once in bank 0, which has 2 registers.
        let f = Hand::new(2, vec![(0, Some((0, 5)))]);
        assert!(matches!(
            allocate_expanded(&f, &m),
            Err(AllocError::BankFull { .. })
        ));
    }

    #[test]
    fn too_many_copies_are_refused_as_a_lifetime() {
        let f = Hand::new(1, vec![(0, Some((0, 40)))]);
        let e = allocate_expanded(&f, &Machine::default()).unwrap_err();
        assert!(matches!(
            e,
            AllocError::Lifetime {
                cycles: 41,
                ii: 1,
                ..
            }
        ));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 64,
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Random lifetimes of any length: whatever allocates never puts two live
        /// (fragment, value) pairs in one register.
        #[test]
        fn expanded_registers_never_collide(
            ii in 1u32..9,
            vals in proptest::collection::vec((0u8..3, 0u32..12, 0u32..20), 1..8),
        ) {
            let m = Machine::default();
            let f = Hand::new(
                ii,
                vals.iter().map(|&(b, d, len)| (b, Some((d, d + len)))).collect(),
            );
            if let Ok(e) = allocate_expanded(&f, &m) {
                no_collision(&f, &e);
                proptest::prop_assert_eq!(e.unroll, unroll_needed(&f));
            }
        }
    }
}
