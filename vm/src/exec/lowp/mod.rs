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
//! 32 i16 lanes per instruction; the wide i32 ops keep the AVX2 copy's code (per op
//! fallback). (Since session 8 the colour store has its AVX-512 copy too, sixteen pixels a
//! step: `avx512::store_rgba`.) [`quantize_lanes`], the default fixed-point input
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
//! procedural inputs (`src/cli/bench_inputs.rs`: f32 functions, quantized per lane for lowp,
//! compiled for AVX2 for both engines) are most of the time; they are outside this
//! engine and were left as they are.
//!
//! # Inputs from the unorm8 sampler
//!
//! Under the pipeline's `unorm8` sampler precision an 8-bit texture is filtered in fixed
//! point, and its `sample_q` hands lowp the nearest Q2.13 value of each filtered byte
//! (`32 r + ((r + 4) >> 3)`) with no f32 on the way; coordinate sets, lights and the
//! vertex colour are quantised straight from the batch's columns; the fetch buffers live in
//! [`LowpScratch`] (allocating and zeroing them per run was 24 M of fig2's 215 M shading
//! instructions at 512x512, callgrind). Fig2 (`examples/scenes/peer-fig2.toml`), 1024x1024,
//! 32 frames, `RAYON_NUM_THREADS=1`, CPU seconds of the whole `texshade bench` run (scene
//! load about 0.05 s), median of 3 interleaved rounds, Intel Xeon with AVX-512, machine
//! shared (load average 13-15 on its 2 cores):
//!
//! | sampler | highp VM | lowp | lowp/highp |
//! | --- | --- | --- | --- |
//! | exact | 0.64 | 0.70 | 0.91x |
//! | unorm8 | 0.54 | 0.57 | 0.95x |
//!
//! lowp with unorm8 against today's default (highp, exact): 1.12x, short of the 1.5x aimed
//! at. `perf record` of the lowp + unorm8 run says why: the texture lookups are 41 % + 7 %,
//! the raster band 20 %, the kernel's page clearing 8 %, and this engine 8.5 % (plus 3 % of
//! colour store): what lowp saves over highp (15 % of the highp frame) is a small part of
//! a frame both engines share.
//!
//! # Where it lives
//!
//! `q13`: the format and its conversions; `bound`: the error bound above; `vm`:
//! [`LowpVm`], the program's ops with their finish decided and the batch loop, which per
//! stage runs `fetch` (the inputs into Q2.13) then `kernels` (each op over the batch,
//! portable); `lanes`: the i32 and i16 lane loops, written once, and the i16 lane vector
//! `Narrow` (each op's function for both paths is its row in the table of
//! [`crate::isa`]); `avx2` and `avx512`: the vector kernels, each bit-exact with its
//! portable one.
//!
//! [`Loaded`]: super::load::Loaded
//! [`compact`]: super::load::compact
//! [`BATCH`]: super::BATCH
//! [`BatchInputs`]: super::BatchInputs

mod bound;
mod fetch;
mod kernels;
mod lanes;
mod q13;
mod vm;

#[cfg(target_arch = "x86_64")]
mod avx2;
// The AVX-512BW kernels (32 i16 lanes), each bit-exact with its portable definition.
#[cfg(target_arch = "x86_64")]
mod avx512;

pub use bound::Tracked;
pub(crate) use lanes::{truth_wide, wide, Narrow, NarrowLoop, WideLoop};
pub use q13::{
    broadcast_q, dequantize, quantize, quantize_lanes, quantize_wide, QLane, QLanes4, FRAC_BITS,
    ONE, RAW_LIMIT, ULP,
};
pub use vm::{LowpScratch, LowpVm};
