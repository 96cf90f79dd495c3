//! highp's lane vector and the one lane loop every copy of the executor runs.
//!
//! An op's meaning is written once, in the table of [`crate::isa`], over [`Lanes`]; the
//! portable copy instantiates it on `f32` (one lane, the scalar semantic functions, left
//! to the auto-vectoriser), the AVX2 and AVX-512 copies on the vectors of `simd`. The
//! loop here, [`OpLoop`], is the only one: the finish is decided outside it, the op by
//! the table's `match` outside that.
//!
//! Measured when the three copies became one loop (main 220d7d6 against the table), fig2,
//! callgrind instructions (valgrind has no AVX-512, so it runs the AVX2 copy): inclusive
//! `Vm::run_with` of `texshade bench tests/shaders/fig2.tsh --engines vm,lowp
//! --fragments 200000 --inputs precomputed`, AVX2 72,445,039 -> 72,444,782; of
//! `STAGES_PROFILE=fig2:isa:3 benches/stages`, AVX2 32,222,694 both, portable 47.75 M ->
//! 48.99 M (+2.6 %: LLVM now interleaves two SSE vectors per step), while the portable
//! copy's best-of-15 wall clock went from 40.7, 42.9, 41.9 to 44.7, 44.8, 45.2
//! Mfragments/s (3 interleaved rounds). AVX-512, wall clock in the same rounds: 139.6,
//! 173.2, 141.4 -> 140.7, 141.2, 141.2; `texshade bench` (6 interleaved rounds) median
//! ~168 -> ~170 Mfragments/s. The vector copies are the same instructions (ymm / zmm
//! throughout). The iterator form of the old portable loop as `f32`'s `each` counted
//! 0.5 % more, so the counted default stays.

use std::marker::PhantomData;

use super::load::Finish;
use super::{Lane, BATCH};
use crate::ops::{scalar, Cmp};
use crate::value;

/// A vector of f32 lanes with the operations highp needs, each with the meaning of the
/// scalar semantic function of the same name ([`crate::ops::scalar`], [`value::clamp`]),
/// bit for bit.
///
/// # Safety
///
/// A value of an implementor exists only where the CPU runs its instructions: the
/// constructors (`load`, `splat`) are `unsafe` and the caller promises it, so the other
/// methods are safe. `load` and `store` touch lanes `at..at + LANES` of the array, and
/// the caller keeps `at + LANES <= BATCH`.
pub(crate) unsafe trait Lanes: Copy {
    const LANES: usize;
    unsafe fn load(l: &Lane, at: usize) -> Self;
    unsafe fn store(self, l: &mut Lane, at: usize);
    unsafe fn splat(x: f32) -> Self;
    /// `d[at..at + LANES] = f(at)` for every vector of the batch, `at` its first lane:
    /// the lane loop's driver.
    #[inline(always)]
    unsafe fn each(d: &mut Lane, f: impl Fn(usize) -> Self) {
        for j in 0..BATCH / Self::LANES {
            let at = j * Self::LANES;
            f(at).store(d, at);
        }
    }
    fn add(self, b: Self) -> Self;
    fn sub(self, b: Self) -> Self;
    fn mul(self, b: Self) -> Self;
    fn min(self, b: Self) -> Self;
    fn max(self, b: Self) -> Self;
    fn neg(self) -> Self;
    fn abs(self) -> Self;
    /// 1.0 where the comparison holds, else 0.0.
    fn cmp(self, b: Self, c: Cmp) -> Self;
    /// `self` where `m > 0`, else `b`.
    fn select(self, b: Self, m: Self) -> Self;
    /// [`value::clamp`].
    fn clamp(self) -> Self;
}

// SAFETY: plain Rust on one lane: runs everywhere; `load` / `store` index the array.
unsafe impl Lanes for f32 {
    const LANES: usize = 1;
    #[inline(always)]
    unsafe fn load(l: &Lane, at: usize) -> f32 {
        l[at]
    }
    #[inline(always)]
    unsafe fn store(self, l: &mut Lane, at: usize) {
        l[at] = self;
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> f32 {
        x
    }
    #[inline(always)]
    fn add(self, b: f32) -> f32 {
        scalar::add(self, b)
    }
    #[inline(always)]
    fn sub(self, b: f32) -> f32 {
        scalar::sub(self, b)
    }
    #[inline(always)]
    fn mul(self, b: f32) -> f32 {
        scalar::mul(self, b)
    }
    #[inline(always)]
    fn min(self, b: f32) -> f32 {
        scalar::min(self, b)
    }
    #[inline(always)]
    fn max(self, b: f32) -> f32 {
        scalar::max(self, b)
    }
    #[inline(always)]
    fn neg(self) -> f32 {
        scalar::negate(self)
    }
    #[inline(always)]
    fn abs(self) -> f32 {
        scalar::abs(self)
    }
    #[inline(always)]
    fn cmp(self, b: f32, c: Cmp) -> f32 {
        c.eval(self, b)
    }
    #[inline(always)]
    fn select(self, b: f32, m: f32) -> f32 {
        scalar::select(self, b, m)
    }
    #[inline(always)]
    fn clamp(self) -> f32 {
        value::clamp(self)
    }
}

/// What the table's dispatch ([`crate::ScalarOp`]'s `highp`) hands an op's semantic
/// function to: a loop over the lanes.
pub(crate) trait HighpLoop<V> {
    fn run(self, f: impl Fn(V, V, V) -> V);
}

/// One op over a batch: `dst = finish(f(a, b, c))`, `V::LANES` lanes at a time.
pub(crate) struct OpLoop<'a, V> {
    fin: Finish,
    dst: &'a mut Lane,
    src: [&'a Lane; 3],
    isa: PhantomData<V>,
}

impl<'a, V: Lanes> OpLoop<'a, V> {
    /// # Safety
    ///
    /// The CPU runs `V`'s instructions.
    #[inline(always)]
    pub(crate) unsafe fn new(fin: Finish, dst: &'a mut Lane, src: [&'a Lane; 3]) -> Self {
        OpLoop {
            fin,
            dst,
            src,
            isa: PhantomData,
        }
    }
}

impl<V: Lanes> HighpLoop<V> for OpLoop<'_, V> {
    #[inline(always)]
    fn run(self, f: impl Fn(V, V, V) -> V) {
        let [a, b, c] = self.src;
        // SAFETY: `new`'s caller promised `V`'s ISA; `at + V::LANES <= BATCH` because
        // V::LANES divides BATCH (a multiple of 16).
        unsafe {
            finish_lanes::<V>(self.dst, self.fin, |at| {
                f(V::load(a, at), V::load(b, at), V::load(c, at))
            })
        }
    }
}

/// `d[at..] = finish(f(at))` for every vector of lanes, `at` its first lane; the `match`
/// on the finish is outside the loops.
///
/// # Safety
///
/// `V`'s ISA is present.
#[inline(always)]
unsafe fn finish_lanes<V: Lanes>(d: &mut Lane, fin: Finish, f: impl Fn(usize) -> V) {
    const { assert!(BATCH.is_multiple_of(16)) };
    match fin {
        Finish::Raw => {
            V::each(d, f);
        }
        Finish::Clamp => {
            V::each(d, |at| f(at).clamp());
        }
        Finish::Scale(k) => {
            let k = V::splat(k);
            V::each(d, |at| f(at).mul(k).clamp());
        }
    }
}

/// `dst = clamp(src)`: an input's stored value.
///
/// # Safety
///
/// `V`'s ISA is present.
#[inline(always)]
pub(crate) unsafe fn clamp_into<V: Lanes>(dst: &mut Lane, src: &Lane) {
    finish_lanes::<V>(dst, Finish::Clamp, |at| V::load(src, at))
}

/// `dst = fragment_component(src)`: `max(clamp(x), 0)`, the output rule.
///
/// # Safety
///
/// `V`'s ISA is present.
#[inline(always)]
pub(crate) unsafe fn fragment_into<V: Lanes>(dst: &mut Lane, src: &Lane) {
    let zero = V::splat(0.0);
    V::each(dst, |at| V::load(src, at).clamp().max(zero));
}
