//! The lane loops written with explicit x86 vector instructions: 16 lanes (AVX-512F) or
//! 8 lanes (AVX2) per instruction.
//!
//! The lane loop ([`super::lanes`]) and each op's meaning (the table of [`crate::isa`])
//! are written once over [`Lanes`]; this file gives them two more lane vectors. The
//! portable copy runs them on `f32`, the scalar semantic functions, left to the
//! auto-vectoriser; it keeps their meaning but not their cost: the
//! clamp `NaN ? 0 : max(min(x, 1), -1)` became compare, blend, compare-ordered, and, and
//! another blend (about 10 instructions per 8 lanes for `clamp(a * b)`). Here every op
//! is the one instruction whose x86 semantics *are* the scalar definition, and the clamp
//! is three (AVX-512: ordered-compare into a mask, `min`, zero-masked `max`) or four
//! (AVX2: `min`, `max`, ordered-compare, `and`).
//!
//! # Why each instruction is bit-exact with [`crate::ops::scalar`]
//!
//! * `add`, `sub`, `mul` are IEEE single operations (round to nearest, the MXCSR default
//!   Rust never changes); `mad` is a `mul` then an `add`, never an FMA.
//! * [`crate::value::min`] is `a < b ? a : b` and [`crate::value::max`] `a > b ? a : b`:
//!   exactly `minps a, b` / `maxps a, b` (the second operand on NaN or equal zeros).
//! * `neg` flips the sign bit and `abs` clears it, as Rust's `-x` and `f32::abs` do (NaN
//!   payloads included).
//! * Comparisons use the ordered predicates for `<`, `<=`, `>`, `>=`, `==` (false on NaN)
//!   and the unordered one for `!=` (true on NaN), as Rust's operators; true is 1.0.
//! * `clamp(x) = NaN ? +0 : max(min(x, 1), -1)`: `min(x, 1)` and `max(., -1)` in that
//!   operand order are the scalar [`crate::value::clamp`] for every non-NaN `x`, and the
//!   ordered mask turns a NaN lane into +0.
//!
//! # Safety
//!
//! A [`Lanes`] value exists only where its ISA does. The kernels are reached only
//! through the tokens [`Avx2`] and [`Avx512`], which [`Avx2::new`] / [`Avx512::new`]
//! hand out only after runtime detection found the feature, so holding a token proves
//! that the instructions exist.

use std::arch::x86_64::*;

use super::lanes::{self, Lanes, OpLoop};
use super::load::LaneOp;
use super::{Kernels, Lane, Slots, BATCH};
use crate::ops::Cmp;

/// 8 lanes of AVX2 (FMA never used). A value exists only where AVX2 does ([`Lanes`]).
#[derive(Clone, Copy)]
struct F32x8(__m256);

// SAFETY: each method is one or a few AVX instructions, and a value exists only where
// they do: the constructors are reached through an `Avx2` token. (Likewise the `unsafe`
// blocks below: each holds a `Self`, so the instructions exist.)
unsafe impl Lanes for F32x8 {
    const LANES: usize = 8;
    #[inline(always)]
    unsafe fn load(l: &Lane, at: usize) -> Self {
        F32x8(_mm256_loadu_ps(l.as_ptr().add(at)))
    }
    #[inline(always)]
    unsafe fn store(self, l: &mut Lane, at: usize) {
        _mm256_storeu_ps(l.as_mut_ptr().add(at), self.0)
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> Self {
        F32x8(_mm256_set1_ps(x))
    }
    #[inline(always)]
    fn add(self, b: Self) -> Self {
        // SAFETY: `self` exists, so AVX does.
        unsafe { F32x8(_mm256_add_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn sub(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x8(_mm256_sub_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn mul(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x8(_mm256_mul_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn min(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x8(_mm256_min_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn max(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x8(_mm256_max_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn neg(self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x8(_mm256_xor_ps(self.0, _mm256_set1_ps(-0.0))) }
    }
    #[inline(always)]
    fn abs(self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x8(_mm256_andnot_ps(_mm256_set1_ps(-0.0), self.0)) }
    }
    #[inline(always)]
    fn cmp(self, b: Self, c: Cmp) -> Self {
        let (a, b) = (self.0, b.0);
        // SAFETY: as in `add`.
        unsafe {
            let m = match c {
                Cmp::Lt => _mm256_cmp_ps::<_CMP_LT_OQ>(a, b),
                Cmp::Le => _mm256_cmp_ps::<_CMP_LE_OQ>(a, b),
                Cmp::Gt => _mm256_cmp_ps::<_CMP_GT_OQ>(a, b),
                Cmp::Ge => _mm256_cmp_ps::<_CMP_GE_OQ>(a, b),
                Cmp::Eq => _mm256_cmp_ps::<_CMP_EQ_OQ>(a, b),
                Cmp::Ne => _mm256_cmp_ps::<_CMP_NEQ_UQ>(a, b),
            };
            F32x8(_mm256_and_ps(m, _mm256_set1_ps(1.0)))
        }
    }
    #[inline(always)]
    fn select(self, b: Self, m: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe {
            let on = _mm256_cmp_ps::<_CMP_GT_OQ>(m.0, _mm256_setzero_ps());
            F32x8(_mm256_blendv_ps(b.0, self.0, on))
        }
    }
    #[inline(always)]
    fn clamp(self) -> Self {
        let x = self.0;
        // SAFETY: as in `add`.
        unsafe {
            let ordered = _mm256_cmp_ps::<_CMP_ORD_Q>(x, x);
            let c = _mm256_max_ps(_mm256_min_ps(x, _mm256_set1_ps(1.0)), _mm256_set1_ps(-1.0));
            F32x8(_mm256_and_ps(c, ordered))
        }
    }
}

/// 16 lanes of AVX-512F (FMA never used). A value exists only where AVX-512F does.
#[derive(Clone, Copy)]
struct F32x16(__m512);

// SAFETY: each method is one or a few AVX-512F instructions, and a value exists only
// where they do: the constructors are reached through an `Avx512` token.
unsafe impl Lanes for F32x16 {
    const LANES: usize = 16;
    #[inline(always)]
    unsafe fn load(l: &Lane, at: usize) -> Self {
        F32x16(_mm512_loadu_ps(l.as_ptr().add(at)))
    }
    #[inline(always)]
    unsafe fn store(self, l: &mut Lane, at: usize) {
        _mm512_storeu_ps(l.as_mut_ptr().add(at), self.0)
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> Self {
        F32x16(_mm512_set1_ps(x))
    }
    #[inline(always)]
    fn add(self, b: Self) -> Self {
        // SAFETY: `self` exists, so AVX-512F does.
        unsafe { F32x16(_mm512_add_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn sub(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x16(_mm512_sub_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn mul(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x16(_mm512_mul_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn min(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x16(_mm512_min_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn max(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x16(_mm512_max_ps(self.0, b.0)) }
    }
    #[inline(always)]
    fn neg(self) -> Self {
        // Integer xor: the f32 `xor` needs AVX-512DQ.
        // SAFETY: as in `add`.
        unsafe {
            let sign = _mm512_set1_epi32(i32::MIN);
            F32x16(_mm512_castsi512_ps(_mm512_xor_si512(
                _mm512_castps_si512(self.0),
                sign,
            )))
        }
    }
    #[inline(always)]
    fn abs(self) -> Self {
        // SAFETY: as in `add`.
        unsafe { F32x16(_mm512_abs_ps(self.0)) }
    }
    #[inline(always)]
    fn cmp(self, b: Self, c: Cmp) -> Self {
        let (a, b) = (self.0, b.0);
        // SAFETY: as in `add`.
        unsafe {
            let k = match c {
                Cmp::Lt => _mm512_cmp_ps_mask::<_CMP_LT_OQ>(a, b),
                Cmp::Le => _mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, b),
                Cmp::Gt => _mm512_cmp_ps_mask::<_CMP_GT_OQ>(a, b),
                Cmp::Ge => _mm512_cmp_ps_mask::<_CMP_GE_OQ>(a, b),
                Cmp::Eq => _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(a, b),
                Cmp::Ne => _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(a, b),
            };
            F32x16(_mm512_maskz_mov_ps(k, _mm512_set1_ps(1.0)))
        }
    }
    #[inline(always)]
    fn select(self, b: Self, m: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe {
            let on = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(m.0, _mm512_setzero_ps());
            F32x16(_mm512_mask_blend_ps(on, b.0, self.0))
        }
    }
    #[inline(always)]
    fn clamp(self) -> Self {
        let x = self.0;
        // SAFETY: as in `add`.
        unsafe {
            let ordered = _mm512_cmp_ps_mask::<_CMP_ORD_Q>(x, x);
            let low = _mm512_min_ps(x, _mm512_set1_ps(1.0));
            F32x16(_mm512_maskz_max_ps(ordered, low, _mm512_set1_ps(-1.0)))
        }
    }
}

/// One op over all lanes, the op's semantic function from the table on `V`'s
/// instructions. The slots are addressed without the portable loop's checks (the split,
/// the range tests): they were about 60 instructions per op, more than the 48 of a
/// 16-lane `clamp(a * b)` over a batch.
///
/// # Safety
///
/// `V`'s ISA is present; the op's destination is not [`super::ZERO`] and none of its
/// sources, and every slot it names is below `slots.len()`.
#[inline(always)]
unsafe fn exec<V: Lanes>(op: &LaneOp, slots: &mut Slots) {
    // One `Aligned<Lane>` is one `Lane` and no padding (asserted below), so slot `s` is
    // at `base + s`; every reference comes from the one `&mut` borrow, the destination's
    // is the only mutable one and no source is the destination.
    let base = slots.as_mut_ptr().cast::<Lane>();
    let src = |s: u32| &*base.add(s as usize);
    let dst = &mut *base.add(op.dst as usize);
    let src = [src(op.src[0]), src(op.src[1]), src(op.src[2])];
    op.op.highp::<V, _>(OpLoop::new(op.finish, dst, src));
}

const _: () = assert!(std::mem::size_of::<super::Aligned<Lane>>() == std::mem::size_of::<Lane>());

/// Proof that this CPU runs AVX2: the AVX2 lane kernels.
#[derive(Clone, Copy, Debug)]
pub(super) struct Avx2(());

/// Proof that this CPU runs AVX-512F: the AVX-512 lane kernels.
#[derive(Clone, Copy, Debug)]
pub(super) struct Avx512(());

impl Avx2 {
    pub(super) fn new() -> Option<Avx2> {
        std::arch::is_x86_feature_detected!("avx2").then_some(Avx2(()))
    }
}

impl Avx512 {
    pub(super) fn new() -> Option<Avx512> {
        std::arch::is_x86_feature_detected!("avx512f").then_some(Avx512(()))
    }
}

/// The output rule of lane `i` of `lanes` (the fragment colour's components), for the
/// lanes past the vector part of a partial batch.
#[inline(always)]
fn rgba_tail(lanes: [&Lane; 4], out: &mut [[f32; 4]], from: usize) {
    for (i, px) in out.iter_mut().enumerate().take(BATCH).skip(from) {
        for (x, l) in px.iter_mut().zip(lanes) {
            *x = crate::value::max(crate::value::clamp(l[i]), 0.0);
        }
    }
}

/// [`Kernels::store_rgba`] on AVX2: eight pixels from four 8-lane vectors (the output rule
/// on each, `clamp` then `max` with +0 as [`lanes::fragment_into`] computes it), transposed
/// in registers (two unpacks, two shuffles and two lane permutes per pair of pixels; the
/// moves copy bits, so the values are the rule's) into four stores.
///
/// # Safety
///
/// The CPU has AVX2.
#[inline(always)]
unsafe fn store_rgba_avx2(lanes: [&Lane; 4], out: &mut [[f32; 4]]) {
    let n = out.len().min(BATCH) / 8 * 8;
    let zero = F32x8::splat(0.0);
    // No closures here: they would be compiled without the caller's target features
    // (as calls, not instructions).
    for j in (0..n).step_by(8) {
        let r = F32x8::load(lanes[0], j).clamp().max(zero).0;
        let g = F32x8::load(lanes[1], j).clamp().max(zero).0;
        let b = F32x8::load(lanes[2], j).clamp().max(zero).0;
        let a = F32x8::load(lanes[3], j).clamp().max(zero).0;
        let (t0, t1) = (_mm256_unpacklo_ps(r, g), _mm256_unpackhi_ps(r, g));
        let (t2, t3) = (_mm256_unpacklo_ps(b, a), _mm256_unpackhi_ps(b, a));
        // Pixels (0, 4), (1, 5), (2, 6), (3, 7) in the two halves.
        let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
        let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
        let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
        let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
        // SAFETY: pixels j..j + 8 are in `out` (j + 8 <= n), 32 floats from `at`.
        let at = out.as_mut_ptr().add(j).cast::<f32>();
        _mm256_storeu_ps(at, _mm256_permute2f128_ps::<0x20>(u0, u1));
        _mm256_storeu_ps(at.add(8), _mm256_permute2f128_ps::<0x20>(u2, u3));
        _mm256_storeu_ps(at.add(16), _mm256_permute2f128_ps::<0x31>(u0, u1));
        _mm256_storeu_ps(at.add(24), _mm256_permute2f128_ps::<0x31>(u2, u3));
    }
    rgba_tail(lanes, out, n);
}

/// [`Kernels::store_rgba`] on AVX-512F: as [`store_rgba_avx2`], sixteen pixels at a time
/// (the 128-bit lanes then regrouped by two rounds of `vshuff32x4`).
///
/// # Safety
///
/// The CPU has AVX-512F.
#[inline(always)]
unsafe fn store_rgba_avx512(lanes: [&Lane; 4], out: &mut [[f32; 4]]) {
    let n = out.len().min(BATCH) / 16 * 16;
    let zero = F32x16::splat(0.0);
    // No closures here: they would be compiled without the caller's target features
    // (as calls, not instructions).
    for j in (0..n).step_by(16) {
        let r = F32x16::load(lanes[0], j).clamp().max(zero).0;
        let g = F32x16::load(lanes[1], j).clamp().max(zero).0;
        let b = F32x16::load(lanes[2], j).clamp().max(zero).0;
        let a = F32x16::load(lanes[3], j).clamp().max(zero).0;
        let (t0, t1) = (_mm512_unpacklo_ps(r, g), _mm512_unpackhi_ps(r, g));
        let (t2, t3) = (_mm512_unpacklo_ps(b, a), _mm512_unpackhi_ps(b, a));
        // u0 holds pixels 0, 4, 8, 12 in its four 128-bit lanes; u1 1, 5, 9, 13; ...
        let u0 = _mm512_shuffle_ps::<0x44>(t0, t2);
        let u1 = _mm512_shuffle_ps::<0xEE>(t0, t2);
        let u2 = _mm512_shuffle_ps::<0x44>(t1, t3);
        let u3 = _mm512_shuffle_ps::<0xEE>(t1, t3);
        // (0, 4, 1, 5), (2, 6, 3, 7), (8, 12, 9, 13), (10, 14, 11, 15).
        let p = _mm512_shuffle_f32x4::<0x44>(u0, u1);
        let q = _mm512_shuffle_f32x4::<0x44>(u2, u3);
        let r = _mm512_shuffle_f32x4::<0xEE>(u0, u1);
        let s = _mm512_shuffle_f32x4::<0xEE>(u2, u3);
        // SAFETY: pixels j..j + 16 are in `out` (j + 16 <= n), 64 floats from `at`.
        let at = out.as_mut_ptr().add(j).cast::<f32>();
        _mm512_storeu_ps(at, _mm512_shuffle_f32x4::<0x88>(p, q));
        _mm512_storeu_ps(at.add(16), _mm512_shuffle_f32x4::<0xDD>(p, q));
        _mm512_storeu_ps(at.add(32), _mm512_shuffle_f32x4::<0x88>(r, s));
        _mm512_storeu_ps(at.add(48), _mm512_shuffle_f32x4::<0xDD>(r, s));
    }
    rgba_tail(lanes, out, n);
}

impl Kernels for Avx2 {
    #[inline(always)]
    unsafe fn exec(self, op: &LaneOp, slots: &mut Slots) {
        // SAFETY: an `Avx2` exists only where AVX2 was detected; the caller keeps the
        // slot conditions.
        exec::<F32x8>(op, slots)
    }
    #[inline(always)]
    fn clamp_into(self, dst: &mut Lane, src: &Lane) {
        // SAFETY: as above.
        unsafe { lanes::clamp_into::<F32x8>(dst, src) }
    }
    #[inline(always)]
    fn fragment_into(self, dst: &mut Lane, src: &Lane) {
        // SAFETY: as above.
        unsafe { lanes::fragment_into::<F32x8>(dst, src) }
    }
    #[inline(always)]
    fn store_rgba(self, lanes: [&Lane; 4], out: &mut [[f32; 4]], _tmp: &mut super::Lanes4) {
        // SAFETY: as above.
        unsafe { store_rgba_avx2(lanes, out) }
    }
}

impl Kernels for Avx512 {
    #[inline(always)]
    unsafe fn exec(self, op: &LaneOp, slots: &mut Slots) {
        // SAFETY: an `Avx512` exists only where AVX-512F was detected; the caller keeps
        // the slot conditions.
        exec::<F32x16>(op, slots)
    }
    #[inline(always)]
    fn clamp_into(self, dst: &mut Lane, src: &Lane) {
        // SAFETY: as above.
        unsafe { lanes::clamp_into::<F32x16>(dst, src) }
    }
    #[inline(always)]
    fn fragment_into(self, dst: &mut Lane, src: &Lane) {
        // SAFETY: as above.
        unsafe { lanes::fragment_into::<F32x16>(dst, src) }
    }
    #[inline(always)]
    fn store_rgba(self, lanes: [&Lane; 4], out: &mut [[f32; 4]], _tmp: &mut super::Lanes4) {
        // SAFETY: as above.
        unsafe { store_rgba_avx512(lanes, out) }
    }
}

#[cfg(test)]
// The tests index several lane arrays by lane.
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::super::load::Finish;
    use super::super::load::Slot;
    use super::super::{Aligned, Scalar, BATCH};
    use super::*;
    use crate::ops::ScalarOp;

    /// Values where the vector and scalar definitions could part: NaN (both signs),
    /// infinities, signed zeros, subnormals, the clamp bounds and their neighbours.
    const SPECIAL: [f32; 16] = [
        f32::NAN,
        -f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        0.0,
        -0.0,
        1e-40,
        -1e-40,
        1.0,
        -1.0,
        1.0000001,
        -1.0000001,
        0.99999994,
        0.5,
        -0.75,
        3.0e38,
    ];

    /// Slots 1..=3 hold every (a, b, c) triple of specials across the lanes of several
    /// batches (lane `i` of batch `k` takes triple `k * BATCH + i`).
    fn slots(batch: usize) -> Vec<Aligned<Lane>> {
        let mut s = vec![Aligned([0.0; BATCH]); 5];
        let n = SPECIAL.len();
        for i in 0..BATCH {
            let t = batch * BATCH + i;
            s[1][i] = SPECIAL[t % n];
            s[2][i] = SPECIAL[(t / n) % n];
            s[3][i] = SPECIAL[(t / (n * n)) % n];
        }
        s
    }

    fn check(kernels: impl Kernels, name: &str) {
        let n = SPECIAL.len();
        let batches = (n * n * n).div_ceil(BATCH);
        let finishes = [
            Finish::Raw,
            Finish::Clamp,
            Finish::Scale(2.0),
            Finish::Scale(256.0),
            Finish::Scale(1.0 / 256.0),
        ];
        for batch in 0..batches {
            for op in ScalarOp::ALL {
                for fin in finishes {
                    let lane_op = LaneOp {
                        op,
                        finish: fin,
                        dst: 4 as Slot,
                        src: [1, 2, 3],
                    };
                    let mut want = slots(batch);
                    let mut got = slots(batch);
                    // SAFETY: slot 4 is neither ZERO nor a source; all five exist.
                    unsafe {
                        Scalar.exec(&lane_op, &mut want);
                        kernels.exec(&lane_op, &mut got);
                    }
                    for i in 0..BATCH {
                        assert_eq!(
                            got[4][i].to_bits(),
                            want[4][i].to_bits(),
                            "{name} {op:?} {fin:?} on {:?}",
                            (want[1][i], want[2][i], want[3][i])
                        );
                    }
                }
            }
            let src = slots(batch);
            let (mut want, mut got) = ([0.0; BATCH], [0.0; BATCH]);
            Scalar.clamp_into(&mut want, &src[1]);
            kernels.clamp_into(&mut got, &src[1]);
            assert_eq!(
                got.map(f32::to_bits),
                want.map(f32::to_bits),
                "{name} clamp"
            );
            Scalar.fragment_into(&mut want, &src[1]);
            kernels.fragment_into(&mut got, &src[1]);
            assert_eq!(
                got.map(f32::to_bits),
                want.map(f32::to_bits),
                "{name} output"
            );
            // The interleaving store, on full and partial batches: four different
            // component arrays (slot 4 reversed, so no two components agree by layout).
            let mut rev = [0.0; BATCH];
            for i in 0..BATCH {
                rev[i] = src[1][BATCH - 1 - i];
            }
            let lanes = [&src[1].0, &src[2].0, &src[3].0, &rev];
            for len in [BATCH, BATCH - 1, BATCH - 9, 17, 3, 0] {
                let mut tmp = [[0.0; BATCH]; 4];
                let mut want = vec![[7.0f32; 4]; len];
                let mut got = vec![[7.0f32; 4]; len];
                Scalar.store_rgba(lanes, &mut want, &mut tmp);
                kernels.store_rgba(lanes, &mut got, &mut tmp);
                let bits = |v: &Vec<[f32; 4]>| -> Vec<[u32; 4]> {
                    v.iter().map(|p| p.map(f32::to_bits)).collect()
                };
                assert_eq!(bits(&got), bits(&want), "{name} store_rgba of {len}");
            }
        }
    }

    #[test]
    fn the_vector_kernels_give_the_scalar_bits_on_every_special_triple() {
        if let Some(k) = Avx2::new() {
            check(k, "avx2");
        }
        if let Some(k) = Avx512::new() {
            check(k, "avx512");
        }
    }
}
