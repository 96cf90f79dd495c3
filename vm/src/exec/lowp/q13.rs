//! The storage format, Q2.13: constants, and the conversions between f32 and the format
//! (at fetch, for constants, and back for the colour).

#[cfg(target_arch = "x86_64")]
use super::avx512;
use crate::exec::{Lanes4, BATCH};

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
pub fn quantize_lanes(src: &Lanes4, dst: &mut QLanes4) {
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

#[inline(always)]
pub(super) fn quantize_lane(src: &[f32; BATCH], dst: &mut QLane) {
    for (d, &x) in dst.iter_mut().zip(src) {
        *d = quantize(x);
    }
}

#[inline(always)]
pub(super) fn dequantize_lane(src: &QLane, dst: &mut [f32; BATCH]) {
    for (d, &q) in dst.iter_mut().zip(src) {
        *d = dequantize(q);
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
}
