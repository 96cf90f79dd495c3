//! lowp: the batched executor in 16-bit fixed point.
//!
//! It runs the same [`Loaded`] program as the highp [`super::Vm`], with every slot a lane
//! array of `i16` in **Q2.13** (value = integer / 2^13, range [-4, 4), one ulp
//! `u = 2^-13`). Finished values live in [-1, 1] (integers -8192..=8192); the two extra
//! integer bits are headroom for the raw intermediates of scalarised `dot3`/`dot4`/`lerp`
//! (partial sums up to 3 in magnitude, `1 - t` up to 2). Inside an op everything is
//! computed in `i32` at Q.26 (the exact product of two Q.13 values), so the shift state
//! never needs storage headroom: `x * 2^s` followed by the clamp is one rounding right
//! shift by `13 - s` (5..=21 bits) and a clamp to [-8192, 8192]. No i16 operands can
//! overflow the i32: |a*b + (c << 13)| <= 2^30 + 2^28, |(a + b) << 13| <= 2^29.
//!
//! Inputs are converted at fetch: clamped exactly as highp clamps them, then rounded to
//! the nearest multiple of `u` (ties to even). The fragment colour is converted back
//! exactly (`x / 2^13`) and goes through the same [0, 1] output rule as highp.
//!
//! # Error bound (against the highp result), per op
//!
//! Write `e_x` for a bound on |lowp(x) - highp(x)| and `M_x` for a bound on |highp(x)|.
//!
//! * An input or param: `e = u/2` (clamp, then round to nearest). A constant `c`: the
//!   exact |round(c) - c| (0 for 1, 0.5, -0.5, ...).
//! * The exact real result of the op on the lowp operands (lowp computes it exactly in
//!   Q.26) differs from the same op on the highp operands by at most `P`:
//!   add/sub `e_a + e_b`; mul `M_a e_b + M_b e_a + e_a e_b`; mad that plus `e_c`;
//!   neg/abs/mov `e_a`; min/max `max(e_a, e_b)` (both are 1-Lipschitz).
//! * highp rounds its f32 result: at most `rho = 2^-24 R` per rounding for a raw result
//!   of magnitude at most `R` (one rounding, two for mad; neg/abs/min/max/mov are exact),
//!   plus `2^-140` for subnormal underflow.
//! * The shift by `s` multiplies the accumulated error by `2^s` (the f32 multiply by
//!   `2^s` is exact); lowp then rounds once to the Q.13 grid, adding at most `u/2`
//!   (none when the op's result is already on the grid: add/sub/neg/abs/min/max/mov with
//!   `s >= 0`). The clamp is 1-Lipschitz, so it does not increase the error, and two
//!   clamped values differ by at most 2.
//!
//! So a finishing op gives `e = min(2, 2^s (P + rho) + round)`, a raw one
//! `e = P + rho + round` (with no shift; its stored magnitude must stay below 4, which
//! [`Tracked::fits_raw`] checks). The output rule `max(clamp(x), 0)` is 1-Lipschitz.
//! Comparisons and `select` are discontinuous: a rounding error can flip them, so
//! [`Tracked::of_op`] gives them only the trivial bound (a flipped result), and the
//! compiler's eligibility check refuses them. Dependent texture lookups are refused for
//! the same reason (a texture is not Lipschitz), and depths (unbounded) have no Q2.13 form.
//!
//! # Performance
//!
//! Every op is one branch-free loop over [`BATCH`] lanes; the finish (rounding shift,
//! clamp) is decided once per op at construction. Ops whose result is on the grid with a
//! shift `>= 0` (add, sub, neg, abs, min, max, mov, comparisons, select) run entirely in
//! i16 (saturating ops), 16 lanes per AVX2 instruction; the rest widen to i32. Muls have
//! two i16 kernels with the i32 path's exact results: at shift 0 with both operands known
//! finished (in [-1, 1], tracked through the program at load) one `pmulhrsw` of `4a` and
//! `b` (`mul_q13`, proof there), otherwise `pmulhw` + `pmullw` (`mul_narrow`). The
//! batch loop has an AVX2 copy chosen at run time, as highp does, which calls those
//! kernels and an interleaving store of the colour, and an AVX-512BW copy (32 lanes; end
//! of this doc); the program is [`compact`]ed first.
//!
//! Inputs come through the fixed-point methods of [`BatchInputs`] (`sample_q`, `light_q`,
//! ...): a source that holds or computes Q2.13 directly skips the f32 values and their
//! conversion; the defaults convert. The output rule is a clamp in i16 and one exact
//! conversion per component.
//!
//! Measured on Figure 2, one thread, `texshade bench` (procedural inputs, AVX2; the
//! bench's inputs compiled for AVX2 like the VM loops), instructions per fragment counted
//! with callgrind at 2^16 fragments, the whole run including the input callbacks:
//!
//! | run | inputs | engine | total |
//! | --- | --- | --- | --- |
//! | highp VM, inputs SSE2 (before) | 48 | 77 | 125 |
//! | lowp, f32 inputs converted in the engine (before) | 48 | 84 | 132 |
//! | highp VM, inputs AVX2 | 24 | 77 | 101 |
//! | lowp, fixed-point inputs, i16 kernels | 36 | 38 | 74 |
//!
//! Wall clock, `texshade bench tests/shaders/fig2.tsh --engines vm,lowp --fragments
//! 1048576 --threads 1`, 16 runs on the shared 2-core machine (load average 4.8): highp
//! 83 Mfragments/s median (best 93), lowp 104 (best 115), lowp/vm 1.28x median per run
//! (0.8x-2.1x: the machine is noisy); at `--fragments 8388608`, 8 runs (load 4.4), 1.35x
//! median (highp 89, lowp 124 Mfragments/s median). With constant inputs (`tests/lowp.rs`, best of 16
//! interleaved runs) highp 5.7 ns/fragment, lowp 3.4 (1.67x).
//!
//! The engine part is half the VM's; what is left is dominated by the f32 procedural
//! texture and its conversion (the bench's textures are f32 functions of f32
//! coordinates): with inputs that arrive in fixed point lowp gains more.
//!
//! Since `texshade bench` times one thread by its CPU time, best of 5 interleaved rounds
//! (load average ~10 on the 2 cores), 5 runs each of `texshade bench
//! tests/shaders/fig2.tsh --engines vm,lowp --fragments 1048576 --json [--inputs
//! precomputed]` (release):
//!
//! | inputs | highp VM | lowp | lowp/vm (median of the runs' ratios) |
//! | --- | --- | --- | --- |
//! | live (procedural, computed in the timed region) | 53-65 | 68-82 | 1.31x (1.26-1.39) |
//! | precomputed (recorded, replayed from a 4096-fragment window) | 53-72 | 108-151 | 2.06x (2.00-2.10) |
//!
//! So the engine is twice as fast as highp; with live procedural inputs the inputs'
//! own f32 arithmetic and its conversion to Q2.13 (36 instructions per fragment against
//! highp's 24) hold the whole run at 1.3x.
//!
//! The table above is against the compiler-vectorised AVX2 highp loop. Since highp has
//! explicit AVX-512F kernels ([`super`]'s module doc) and lowp does not, the same
//! commands, two runs each at load average ~2 (highp / lowp Mfragments/s): precomputed
//! 85.8 / 98.7 and 98.3 / 141.0 (lowp/vm 1.15x, 1.43x), live 87.2 / 71.4 and 96.0 / 84.4
//! (0.82x, 0.88x: lowp is now the slower engine with procedural inputs).
//!
//! So the batch loop now has an AVX-512BW copy (`avx512`, chosen when the CPU has
//! AVX-512F and AVX-512BW): the narrow ops (saturating add/sub/neg/abs, min/max,
//! comparisons, select, with their clamp and left shift), `mul_q13` and `mul_narrow` run
//! 32 i16 lanes per instruction; the wide i32 ops and the colour store keep the AVX2
//! copy's code (per op fallback). [`quantize_lanes`], the default fixed-point input
//! conversion, has an AVX-512 kernel too, picked at run time. Every kernel is tested
//! bit for bit against the portable one on special values (`avx512`'s tests), and the
//! whole loop against the portable and the AVX2 copies. The same commands, release,
//! load average ~3-4, 8 runs of each binary interleaved (before: the AVX2 copy, commit
//! 9609a4b; after: this), lowp/vm median of the runs' ratios (range), lowp Mfragments/s
//! median:
//!
//! | inputs | before | after |
//! | --- | --- | --- |
//! | live | 0.92x (0.78-1.06), 84 | 0.90x (0.84-1.07), 85 |
//! | precomputed | 1.15x (1.06-1.46), 117 | 1.42x (1.34-1.70), 140 |
//!
//! (13 further runs of the new binary alone: 0.96x live, 1.45x precomputed.) So the
//! engine itself gained ~20 %, and with live inputs nothing measurable: there the bench's
//! procedural inputs (`src/cli/bench.rs`: f32 functions, quantized per lane for lowp,
//! compiled for AVX2 for both engines) are most of the time; they are outside this
//! engine and were left as they are.

use std::ops::Range;

// The AVX-512BW kernels (32 i16 lanes), each bit-exact with its portable definition.
#[cfg(target_arch = "x86_64")]
mod avx512;

use super::load::{compact, CoordSlots, Fetch, Finish, LaneOp, Loaded, ZERO};
use super::{load, BatchInputs, Lanes4, BATCH};
use crate::bytecode::Bytecode;
use crate::ops::{Cmp, ScalarOp};
use crate::value::Shift;

/// Fractional bits of the storage format.
pub const FRAC_BITS: u32 = 13;

/// 1.0 in Q2.13.
pub const ONE: i16 = 1 << FRAC_BITS;

/// One ulp of the format: 2^-13.
pub const ULP: f64 = 1.0 / ONE as f64;

/// One value per fragment of a batch, in Q2.13.
pub type QLane = [i16; BATCH];

/// A batch's worth of Q2.13 4-vectors, one lane per component.
pub type QLanes4 = [QLane; 4];

/// The largest magnitude a raw (unclamped) intermediate may have: i16::MAX in Q2.13.
pub const RAW_LIMIT: f64 = i16::MAX as f64 / ONE as f64;

/// Nearest Q2.13 value of a colour component, after the highp clamp (ties to even).
#[inline(always)]
pub fn quantize(x: f32) -> i16 {
    // `clamp(x) * 2^13` is `x * 2^13` clamped to [-2^13, 2^13] (the scaling is exact,
    // overflow goes to an infinity that clamps the same way), written as the two
    // comparisons `minps`/`maxps` compute, and NaN (whatever they made of it) to 0:
    // three vector instructions even without SSE4.1.
    const LIM: f32 = ONE as f32;
    let t = x * LIM;
    let t = if t < LIM { t } else { LIM };
    let t = if t > -LIM { t } else { -LIM };
    let t = if x.is_nan() { 0.0 } else { t };
    // Adding 1.5 * 2^23 leaves the rounded integer in the low mantissa bits: exact
    // round-to-nearest-even for |t| <= 2^22, and only integer work after it.
    const MAGIC: f32 = 12_582_912.0;
    let y = t + MAGIC;
    (y.to_bits() as i32 - MAGIC.to_bits() as i32) as i16
}

/// [`quantize`] lane by lane: the default of the fixed-point input methods.
#[inline(always)]
pub fn quantize_lanes(src: &super::Lanes4, dst: &mut QLanes4) {
    #[cfg(target_arch = "x86_64")]
    if avx512::available() {
        for (d, s) in dst.iter_mut().zip(src) {
            // SAFETY: the CPU has AVX-512F and AVX-512BW.
            unsafe { avx512::quantize_lane(s, d) };
        }
        return;
    }
    for (d, s) in dst.iter_mut().zip(src) {
        quantize_lane(s, d);
    }
}

/// Every lane of `out` set to the [`quantize`]d `v`.
pub fn broadcast_q(v: [f32; 4], out: &mut QLanes4) {
    for (lane, x) in out.iter_mut().zip(v) {
        *lane = [quantize(x); BATCH];
    }
}

/// Nearest Q2.13 value of any f32 (a constant), saturating at the ends of the format;
/// NaN gives 0.
pub fn quantize_wide(x: f32) -> i16 {
    if x.is_nan() {
        return 0;
    }
    let y = (x as f64 * ONE as f64).round_ties_even();
    y.clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

/// The value of a Q2.13 integer, exactly.
#[inline(always)]
pub fn dequantize(q: i16) -> f32 {
    q as f32 * (1.0 / ONE as f32)
}

// ---------------------------------------------------------------- the error bound

/// What the bound analysis knows about one value: `|highp| <= mag` and
/// `|lowp - highp| <= err`. Computed in f64; every step rounds the other way only in
/// the last bits, far below the terms it adds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracked {
    pub mag: f64,
    pub err: f64,
}

const F32_ROUND: f64 = 1.0 / (1u64 << 24) as f64;
const UNDERFLOW: f64 = 7.174648137343064e-43; // 2^-140

impl Tracked {
    /// The zero of an absent component: exact.
    pub const ZERO: Tracked = Tracked { mag: 0.0, err: 0.0 };

    /// A colour input or a param: clamped to [-1, 1], rounded to nearest.
    pub const INPUT: Tracked = Tracked {
        mag: 1.0,
        err: ULP / 2.0,
    };

    /// A constant preloaded as [`quantize_wide`] does it.
    pub fn constant(c: f32) -> Tracked {
        if !c.is_finite() {
            return Tracked {
                mag: f64::INFINITY,
                err: f64::INFINITY,
            };
        }
        let q = quantize_wide(c) as f64 * ULP;
        Tracked {
            mag: (c as f64).abs(),
            err: (q - c as f64).abs(),
        }
    }

    /// Whether a raw intermediate with this bound is stored without saturating.
    pub fn fits_raw(self) -> bool {
        self.mag + self.err < RAW_LIMIT
    }

    /// The bound of `op` on operands bounded by `args` (the first `op.arity()` are read),
    /// finished under `shift` (`None`: a raw intermediate). See the module doc.
    pub fn of_op(op: ScalarOp, shift: Option<Shift>, args: [Tracked; 3]) -> Tracked {
        let [a, b, c] = args;
        // (P, R, highp roundings, lowp result on the Q.13 grid before the shift)
        let (p, r, roundings, on_grid) = match op {
            ScalarOp::Add | ScalarOp::Sub => (a.err + b.err, a.mag + b.mag, 1.0, true),
            ScalarOp::Mul => (
                a.mag * b.err + b.mag * a.err + a.err * b.err,
                a.mag * b.mag,
                1.0,
                false,
            ),
            ScalarOp::Mad => (
                a.mag * b.err + b.mag * a.err + a.err * b.err + c.err,
                a.mag * b.mag + c.mag,
                2.0,
                false,
            ),
            ScalarOp::Neg | ScalarOp::Abs | ScalarOp::Mov => (a.err, a.mag, 0.0, true),
            ScalarOp::Min | ScalarOp::Max => (a.err.max(b.err), a.mag.max(b.mag), 0.0, true),
            // Discontinuous: any error may flip the result (0 <-> 1, or a <-> b).
            ScalarOp::Cmp(_) => (
                if a.err > 0.0 || b.err > 0.0 { 1.0 } else { 0.0 },
                1.0,
                0.0,
                true,
            ),
            ScalarOp::Select => {
                let flip = if c.err > 0.0 { a.mag + b.mag } else { 0.0 };
                (a.err.max(b.err) + flip, a.mag.max(b.mag), 0.0, true)
            }
        };
        let rho = roundings * (r * F32_ROUND + UNDERFLOW);
        match shift {
            None => {
                let round = if on_grid { 0.0 } else { ULP / 2.0 };
                Tracked {
                    mag: r,
                    err: p + rho + round,
                }
            }
            Some(s) => {
                let f = s.factor() as f64;
                let round = if on_grid && s.get() >= 0 {
                    0.0
                } else {
                    ULP / 2.0
                };
                Tracked {
                    mag: (r * f).min(1.0),
                    err: (f * (p + rho) + round).min(2.0),
                }
            }
        }
    }
}

// ---------------------------------------------------------------- the engine

/// One lane op with its finish decided: the Q.26 result is shifted right by `k` with
/// rounding and clamped to `lo..=hi`.
#[derive(Clone, Copy, Debug)]
struct QOp {
    op: ScalarOp,
    dst: u32,
    src: [u32; 3],
    k: u32,
    lo: i32,
    hi: i32,
    /// The op's result is on the Q.13 grid and the shift is `>= 0`: it runs in i16
    /// (saturating op, clamp to `lo >> s..=hi >> s`, shift left by `s`), 16 lanes per
    /// AVX2 instruction instead of 8, with the same result as the i32 path.
    narrow: bool,
    /// A finishing `mul` with `k <= 15`: runs in i16 from the high and low halves of the
    /// product ([`mul_narrow`]), the same result as the i32 path.
    narrow_mul: bool,
    /// A `mul` finished at shift 0 whose operands are both finished values (in [-1, 1]:
    /// [`LowpVm::from_loaded`] tracks it through the program): one `pmulhrsw` ([`mul_q13`]).
    mul_q13: bool,
}

impl QOp {
    fn new(op: &LaneOp) -> QOp {
        let (k, lo, hi) = match op.finish {
            Finish::Raw => (FRAC_BITS, i16::MIN as i32, i16::MAX as i32),
            Finish::Clamp => (FRAC_BITS, -(ONE as i32), ONE as i32),
            Finish::Scale(f) => {
                // The factor is 2^s; read s from the exponent (defensively clamped).
                let s = ((f.to_bits() >> 23) & 0xff) as i32 - 127;
                let s = s.clamp(Shift::MIN as i32, Shift::MAX as i32);
                ((FRAC_BITS as i32 - s) as u32, -(ONE as i32), ONE as i32)
            }
        };
        let on_grid = !matches!(op.op, ScalarOp::Mul | ScalarOp::Mad);
        QOp {
            op: op.op,
            dst: op.dst,
            src: op.src,
            k,
            lo,
            hi,
            narrow: on_grid && k <= FRAC_BITS,
            narrow_mul: op.op == ScalarOp::Mul && op.finish != Finish::Raw && k <= 15,
            mul_q13: false,
        }
    }
}

#[derive(Clone, Debug)]
struct QStage {
    ops: Vec<QOp>,
}

/// A loaded program in lowp, ready to run on any number of fragments.
#[derive(Clone, Debug)]
pub struct LowpVm {
    loaded: Loaded,
    stages: Vec<QStage>,
    /// Run the copy of the batch loop compiled for AVX2 (16 lanes of i16 per instruction).
    avx2: bool,
    /// Run the copy compiled for AVX-512BW (32 lanes of i16 per instruction; its own
    /// kernels where it has them, the AVX2 ones elsewhere). Implies `avx2`.
    avx512: bool,
}

/// The fetch buffers of one batch loop: coordinates (f32, as samplers take them), an f32
/// input (a depth) and a fixed-point one.
struct Bufs {
    coords: Lanes4,
    tmp: Lanes4,
    qtmp: QLanes4,
}

/// Per-thread working memory: one Q2.13 lane array per slot.
pub struct LowpScratch {
    slots: Vec<QLane>,
}

impl LowpVm {
    pub fn new(bc: &Bytecode) -> LowpVm {
        LowpVm::from_loaded(load(bc))
    }

    /// Run a loaded program: [`compact`]ed here (raw moves and dead ops dropped, slots
    /// reused, inputs at equal coordinates adjacent), which changes no value in lowp either
    /// (a raw move copies exactly).
    pub fn from_loaded(loaded: Loaded) -> LowpVm {
        let loaded = compact(&loaded);
        let n = loaded.slot_count;
        // Which slots hold a finished value (in [-ONE, ONE]) at each point of the batch,
        // walking it in the order it runs: the zero slot, constants in range and params
        // (never written by the program), every input (quantized: clamped), and the
        // result of every op with a clamp. A raw result, or a slot not yet written in the
        // batch, is not known to be.
        let mut finished = vec![false; n.max(1)];
        finished[ZERO as usize] = true;
        for &(s, v) in &loaded.consts {
            if let Some(f) = finished.get_mut(s as usize) {
                *f = (-(ONE as i32)..=ONE as i32).contains(&(quantize_wide(v) as i32));
            }
        }
        for &(s, _, _) in &loaded.params {
            if let Some(f) = finished.get_mut(s as usize) {
                *f = true;
            }
        }
        let mut stages = Vec::with_capacity(loaded.stages.len());
        for st in &loaded.stages {
            for s in st.inputs.iter().flat_map(|i| i.slots.iter().flatten()) {
                if let Some(f) = finished.get_mut(*s as usize) {
                    *f = true;
                }
            }
            let mut ops = Vec::with_capacity(st.ops.len());
            // Ops writing nowhere have no effect; a source out of range or equal to the
            // destination (neither comes out of `compact`) reads zero.
            for op in st
                .ops
                .iter()
                .filter(|op| op.dst != ZERO && (op.dst as usize) < n)
            {
                let mut q = QOp::new(op);
                for s in &mut q.src {
                    if *s == q.dst || *s as usize >= n {
                        *s = ZERO;
                    }
                }
                let fin = |s: u32| finished.get(s as usize).copied().unwrap_or(false);
                q.mul_q13 = q.op == ScalarOp::Mul
                    && q.k == FRAC_BITS
                    && q.lo == -(ONE as i32)
                    && fin(q.src[0])
                    && fin(q.src[1]);
                finished[q.dst as usize] = op.finish != Finish::Raw;
                ops.push(q);
            }
            stages.push(QStage { ops });
        }
        #[cfg(target_arch = "x86_64")]
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let avx2 = false;
        #[cfg(target_arch = "x86_64")]
        let avx512 = avx2 && avx512::available();
        #[cfg(not(target_arch = "x86_64"))]
        let avx512 = false;
        LowpVm {
            loaded,
            stages,
            avx2,
            avx512,
        }
    }

    pub fn loaded(&self) -> &Loaded {
        &self.loaded
    }

    /// Working memory for one thread, with constants and params in place.
    pub fn scratch(&self, inputs: &dyn BatchInputs) -> LowpScratch {
        let mut slots = vec![[0; BATCH]; self.loaded.slot_count.max(1)];
        for &(s, v) in &self.loaded.consts {
            if let Some(slot) = slots.get_mut(s as usize) {
                *slot = [quantize_wide(v); BATCH];
            }
        }
        for &(s, p, c) in &self.loaded.params {
            if let Some(slot) = slots.get_mut(s as usize) {
                *slot = [quantize(inputs.param(p)[c as usize & 3]); BATCH];
            }
        }
        slots[ZERO as usize] = [0; BATCH];
        LowpScratch { slots }
    }

    /// Shade fragments `frags` into `out` (one RGBA per fragment, clamped to [0, 1]).
    pub fn run(&self, inputs: &dyn BatchInputs, frags: Range<usize>, out: &mut [[f32; 4]]) {
        let mut scratch = self.scratch(inputs);
        self.run_with(&mut scratch, inputs, frags, out);
    }

    /// As [`LowpVm::run`], reusing `scratch` (made by [`LowpVm::scratch`]).
    pub fn run_with(
        &self,
        scratch: &mut LowpScratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        if scratch.slots.len() < self.loaded.slot_count.max(1) {
            *scratch = self.scratch(inputs);
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx512 && self.avx2 {
            // SAFETY: `avx512` is set only when the CPU reported AVX-512F and AVX-512BW,
            // `avx2` only when it reported AVX2.
            unsafe { self.run_avx512(scratch, inputs, frags, out) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU reported AVX2.
            unsafe { self.run_avx2(scratch, inputs, frags, out) };
            return;
        }
        self.run_batches::<false, false>(scratch, inputs, frags, out);
    }

    /// The batch loop compiled for AVX-512BW (and AVX2, whose kernels it also calls).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f,avx512bw")]
    unsafe fn run_avx512(
        &self,
        scratch: &mut LowpScratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        self.run_batches::<true, true>(scratch, inputs, frags, out);
    }

    /// The batch loop compiled for AVX2: every lane loop is inlined into it.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(
        &self,
        scratch: &mut LowpScratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        self.run_batches::<true, false>(scratch, inputs, frags, out);
    }

    /// `AVX2`: the copy inside [`LowpVm::run_avx2`] or [`LowpVm::run_avx512`], which may
    /// call AVX2 kernels; `AVX512`: the copy inside `run_avx512`, which may call AVX-512BW
    /// kernels (always with `AVX2`).
    #[inline(always)]
    fn run_batches<const AVX2: bool, const AVX512: bool>(
        &self,
        scratch: &mut LowpScratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        let n = frags.len().min(out.len());
        let mut done = 0;
        let mut bufs = Box::new(Bufs {
            coords: [[0.0; BATCH]; 4],
            tmp: [[0.0; BATCH]; 4],
            qtmp: [[0; BATCH]; 4],
        });
        while done < n {
            let m = (n - done).min(BATCH);
            let start = frags.start + done;
            self.batch::<AVX2, AVX512>(
                scratch,
                inputs,
                start..start + m,
                &mut out[done..done + m],
                &mut bufs,
            );
            done += m;
        }
    }

    /// Shade `out.len()` fragments starting at fragment 0 over the rayon pool.
    pub fn run_parallel(&self, inputs: &dyn BatchInputs, out: &mut [[f32; 4]]) {
        super::par_chunks(
            out,
            || self.scratch(inputs),
            |scratch, frags, chunk| self.run_with(scratch, inputs, frags, chunk),
        );
    }

    #[inline(always)]
    fn batch<const AVX2: bool, const AVX512: bool>(
        &self,
        scratch: &mut LowpScratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
        bufs: &mut Bufs,
    ) {
        let Bufs { coords, tmp, qtmp } = bufs;
        let slots = &mut scratch.slots;
        for (stage, qstage) in self.loaded.stages.iter().zip(&self.stages) {
            // The coordinate set `coords` holds: inputs at equal coordinates are adjacent
            // (`compact`), so each set is gathered once per stage.
            let mut held = None;
            for inp in &stage.inputs {
                fetch(
                    inp.fetch,
                    slots,
                    inputs,
                    frags.clone(),
                    (coords, &mut held),
                    tmp,
                    qtmp,
                );
                for (c, s) in inp.slots.iter().enumerate() {
                    if let Some(dst) = s.and_then(|s| slots.get_mut(s as usize)) {
                        *dst = qtmp[c];
                    }
                }
            }
            for op in &qstage.ops {
                exec::<AVX2, AVX512>(op, slots);
            }
        }
        let Some(result) = self
            .loaded
            .stages
            .get(self.loaded.output)
            .and_then(|s| s.results.first())
        else {
            return;
        };
        // The output rule in i16 (`fragment_component(dequantize(q))` is
        // `dequantize(clamp(q, 0, ONE))`: the conversion is exact and monotone), one
        // conversion per lane into `tmp`, then interleaved; the AVX2 copy interleaves the
        // i16 lanes first and converts whole pixels.
        let lanes = result.map(|s| slots.get(s as usize).unwrap_or(&slots[0]));
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: AVX2 is true only inside `run_avx2`, run only when the CPU has AVX2.
            unsafe { avx2::store_rgba(lanes, out) };
            return;
        }
        for (c, src) in lanes.into_iter().enumerate() {
            for (d, &q) in tmp[c].iter_mut().zip(src) {
                *d = dequantize(q.clamp(0, ONE));
            }
        }
        for (px, i) in out.iter_mut().zip(0..BATCH) {
            *px = [tmp[0][i], tmp[1][i], tmp[2][i], tmp[3][i]];
        }
    }
}

#[inline(always)]
fn quantize_lane(src: &[f32; BATCH], dst: &mut QLane) {
    for (d, &x) in dst.iter_mut().zip(src) {
        *d = quantize(x);
    }
}

#[inline(always)]
fn dequantize_lane(src: &QLane, dst: &mut [f32; BATCH]) {
    for (d, &q) in dst.iter_mut().zip(src) {
        *d = dequantize(q);
    }
}

/// Make `coords` hold coordinates `c`. An interpolated set already held is not fetched
/// again; slots are always read (an input of this stage may have reused them).
#[inline(always)]
fn gather(
    slots: &[QLane],
    c: CoordSlots,
    inputs: &dyn BatchInputs,
    frags: Range<usize>,
    coords: &mut Lanes4,
    held: &mut Option<u32>,
) {
    match c {
        CoordSlots::Set(k) => {
            if *held != Some(k) {
                inputs.coord_set(k, frags, coords);
                *held = Some(k);
            }
        }
        CoordSlots::Slots(s) => {
            for i in 0..4 {
                dequantize_lane(
                    slots.get(s[i] as usize).unwrap_or(&slots[0]),
                    &mut coords[i],
                );
            }
            *held = None;
        }
    }
}

/// Fetch one input into `qtmp` in Q2.13, through the fixed-point input methods. Depths,
/// which have no Q2.13 form, come through clamped like colours: such programs are not
/// lowp-eligible.
#[inline(always)]
fn fetch(
    f: Fetch,
    slots: &[QLane],
    inputs: &dyn BatchInputs,
    frags: Range<usize>,
    (coords, held): (&mut Lanes4, &mut Option<u32>),
    tmp: &mut Lanes4,
    qtmp: &mut QLanes4,
) {
    match f {
        Fetch::Texture {
            tex,
            depth,
            coords: c,
        } => {
            gather(slots, c, inputs, frags.clone(), coords, held);
            if depth {
                inputs.sample_depth(tex, coords, frags, &mut tmp[0]);
                quantize_lane(&tmp[0], &mut qtmp[0]);
            } else {
                inputs.sample_q(tex, coords, frags, qtmp);
            }
        }
        // The f32 coordinates `held` are left as they are for the samples after this.
        Fetch::TexCoord(CoordSlots::Set(k)) => inputs.coord_set_q(k, frags, qtmp),
        // Already Q2.13: `quantize(dequantize(q))` is the clamp.
        Fetch::TexCoord(CoordSlots::Slots(s)) => {
            for (d, &s) in qtmp.iter_mut().zip(&s) {
                let src = slots.get(s as usize).unwrap_or(&slots[0]);
                for (d, &q) in d.iter_mut().zip(src) {
                    *d = q.clamp(-ONE, ONE);
                }
            }
        }
        Fetch::Depth(c) => {
            gather(slots, c, inputs, frags, coords, held);
            for i in 0..BATCH {
                tmp[0][i] = coords[2][i] / coords[3][i];
            }
            quantize_lane(&tmp[0], &mut qtmp[0]);
        }
        Fetch::Lighting(l) => inputs.light_q(l, frags, qtmp),
        Fetch::Color => inputs.color_q(frags, qtmp),
    }
}

/// The finish of every op: `f(i)` is lane i's exact result in Q.26.
#[inline(always)]
fn finish_lanes(dst: &mut QLane, op: &QOp, f: impl Fn(usize) -> i32) {
    let (k, lo, hi) = (op.k, op.lo, op.hi);
    let half = 1i32 << (k - 1);
    for (i, d) in dst.iter_mut().enumerate() {
        *d = ((f(i) + half) >> k).clamp(lo, hi) as i16;
    }
}

#[inline(always)]
fn wide(x: i16) -> i32 {
    (x as i32) << FRAC_BITS
}

#[inline(always)]
fn truth(c: bool) -> i32 {
    wide(ONE) * c as i32
}

/// Run one op over all lanes. No source is the destination ([`LowpVm::from_loaded`]), so
/// the scratch splits around it and the lane loops see disjoint arrays.
#[inline(always)]
fn exec<const AVX2: bool, const AVX512: bool>(op: &QOp, slots: &mut [QLane]) {
    let d = op.dst as usize;
    let (lo, hi) = slots.split_at_mut(d);
    let Some((dst, above)) = hi.split_first_mut() else {
        return;
    };
    let src = |i: usize| -> &QLane {
        let s = op.src[i] as usize;
        match s.checked_sub(d + 1) {
            Some(j) => &above[j],
            None => &lo[s.min(d.saturating_sub(1))],
        }
    };
    let (a, b, c) = (src(0), src(1), src(2));
    if op.narrow {
        #[cfg(target_arch = "x86_64")]
        if AVX512 {
            // SAFETY: AVX512 is true only inside `run_avx512`, run only when the CPU has
            // AVX-512F and AVX-512BW.
            unsafe { avx512::exec_narrow(op, dst, a, b, c) };
            return;
        }
        exec_narrow(op, dst, a, b, c);
        return;
    }
    if op.mul_q13 {
        #[cfg(target_arch = "x86_64")]
        if AVX512 {
            // SAFETY: as above.
            unsafe { avx512::mul_q13(dst, a, b) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: AVX2 is true only inside `run_avx2`, run only when the CPU has AVX2.
            unsafe { avx2::mul_q13(dst, a, b) };
            return;
        }
        mul_q13(dst, a, b);
        return;
    }
    if op.narrow_mul {
        #[cfg(target_arch = "x86_64")]
        if AVX512 {
            // SAFETY: as above.
            unsafe { avx512::mul_narrow(op.k, dst, a, b) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: as above.
            unsafe { avx2::mul_narrow(op.k, dst, a, b) };
            return;
        }
        mul_narrow(op.k, dst, a, b);
        return;
    }
    match op.op {
        ScalarOp::Mov => finish_lanes(dst, op, |i| wide(a[i])),
        ScalarOp::Add => finish_lanes(dst, op, |i| (a[i] as i32 + b[i] as i32) << FRAC_BITS),
        ScalarOp::Sub => finish_lanes(dst, op, |i| (a[i] as i32 - b[i] as i32) << FRAC_BITS),
        ScalarOp::Mul => finish_lanes(dst, op, |i| a[i] as i32 * b[i] as i32),
        ScalarOp::Mad => finish_lanes(dst, op, |i| a[i] as i32 * b[i] as i32 + wide(c[i])),
        ScalarOp::Neg => finish_lanes(dst, op, |i| -wide(a[i])),
        ScalarOp::Min => finish_lanes(dst, op, |i| wide(a[i].min(b[i]))),
        ScalarOp::Max => finish_lanes(dst, op, |i| wide(a[i].max(b[i]))),
        ScalarOp::Abs => finish_lanes(dst, op, |i| wide(a[i]).abs()),
        ScalarOp::Cmp(cmp) => match cmp {
            Cmp::Lt => finish_lanes(dst, op, |i| truth(a[i] < b[i])),
            Cmp::Le => finish_lanes(dst, op, |i| truth(a[i] <= b[i])),
            Cmp::Gt => finish_lanes(dst, op, |i| truth(a[i] > b[i])),
            Cmp::Ge => finish_lanes(dst, op, |i| truth(a[i] >= b[i])),
            Cmp::Eq => finish_lanes(dst, op, |i| truth(a[i] == b[i])),
            Cmp::Ne => finish_lanes(dst, op, |i| truth(a[i] != b[i])),
        },
        ScalarOp::Select => finish_lanes(dst, op, |i| wide(if c[i] > 0 { a[i] } else { b[i] })),
    }
}

/// The i16 finish of an op on the grid with shift `s = 13 - k >= 0`: `clamp(x << s)` is
/// `clamp(x, lo >> s, hi >> s) << s` for an integer `x` (the bounds are multiples of
/// `2^s`), and a saturated `x` is beyond either bound, so saturating ops lose nothing.
#[inline(always)]
fn finish_narrow(dst: &mut QLane, op: &QOp, f: impl Fn(usize) -> i16) {
    let s = FRAC_BITS - op.k;
    let (lo, hi) = ((op.lo >> s) as i16, (op.hi >> s) as i16);
    for (i, d) in dst.iter_mut().enumerate() {
        *d = f(i).clamp(lo, hi) << s;
    }
}

/// `clamp(round(a*b / 2^k), -1, 1)` for `5 <= k <= 15` in i16 only: with `p = a*b =
/// hi * 2^16 + lo` (`hi` signed, `lo` unsigned: `pmulhw`, `pmullw`), `floor(p / 2^k)` is
/// `(hi << (16 - k)) | (lo >> k)` and rounding half up adds bit `k - 1` of `lo`. `hi` is
/// first clamped to `-2^(k-3) - 1..=2^(k-3)`, which keeps the shift in range and, when it
/// bites, leaves a result at or beyond -1 or 1, as the unclamped one was.
#[inline(always)]
fn mul_narrow(k: u32, dst: &mut QLane, a: &QLane, b: &QLane) {
    let lim = 1i16 << (k - 3);
    for (i, d) in dst.iter_mut().enumerate() {
        let p = a[i] as i32 * b[i] as i32;
        let hi = ((p >> 16) as i16).clamp(-lim - 1, lim);
        let lo = p as u16;
        let q = (hi << (16 - k)) | (lo >> k) as i16;
        let r = q + ((lo >> (k - 1)) & 1) as i16;
        *d = r.clamp(-ONE, ONE);
    }
}

/// `pmulhrsw`: `(x * y + 2^14) >> 15`, exact in i32 (it overflows i16 only for
/// `x = y = -2^15`).
#[inline(always)]
fn mulhrs(x: i16, y: i16) -> i16 {
    ((x as i32 * y as i32 + (1 << 14)) >> 15) as i16
}

/// `clamp(round(a*b / 2^13), -1, 1)` (rounding half up, as [`finish_lanes`]) for
/// operands in [-ONE, ONE], as `mulhrs(sat(4a), b)`. Exact: when `4a` does not saturate
/// (every `a` but `ONE`), `(4ab + 2^14) >> 15` is
/// `(ab + 2^12) >> 13`; for `a = ONE` it is `floor(b - b/2^15 + 1/2)`, which is `b` (the
/// exact result) because `|b / 2^15| <= 1/4`. `|ab / 2^13| <= ONE`, so the clamp has
/// nothing to do, and `b > -2^15`, so `pmulhrsw` does not overflow.
#[inline(always)]
fn mul_q13(dst: &mut QLane, a: &QLane, b: &QLane) {
    for (d, (&x, &y)) in dst.iter_mut().zip(a.iter().zip(b)) {
        *d = mulhrs(x.saturating_mul(4), y);
    }
}

/// Kernels the auto-vectoriser does not find (`pmulhrsw`, `pmulhw` + `pmullw`), for the
/// AVX2 copy of the batch loop; the same results as the portable ones, lane by lane.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{QLane, ONE};
    use std::arch::x86_64::*;

    /// As [`super::mul_q13`].
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn mul_q13(dst: &mut QLane, a: &QLane, b: &QLane) {
        let n = dst.len() / 16 * 16;
        for j in (0..n).step_by(16) {
            // SAFETY: j + 16 <= len of all three arrays; unaligned loads and stores.
            let x = _mm256_loadu_si256(a.as_ptr().add(j).cast());
            let y = _mm256_loadu_si256(b.as_ptr().add(j).cast());
            let x2 = _mm256_adds_epi16(x, x);
            let x4 = _mm256_adds_epi16(x2, x2);
            _mm256_storeu_si256(dst.as_mut_ptr().add(j).cast(), _mm256_mulhrs_epi16(x4, y));
        }
        for j in n..dst.len() {
            dst[j] = super::mulhrs(a[j].saturating_mul(4), b[j]);
        }
    }

    /// The output rule and the store: pixel `i` of `out` is
    /// `dequantize(clamp(lanes[c][i], 0, ONE))` for c = 0..4, as the portable loop
    /// computes it. Eight pixels at a time: clamp in i16, interleave to RGBA, widen,
    /// convert (exact) and scale by 2^-13 (exact).
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn store_rgba(lanes: [&QLane; 4], out: &mut [[f32; 4]]) {
        let n = out.len().min(super::BATCH) / 8 * 8;
        let (zero, one) = (_mm_setzero_si128(), _mm_set1_epi16(ONE));
        let scale = _mm256_set1_ps(1.0 / ONE as f32);
        let load = |l: &QLane, j: usize| {
            // SAFETY: j + 8 <= BATCH.
            let v = _mm_loadu_si128(l.as_ptr().add(j).cast());
            _mm_min_epi16(_mm_max_epi16(v, zero), one)
        };
        for j in (0..n).step_by(8) {
            let (r, g, b, a) = (
                load(lanes[0], j),
                load(lanes[1], j),
                load(lanes[2], j),
                load(lanes[3], j),
            );
            let (rg0, rg1) = (_mm_unpacklo_epi16(r, g), _mm_unpackhi_epi16(r, g));
            let (ba0, ba1) = (_mm_unpacklo_epi16(b, a), _mm_unpackhi_epi16(b, a));
            let px = [
                _mm_unpacklo_epi32(rg0, ba0),
                _mm_unpackhi_epi32(rg0, ba0),
                _mm_unpacklo_epi32(rg1, ba1),
                _mm_unpackhi_epi32(rg1, ba1),
            ];
            for (k, p) in px.into_iter().enumerate() {
                let f = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_cvtepi16_epi32(p)), scale);
                // SAFETY: pixels j + 2k and j + 2k + 1 are in `out` (j + 8 <= n).
                _mm256_storeu_ps(out.as_mut_ptr().add(j + 2 * k).cast(), f);
            }
        }
        for (i, px) in out.iter_mut().enumerate().take(super::BATCH).skip(n) {
            *px = lanes.map(|l| super::dequantize(l[i].clamp(0, ONE)));
        }
    }

    /// As [`super::mul_narrow`], for `5 <= k <= 15`.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn mul_narrow(k: u32, dst: &mut QLane, a: &QLane, b: &QLane) {
        let lim = 1i16 << (k - 3);
        let (lo_hi, hi_hi) = (_mm256_set1_epi16(-lim - 1), _mm256_set1_epi16(lim));
        let (m1, p1) = (_mm256_set1_epi16(-ONE), _mm256_set1_epi16(ONE));
        let one = _mm256_set1_epi16(1);
        let up = _mm_cvtsi32_si128(16 - k as i32);
        let down = _mm_cvtsi32_si128(k as i32);
        let down1 = _mm_cvtsi32_si128(k as i32 - 1);
        let n = dst.len() / 16 * 16;
        for j in (0..n).step_by(16) {
            // SAFETY: as in `mul_q13`.
            let x = _mm256_loadu_si256(a.as_ptr().add(j).cast());
            let y = _mm256_loadu_si256(b.as_ptr().add(j).cast());
            let hi = _mm256_min_epi16(_mm256_max_epi16(_mm256_mulhi_epi16(x, y), lo_hi), hi_hi);
            let lo = _mm256_mullo_epi16(x, y);
            let q = _mm256_or_si256(_mm256_sll_epi16(hi, up), _mm256_srl_epi16(lo, down));
            let r = _mm256_add_epi16(q, _mm256_and_si256(_mm256_srl_epi16(lo, down1), one));
            let r = _mm256_min_epi16(_mm256_max_epi16(r, m1), p1);
            _mm256_storeu_si256(dst.as_mut_ptr().add(j).cast(), r);
        }
        let rest = n..dst.len();
        if !rest.is_empty() {
            let mut tail = [0i16; super::BATCH];
            super::mul_narrow(k, &mut tail, a, b);
            dst[rest.clone()].copy_from_slice(&tail[rest]);
        }
    }
}

#[inline(always)]
fn truth16(c: bool) -> i16 {
    ONE * c as i16
}

#[inline(always)]
fn exec_narrow(op: &QOp, dst: &mut QLane, a: &QLane, b: &QLane, c: &QLane) {
    // One monomorphic lane loop per op.
    macro_rules! lanes {
        (|$x:ident, $y:ident, $m:ident| $e:expr) => {
            finish_narrow(dst, op, |i| {
                let ($x, $y, $m) = (a[i], b[i], c[i]);
                $e
            })
        };
    }
    match op.op {
        ScalarOp::Mov => lanes!(|x, _y, _m| x),
        ScalarOp::Add => lanes!(|x, y, _m| x.saturating_add(y)),
        ScalarOp::Sub => lanes!(|x, y, _m| x.saturating_sub(y)),
        ScalarOp::Neg => lanes!(|x, _y, _m| x.saturating_neg()),
        ScalarOp::Min => lanes!(|x, y, _m| x.min(y)),
        ScalarOp::Max => lanes!(|x, y, _m| x.max(y)),
        ScalarOp::Abs => lanes!(|x, _y, _m| x.saturating_abs()),
        ScalarOp::Cmp(Cmp::Lt) => lanes!(|x, y, _m| truth16(x < y)),
        ScalarOp::Cmp(Cmp::Le) => lanes!(|x, y, _m| truth16(x <= y)),
        ScalarOp::Cmp(Cmp::Gt) => lanes!(|x, y, _m| truth16(x > y)),
        ScalarOp::Cmp(Cmp::Ge) => lanes!(|x, y, _m| truth16(x >= y)),
        ScalarOp::Cmp(Cmp::Eq) => lanes!(|x, y, _m| truth16(x == y)),
        ScalarOp::Cmp(Cmp::Ne) => lanes!(|x, y, _m| truth16(x != y)),
        ScalarOp::Select => lanes!(|x, y, m| if m > 0 { x } else { y }),
        // Not on the grid: never narrow (QOp::new).
        ScalarOp::Mul | ScalarOp::Mad => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantize_rounds_to_nearest_after_the_clamp() {
        assert_eq!(quantize(1.0), ONE);
        assert_eq!(quantize(-1.0), -ONE);
        assert_eq!(quantize(7.0), ONE);
        assert_eq!(quantize(f32::NEG_INFINITY), -ONE);
        assert_eq!(quantize(f32::NAN), 0);
        assert_eq!(quantize(0.5), ONE / 2);
        assert_eq!(quantize(1.5 / ONE as f32), 2); // tie to even
        assert_eq!(quantize(2.5 / ONE as f32), 2);
        assert_eq!(quantize(-0.3), -2458);
        for i in -8192..=8192 {
            let x = i as f32 / ONE as f32;
            assert_eq!(quantize(x), i as i16);
            assert!((dequantize(quantize(x + 0.4 * ULP as f32)) - x).abs() <= ULP as f32 / 2.0);
        }
        assert_eq!(quantize_wide(3.0), 3 * ONE);
        assert_eq!(quantize_wide(100.0), i16::MAX);
        assert_eq!(quantize_wide(f32::NAN), 0);
    }

    #[test]
    fn the_output_rule_is_a_clamp_in_fixed_point() {
        for q in i16::MIN..=i16::MAX {
            let want = crate::value::fragment_component(dequantize(q));
            assert_eq!(dequantize(q.clamp(0, ONE)).to_bits(), want.to_bits(), "{q}");
            let x = dequantize(q);
            assert_eq!(quantize(x), q.clamp(-ONE, ONE), "texcoord of a slot, {q}");
        }
    }

    /// The clamp written for `minps`/`maxps` is `value::clamp`: every 331st f32 bit
    /// pattern, and the neighbours of the grid's ends.
    #[test]
    fn quantize_is_the_clamp_then_the_rounding() {
        let reference = |x: f32| {
            let y = (crate::value::clamp(x) as f64 * ONE as f64).round_ties_even();
            y as i16
        };
        let ends = [1.0f32, -1.0, 0.0, -0.0].into_iter().flat_map(|e| {
            let b = e.to_bits();
            [b.wrapping_sub(1), b, b + 1].map(f32::from_bits)
        });
        for x in (0..=u32::MAX).step_by(331).map(f32::from_bits).chain(ends) {
            assert_eq!(quantize(x), reference(x), "{x:e}");
        }
    }

    #[test]
    fn finish_decodes_the_shift_from_the_factor() {
        let op = |finish| LaneOp {
            op: ScalarOp::Add,
            finish,
            dst: 1,
            src: [0; 3],
        };
        for s in -8..=8 {
            let sh = Shift::new(s).unwrap();
            let q = QOp::new(&op(Finish::Scale(sh.factor())));
            assert_eq!(q.k as i32, 13 - s);
        }
        assert_eq!(QOp::new(&op(Finish::Raw)).hi, i16::MAX as i32);
        assert_eq!(QOp::new(&op(Finish::Clamp)).k, 13);
    }

    #[test]
    fn the_i16_path_agrees_with_the_i32_path() {
        let ops = [
            ScalarOp::Mov,
            ScalarOp::Add,
            ScalarOp::Sub,
            ScalarOp::Neg,
            ScalarOp::Min,
            ScalarOp::Max,
            ScalarOp::Abs,
            ScalarOp::Cmp(Cmp::Lt),
            ScalarOp::Cmp(Cmp::Eq),
            ScalarOp::Select,
            ScalarOp::Mul,
        ];
        let mut x = 0x1234_5678u32;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            // Mostly finished values, sometimes anything (raw, extremes).
            match x % 4 {
                0 => x as i16,
                _ => ((x >> 8) % 16385) as i16 - 8192,
            }
        };
        let finishes = [Some(Finish::Raw), Some(Finish::Clamp)]
            .into_iter()
            .chain((-8..=8).map(|s| Some(Finish::Scale(Shift::new(s).unwrap().factor()))))
            .flatten();
        for fin in finishes {
            for op in ops {
                let q = QOp::new(&LaneOp {
                    op,
                    finish: fin,
                    dst: 4,
                    src: [1, 2, 3],
                });
                let wide_op = QOp {
                    narrow: false,
                    narrow_mul: false,
                    ..q
                };
                for _ in 0..8 {
                    let mut slots = vec![[0i16; BATCH]; 5];
                    for s in &mut slots[1..4] {
                        *s = std::array::from_fn(|_| next());
                    }
                    slots[1][0] = i16::MIN;
                    slots[2][1] = i16::MIN;
                    let mut other = slots.clone();
                    exec::<false, false>(&q, &mut slots);
                    exec::<false, false>(&wide_op, &mut other);
                    assert_eq!(slots[4], other[4], "{op:?} {fin:?}");
                }
            }
        }
    }

    /// `mul_q13` (portable and AVX2) against the i32 path: every `a` in [-ONE, ONE]
    /// against a spread of `b` including the ends; `mul_narrow`'s AVX2 copy against the
    /// portable one on any i16 operands, every k.
    #[test]
    fn the_mulhrs_kernels_equal_the_i32_path() {
        let q = QOp::new(&LaneOp {
            op: ScalarOp::Mul,
            finish: Finish::Clamp,
            dst: 2,
            src: [0, 1, 0],
        });
        let bs: Vec<i16> = (-ONE..=ONE)
            .step_by(7)
            .chain([-ONE, -1, 0, 1, ONE])
            .collect();
        let avx2 = cfg!(target_arch = "x86_64") && {
            #[cfg(target_arch = "x86_64")]
            let has = std::arch::is_x86_feature_detected!("avx2");
            #[cfg(not(target_arch = "x86_64"))]
            let has = false;
            has
        };
        let a_all: Vec<i16> = (-ONE..=ONE).collect();
        for &b in &bs {
            for chunk in a_all.chunks(BATCH) {
                let mut a = [0i16; BATCH];
                a[..chunk.len()].copy_from_slice(chunk);
                let bl = [b; BATCH];
                let mut want = [0i16; BATCH];
                finish_lanes(&mut want, &q, |i| a[i] as i32 * bl[i] as i32);
                let mut got = [0i16; BATCH];
                mul_q13(&mut got, &a, &bl);
                assert_eq!(got, want, "b = {b}");
                #[cfg(target_arch = "x86_64")]
                if avx2 {
                    let mut v = [0i16; BATCH];
                    // SAFETY: AVX2 was detected.
                    unsafe { avx2::mul_q13(&mut v, &a, &bl) };
                    assert_eq!(v, want, "avx2, b = {b}");
                }
            }
        }
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            let mut x = 0x9e37_79b9u32;
            let mut next = || {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x as i16
            };
            for k in 5..=15 {
                for _ in 0..64 {
                    let a: QLane = std::array::from_fn(|_| next());
                    let mut b: QLane = std::array::from_fn(|_| next());
                    b[0] = i16::MIN;
                    let (mut p, mut v) = ([0; BATCH], [0; BATCH]);
                    mul_narrow(k, &mut p, &a, &b);
                    // SAFETY: AVX2 was detected.
                    unsafe { avx2::mul_narrow(k, &mut v, &a, &b) };
                    assert_eq!(p, v, "k = {k}");
                }
            }
        }
    }

    /// The AVX-512 and AVX2 copies of the batch loop (mulhrs kernels, the narrow ops, the
    /// interleaving store) give the bits of the portable one, on full and partial batches.
    #[test]
    fn the_vector_loops_equal_the_portable_loop() {
        const PROGRAM: &str = "texshade bytecode 1
machine banks 8 regs 8 latency 1 2 3 input 1
texture a
texture b
stage one ii 8 length 8
  const b7r7 = -0.5
  input @0 texture a set 0 -> b0r0 b1r0 b2r0 b3r0
  input @1 texture b set 1 -> b4r0 b5r0 b6r0 b0r1
  @2 mul.s0 b1r1, b0r0, b4r0 | mul.s3 b2r1, b1r0, b5r0 | add.s1 b3r1, b2r0, b7r7 | mul.raw b4r1, b3r0, b0r1
  @3 mul.s0 b5r1, b3r1, b6r0 | mad.s-1 b6r1, b4r1, b2r0, b1r0
  result @5 -> b1r1 b2r1 b5r1 b6r1
end
output 0
";
        let bc = crate::bytecode::text::assemble(PROGRAM).expect("assembles");
        let fast = LowpVm::new(&bc);
        let slow = LowpVm {
            avx2: false,
            avx512: false,
            ..fast.clone()
        };
        let avx2_only = LowpVm {
            avx512: false,
            ..fast.clone()
        };
        assert!(fast.stages[0].ops.iter().any(|q| q.mul_q13));
        let inputs = Wavy;
        let n = 2 * BATCH + 13;
        let (mut a, mut b, mut c) = (
            vec![[0.0f32; 4]; n],
            vec![[0.0f32; 4]; n],
            vec![[0.0f32; 4]; n],
        );
        fast.run(&inputs, 5..5 + n, &mut a);
        slow.run(&inputs, 5..5 + n, &mut b);
        avx2_only.run(&inputs, 5..5 + n, &mut c);
        for i in 0..n {
            let want = b[i].map(f32::to_bits);
            assert_eq!(a[i].map(f32::to_bits), want, "fastest copy, fragment {i}");
            assert_eq!(c[i].map(f32::to_bits), want, "avx2 copy, fragment {i}");
        }
        assert!(a.iter().flatten().any(|&x| x > 0.0 && x < 1.0));
    }

    /// Inputs that vary per fragment and cover [-1.2, 1.2].
    struct Wavy;

    fn wavy(seed: u32, frags: &Range<usize>, out: &mut super::super::Lanes4) {
        for (c, lane) in out.iter_mut().enumerate() {
            for (i, x) in lane.iter_mut().enumerate() {
                let h = ((frags.start + i) as u32
                    ^ (seed * 4 + c as u32).wrapping_mul(0x9E37_79B9))
                .wrapping_mul(0x85EB_CA6B);
                *x = (h >> 8) as f32 / (1u32 << 24) as f32 * 2.4 - 1.2;
            }
        }
    }

    impl BatchInputs for Wavy {
        fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut super::super::Lanes4) {
            wavy(set, &frags, out);
        }
        fn sample(
            &self,
            tex: u16,
            _c: &super::super::Lanes4,
            frags: Range<usize>,
            out: &mut super::super::Lanes4,
        ) {
            wavy(10 + tex as u32, &frags, out);
        }
        fn sample_depth(
            &self,
            _t: u16,
            _c: &super::super::Lanes4,
            _f: Range<usize>,
            out: &mut super::super::Lane,
        ) {
            *out = [0.0; BATCH];
        }
        fn light(&self, light: u32, frags: Range<usize>, out: &mut super::super::Lanes4) {
            wavy(20 + light, &frags, out);
        }
        fn color(&self, frags: Range<usize>, out: &mut super::super::Lanes4) {
            wavy(30, &frags, out);
        }
        fn param(&self, _p: u16) -> [f32; 4] {
            [0.5; 4]
        }
    }

    #[test]
    fn one_op_bounds() {
        let i = Tracked::INPUT;
        let s0 = Some(Shift::ZERO);
        let add = Tracked::of_op(ScalarOp::Add, s0, [i, i, i]);
        assert!(add.err >= ULP && add.err < ULP * 1.001);
        let mul = Tracked::of_op(ScalarOp::Mul, Shift::new(3), [i, i, i]);
        assert!(mul.err > 8.0 * ULP && mul.err < 8.6 * ULP);
        assert_eq!(Tracked::constant(-0.5).err, 0.0);
        assert!(Tracked::constant(0.3).err <= ULP / 2.0);
    }
}
