//! lowp's lane loops, written once: the i32 path over single lanes ([`WideLoop`]) and the
//! i16 path over a lane vector ([`Narrow`]); each op's function for both is in the table
//! of [`crate::isa`]. The portable copy runs the i16 path on `i16` (auto-vectorised in
//! the AVX2 batch loop), the AVX-512 copy on 32 lanes of `avx512`.
//!
//! Measured when the loops became one (main 220d7d6 against the table): callgrind
//! instructions, inclusive `LowpVm::run_with`, of `texshade bench tests/shaders/fig2.tsh
//! --engines vm,lowp --fragments 200000 --inputs precomputed` (the AVX2 copy: valgrind
//! has no AVX-512) 48,460,737 -> 49,464,529, +2.1 %. The i16 loops are the same instructions; the difference is about
//! five register spills and reloads per op in the batch loop's per-op prologue (the
//! source addresses), the inlined function being larger. The iterator form for `i16`'s
//! `each` counted 0.4 % more again. AVX-512, wall clock, 6 interleaved rounds: median
//! ~230 -> ~231 Mfragments/s.

use std::marker::PhantomData;

use super::kernels::QOp;
use super::q13::{QLane, FRAC_BITS, ONE};
use crate::exec::BATCH;
use crate::ops::Cmp;

/// A Q.13 operand widened to the Q.26 of an exact product.
#[inline(always)]
pub(crate) fn wide(x: i16) -> i32 {
    (x as i32) << FRAC_BITS
}

/// 1 or 0 in Q.26.
#[inline(always)]
pub(crate) fn truth_wide(c: bool) -> i32 {
    wide(ONE) * c as i32
}

/// What the table's dispatch ([`crate::ScalarOp`]'s `lowp_wide`) hands an op's exact
/// function to.
pub(crate) trait WideLoop {
    fn run(self, f: impl Fn(i16, i16, i16) -> i32);
}

/// The i32 path: `f(i)` is lane i's exact result in Q.26, shifted right by `k` with
/// rounding and clamped to `lo..=hi`.
pub(super) struct Wide<'a> {
    pub(super) op: &'a QOp,
    pub(super) dst: &'a mut QLane,
    pub(super) src: [&'a QLane; 3],
}

impl WideLoop for Wide<'_> {
    #[inline(always)]
    fn run(self, f: impl Fn(i16, i16, i16) -> i32) {
        let (k, lo, hi) = (self.op.k, self.op.lo, self.op.hi);
        let half = 1i32 << (k - 1);
        let [a, b, c] = self.src;
        for (i, d) in self.dst.iter_mut().enumerate() {
            *d = ((f(a[i], b[i], c[i]) + half) >> k).clamp(lo, hi) as i16;
        }
    }
}

/// A vector of i16 lanes with the saturating ops of lowp's i16 path, each with the
/// meaning of its `i16` definition (the impl below), bit for bit.
///
/// # Safety
///
/// A value of an implementor exists only where the CPU runs its instructions: the
/// constructors are `unsafe` and the caller promises it. `load` and `store` touch lanes
/// `at..at + LANES`, and the caller keeps `at + LANES <= BATCH`.
pub(crate) unsafe trait Narrow: Copy {
    const LANES: usize;
    /// The finish's constants, made once per op.
    type Finish: Copy;
    unsafe fn load(l: &QLane, at: usize) -> Self;
    unsafe fn store(self, l: &mut QLane, at: usize);
    /// `d[at..at + LANES] = f(at)` for every vector of the first `N` lanes, `at` its
    /// first lane (`LANES` divides `N <= BATCH`): the lane loop's driver.
    #[inline(always)]
    unsafe fn each<const N: usize>(d: &mut QLane, f: impl Fn(usize) -> Self) {
        for j in 0..N / Self::LANES {
            let at = j * Self::LANES;
            f(at).store(d, at);
        }
    }
    /// `clamp(x, lo, hi) << s`.
    unsafe fn finish_of(lo: i16, hi: i16, s: u32) -> Self::Finish;
    fn finish(self, f: Self::Finish) -> Self;
    fn add_sat(self, b: Self) -> Self;
    fn sub_sat(self, b: Self) -> Self;
    fn neg_sat(self) -> Self;
    fn abs_sat(self) -> Self;
    fn min(self, b: Self) -> Self;
    fn max(self, b: Self) -> Self;
    /// `ONE` where the comparison holds, else 0.
    fn cmp(self, b: Self, c: Cmp) -> Self;
    /// `self` where `m > 0`, else `b`.
    fn select(self, b: Self, m: Self) -> Self;
}

// SAFETY: plain Rust on one lane: runs everywhere; `load` / `store` index the array.
unsafe impl Narrow for i16 {
    const LANES: usize = 1;
    type Finish = (i16, i16, u32);
    #[inline(always)]
    unsafe fn load(l: &QLane, at: usize) -> i16 {
        l[at]
    }
    #[inline(always)]
    unsafe fn store(self, l: &mut QLane, at: usize) {
        l[at] = self;
    }
    #[inline(always)]
    unsafe fn finish_of(lo: i16, hi: i16, s: u32) -> (i16, i16, u32) {
        (lo, hi, s)
    }
    #[inline(always)]
    fn finish(self, (lo, hi, s): (i16, i16, u32)) -> i16 {
        self.clamp(lo, hi) << s
    }
    #[inline(always)]
    fn add_sat(self, b: i16) -> i16 {
        self.saturating_add(b)
    }
    #[inline(always)]
    fn sub_sat(self, b: i16) -> i16 {
        self.saturating_sub(b)
    }
    #[inline(always)]
    fn neg_sat(self) -> i16 {
        self.saturating_neg()
    }
    #[inline(always)]
    fn abs_sat(self) -> i16 {
        self.saturating_abs()
    }
    #[inline(always)]
    fn min(self, b: i16) -> i16 {
        Ord::min(self, b)
    }
    #[inline(always)]
    fn max(self, b: i16) -> i16 {
        Ord::max(self, b)
    }
    #[inline(always)]
    fn cmp(self, b: i16, c: Cmp) -> i16 {
        let t = match c {
            Cmp::Lt => self < b,
            Cmp::Le => self <= b,
            Cmp::Gt => self > b,
            Cmp::Ge => self >= b,
            Cmp::Eq => self == b,
            Cmp::Ne => self != b,
        };
        ONE * t as i16
    }
    #[inline(always)]
    fn select(self, b: i16, m: i16) -> i16 {
        if m > 0 {
            self
        } else {
            b
        }
    }
}

/// What the table's dispatch (`lowp_narrow`) hands an op's i16 function to.
pub(crate) trait NarrowLoop<V> {
    fn run(self, f: impl Fn(V, V, V) -> V);
}

/// The i16 finish of an op on the grid with shift `s = 13 - k >= 0`: `clamp(x << s)` is
/// `clamp(x, lo >> s, hi >> s) << s` for an integer `x` (the bounds are multiples of
/// `2^s`), and a saturated `x` is beyond either bound, so saturating ops lose nothing.
/// Lanes from `N` on (when `V::LANES` does not divide `BATCH`) are the caller's.
pub(super) struct NarrowLanes<'a, V, const N: usize> {
    op: &'a QOp,
    dst: &'a mut QLane,
    src: [&'a QLane; 3],
    isa: PhantomData<V>,
}

impl<'a, V: Narrow, const N: usize> NarrowLanes<'a, V, N> {
    /// # Safety
    ///
    /// The CPU runs `V`'s instructions, and `V::LANES` divides `N <= BATCH`.
    #[inline(always)]
    pub(super) unsafe fn new(op: &'a QOp, dst: &'a mut QLane, src: [&'a QLane; 3]) -> Self {
        NarrowLanes {
            op,
            dst,
            src,
            isa: PhantomData,
        }
    }
}

impl<V: Narrow, const N: usize> NarrowLoop<V> for NarrowLanes<'_, V, N> {
    #[inline(always)]
    fn run(self, f: impl Fn(V, V, V) -> V) {
        let s = FRAC_BITS - self.op.k;
        let (lo, hi) = ((self.op.lo >> s) as i16, (self.op.hi >> s) as i16);
        let [a, b, c] = self.src;
        // SAFETY: `new`'s caller promised `V`'s ISA and that `V::LANES` divides
        // `N <= BATCH`, so `at + V::LANES <= BATCH`.
        unsafe {
            let fin = V::finish_of(lo, hi, s);
            V::each::<N>(self.dst, |at| {
                f(V::load(a, at), V::load(b, at), V::load(c, at)).finish(fin)
            });
        }
    }
}

const _: () = assert!(BATCH.is_multiple_of(16));
