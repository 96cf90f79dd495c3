//! The inputs `texshade bench` shades with: [`Procedural`], a few f32 operations per
//! component on the fragment's pixel or the sampled coordinates, in both the batched
//! ([`BatchInputs`], f32 and the fixed-point methods) and the per-fragment
//! ([`FragmentInputs`]) form, and the same bits in each.

use std::ops::Range;

use texshade_vm::exec::lowp::{quantize, QLanes4, ONE};
use texshade_vm::exec::{BatchInputs, Coords, Lane, Lanes4, BATCH};
use texshade_vm::{FragmentInputs, ParamId, TexId};

/// Procedural inputs: fragment `i` sits at pixel `(i mod 1024, i / 1024 mod 1024)` of a
/// 1024 x 1024 grid; every input is a few f32 operations on the pixel position or the
/// sampled coordinates, written once per component so that the per-fragment view
/// ([`Procedural::fragment`]) and the batched one give the same bits.
#[derive(Clone, Copy, Debug, Default)]
pub struct Procedural;

#[inline(always)]
fn pixel(i: usize) -> (f32, f32) {
    // Through i32 so the batched form vectorises (no u64 -> f32 conversion in SSE/AVX2).
    let i = i as u32;
    let u = ((i & 1023) as i32 as f32 + 0.5) * (1.0 / 1024.0);
    let v = (((i >> 10) & 1023) as i32 as f32 + 0.5) * (1.0 / 1024.0);
    (u, v)
}

impl Procedural {
    /// Coordinate set `set` of fragment `i`: signed positions, a product, and q > 0.
    #[inline(always)]
    pub fn coord(set: u32, i: usize) -> [f32; 4] {
        let (u, v) = pixel(i);
        let k = set as f32;
        [
            u * 2.0 - 1.0 + k * 0.125,
            v * 2.0 - 1.0 - k * 0.0625,
            u * v + k * 0.03125,
            1.0 + u * 0.5,
        ]
    }

    /// Colour texture `tex` at `c`: gradients and a product, some outside [-1, 1].
    #[inline(always)]
    pub fn texel(tex: u16, c: [f32; 4]) -> [f32; 4] {
        let t = tex as f32 * 0.125;
        [
            c[0] * (0.9 - t) + c[1] * 0.375,
            c[1] * 0.8 - c[0] * (0.25 + t),
            c[0] * c[1] * 1.5 + t,
            0.5 + c[0] * 0.5,
        ]
    }

    /// Depth texture `tex` at `c`: a tilted plane, unclamped.
    #[inline(always)]
    pub fn depth(tex: u16, c: [f32; 4]) -> f32 {
        c[2] * 0.75 + c[0] * 0.0625 + tex as f32 * 0.015625
    }

    #[inline(always)]
    pub fn light(light: u32, i: usize) -> [f32; 4] {
        let (u, v) = pixel(i);
        [
            0.5 + u * 0.375,
            0.25 + light as f32 * 0.125,
            0.75 - v * 0.5,
            1.0,
        ]
    }

    #[inline(always)]
    pub fn color(i: usize) -> [f32; 4] {
        let (u, v) = pixel(i);
        [u, v, 1.0 - u, 1.0]
    }

    pub fn param(param: u16) -> [f32; 4] {
        [0.25 + param as f32 * 0.125, 0.5, -0.25, 1.0]
    }

    /// The inputs of fragment `i`, for the naive interpreter.
    pub fn fragment(i: usize) -> ProceduralFragment {
        ProceduralFragment(i)
    }
}

/// One fragment of [`Procedural`].
#[derive(Clone, Copy, Debug)]
pub struct ProceduralFragment(pub usize);

impl FragmentInputs for ProceduralFragment {
    fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
        Procedural::texel(tex.0, coord)
    }
    fn sample_depth(&self, tex: TexId, coord: [f32; 4]) -> f32 {
        Procedural::depth(tex.0, coord)
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        Procedural::coord(set, self.0)
    }
    fn light(&self, light: u32) -> [f32; 4] {
        Procedural::light(light, self.0)
    }
    fn color(&self) -> [f32; 4] {
        Procedural::color(self.0)
    }
    fn param(&self, param: ParamId) -> [f32; 4] {
        Procedural::param(param.0)
    }
}

/// Run `f` compiled for AVX2 when the CPU has it (as the VM's batch loops are): every
/// input method goes through it, f32 and fixed point alike. No FMA, and Rust does not
/// contract `a * b + c`, so the values are the bits of the portable code.
#[inline(always)]
fn wide<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { avx2(f) };
        }
    }
    f()
}

/// Lane `i` of every component from `f(fragment)`; lanes past the batch get fragments
/// past the range (harmless: they are never written out).
// Structure-of-arrays transposes index several arrays by lane.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn per_lane(frags: &Range<usize>, out: &mut Lanes4, f: impl Fn(usize) -> [f32; 4]) {
    for i in 0..BATCH {
        let v = f(frags.start + i);
        for c in 0..4 {
            out[c][i] = v[c];
        }
    }
}

#[allow(clippy::needless_range_loop)]
impl BatchInputs for Procedural {
    fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
        wide(|| {
            per_lane(&frags, out, |i| Procedural::coord(set, i));
        })
    }
    fn sample(&self, tex: u16, coords: Coords<'_>, _frags: Range<usize>, out: &mut Lanes4) {
        wide(|| {
            for i in 0..BATCH {
                let v = Procedural::texel(
                    tex,
                    [coords[0][i], coords[1][i], coords[2][i], coords[3][i]],
                );
                for c in 0..4 {
                    out[c][i] = v[c];
                }
            }
        })
    }
    fn sample_depth(&self, tex: u16, coords: Coords<'_>, _frags: Range<usize>, out: &mut Lane) {
        wide(|| {
            for (i, d) in out.iter_mut().enumerate() {
                *d = Procedural::depth(
                    tex,
                    [coords[0][i], coords[1][i], coords[2][i], coords[3][i]],
                );
            }
        })
    }
    fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
        wide(|| {
            per_lane(&frags, out, |i| Procedural::light(light, i));
        })
    }
    fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
        wide(|| {
            per_lane(&frags, out, Procedural::color);
        })
    }
    fn param(&self, param: u16) -> [f32; 4] {
        Procedural::param(param)
    }

    // Fixed point for lowp: the same values as the f32 methods, quantized (the test
    // below checks every fragment of the grid), computed without f32 where the value is
    // exact in Q2.13, else converted in the loop that computes it.
    fn coord_set_q(&self, set: u32, frags: Range<usize>, out: &mut QLanes4) {
        // A closure this long is not inlined into `wide`'s AVX2 copy: a function is.
        #[inline(always)]
        fn lanes(set: u32, start: usize, out: &mut QLanes4) {
            let f = |i: usize| Procedural::coord(set, start + i);
            quantized(&mut out[0], |i| f(i)[0]);
            quantized(&mut out[1], |i| f(i)[1]);
            quantized(&mut out[2], |i| f(i)[2]);
            quantized(&mut out[3], |i| f(i)[3]);
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(set: u32, start: usize, out: &mut QLanes4) {
            lanes(set, start, out)
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { avx2(set, frags.start, out) };
        }
        lanes(set, frags.start, out)
    }
    fn sample_q(&self, tex: u16, coords: Coords<'_>, _frags: Range<usize>, out: &mut QLanes4) {
        // As in `coord_set_q`.
        #[inline(always)]
        fn lanes(tex: u16, coords: Coords<'_>, out: &mut QLanes4) {
            let f = |i: usize| {
                Procedural::texel(
                    tex,
                    [coords[0][i], coords[1][i], coords[2][i], coords[3][i]],
                )
            };
            quantized(&mut out[0], |i| f(i)[0]);
            quantized(&mut out[1], |i| f(i)[1]);
            quantized(&mut out[2], |i| f(i)[2]);
            quantized(&mut out[3], |i| f(i)[3]);
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(tex: u16, coords: Coords<'_>, out: &mut QLanes4) {
            lanes(tex, coords, out)
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { avx2(tex, coords, out) };
        }
        lanes(tex, coords, out)
    }
    fn light_q(&self, light: u32, frags: Range<usize>, out: &mut QLanes4) {
        wide(|| {
            // 0.5 + 0.375 u is 4096 + 3 (2x + 1) / 2 in Q2.13, always a tie: to even.
            // 0.75 - 0.5 v is 6144 - 2 (2y + 1), exactly.
            let base = frags.start as u32;
            for (i, d) in out[0].iter_mut().enumerate() {
                let m = (3 * (2 * pixel_x(base, i) + 1)) >> 1;
                *d = 4096 + m + (m & 1);
            }
            out[1] = [quantize(Procedural::light(light, 0)[1]); BATCH];
            for (i, d) in out[2].iter_mut().enumerate() {
                *d = 6144 - 2 * (2 * pixel_y(base, i) + 1);
            }
            out[3] = [ONE; BATCH];
        })
    }
    fn color_q(&self, frags: Range<usize>, out: &mut QLanes4) {
        wide(|| {
            // u = (2x + 1) / 2048 is 4 (2x + 1) in Q2.13.
            let base = frags.start as u32;
            for (i, d) in out[0].iter_mut().enumerate() {
                *d = 4 * (2 * pixel_x(base, i) + 1);
            }
            for (i, d) in out[1].iter_mut().enumerate() {
                *d = 4 * (2 * pixel_y(base, i) + 1);
            }
            for (i, d) in out[2].iter_mut().enumerate() {
                *d = ONE - 4 * (2 * pixel_x(base, i) + 1);
            }
            out[3] = [ONE; BATCH];
        })
    }
}

/// `out[i] = quantize(f(i))`: one component per loop, so the loop vectorises.
#[inline(always)]
fn quantized(out: &mut [i16; BATCH], f: impl Fn(usize) -> f32) {
    for (i, d) in out.iter_mut().enumerate() {
        *d = quantize(f(i));
    }
}

/// The pixel column of lane `i` of a batch starting at fragment `base` (as [`pixel`]
/// computes it, in integers).
#[inline(always)]
fn pixel_x(base: u32, i: usize) -> i16 {
    (base.wrapping_add(i as u32) & 1023) as i16
}

/// The pixel row, as [`pixel_x`].
#[inline(always)]
fn pixel_y(base: u32, i: usize) -> i16 {
    ((base.wrapping_add(i as u32) >> 10) & 1023) as i16
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every fragment of the grid (and past it): the fixed-point methods give the
    /// quantized f32 values.
    #[test]
    fn fixed_point_inputs_are_the_quantized_f32_inputs() {
        let mut f = [[0.0f32; BATCH]; 4];
        let mut q = [[0i16; BATCH]; 4];
        let mut want = [[0i16; BATCH]; 4];
        let mut coords = [[0.0f32; BATCH]; 4];
        let check = |q: &QLanes4, f: &Lanes4, want: &mut QLanes4, what: &str| {
            texshade_vm::exec::lowp::quantize_lanes(f, want);
            assert_eq!(q, want, "{what}");
        };
        for start in (0..(1usize << 20) + 2 * BATCH).step_by(BATCH) {
            let frags = start..start + BATCH;
            for l in [0, 3] {
                Procedural.light(l, frags.clone(), &mut f);
                Procedural.light_q(l, frags.clone(), &mut q);
                check(&q, &f, &mut want, "light");
            }
            Procedural.color(frags.clone(), &mut f);
            Procedural.color_q(frags.clone(), &mut q);
            check(&q, &f, &mut want, "color");
            if start % (BATCH * 61) == 0 {
                Procedural.coord_set(2, frags.clone(), &mut coords);
                Procedural.coord_set_q(2, frags.clone(), &mut q);
                check(&q, &coords, &mut want, "coords");
                Procedural.sample(1, coords.each_ref(), frags.clone(), &mut f);
                Procedural.sample_q(1, coords.each_ref(), frags.clone(), &mut q);
                check(&q, &f, &mut want, "texture");
            }
        }
    }

    #[test]
    fn batched_and_per_fragment_inputs_agree_bit_for_bit() {
        let frags = 100..100 + BATCH;
        let mut lanes = [[0.0f32; BATCH]; 4];
        Procedural.coord_set(3, frags.clone(), &mut lanes);
        let mut tex = [[0.0f32; BATCH]; 4];
        Procedural.sample(2, lanes.each_ref(), frags.clone(), &mut tex);
        for (i, f) in frags.enumerate() {
            let one = Procedural::fragment(f);
            let c = one.coord_set(3);
            assert_eq!(
                c.map(f32::to_bits),
                [0, 1, 2, 3].map(|k| lanes[k][i].to_bits())
            );
            let t = one.sample(TexId(2), c);
            assert_eq!(
                t.map(f32::to_bits),
                [0, 1, 2, 3].map(|k| tex[k][i].to_bits())
            );
        }
    }
}
