//! Factor textures: scaling into the stack's range, 8-bit quantisation, PNG bytes.
//!
//! # Scaling
//!
//! Term `i` is stored as two textures `G_i = g_i / a_i`, `H_i = h_i / b_i` with
//! `a_i b_i = 2^{e_i}`, so that `g_i h_i = 2^{e_i} G_i H_i` and the shader applies the
//! factor with the shift state alone. With `q_i = max|g_i| max|h_i|`, `e_i = ceil(log2 q_i)`
//! and the split `a_i = max|g_i| sqrt(2^{e_i}/q_i)`, `b_i = max|h_i| sqrt(2^{e_i}/q_i)`
//! balances the two textures: each peaks at `sqrt(q_i / 2^{e_i})`, in `(1/sqrt 2, 1]`.
//! **Precision cost** of the power of two: at most half a bit of each texture's range.
//!
//! The whole sum is shifted down by `2^K` with `2^K >= sum_i 2^{e_i}` (plus a diffuse
//! term's `2^D` in equation 7): since `|G_i|, |H_i| <= 1` (also under bilinear filtering,
//! which only forms convex combinations), no product, partial sum or lerp of the shader
//! can leave `[-1, 1]`, so the per-op clamp never changes a value. The final
//! `lighting 0; shift K; modulate` scales back (and the fragment's `[0, 1]` clamp is
//! the only saturation). In highp the `2^-K` costs nothing (f32); in a lowp engine each
//! unit of `K` above `log2 max f_R` costs one bit of absolute precision.
//!
//! # Byte mapping (as [`crate::texture`] decodes RGBA8)
//!
//! * Term 0 is **unsigned**: byte `c = round(255 G)`, read back as `c / 255`. Rounding-level
//!   negatives of the SVD (below `1e-6` of the peak) are clamped to 0 first; a term 0 with
//!   real negatives (possible after imputation) is stored signed instead, and
//!   [`TermTextures::signed`] says so.
//! * Terms 1.. are **signed**: `c = round(127.5 (G + 1))`, read back as `c / 127.5 - 1`
//!   (load them with format `signed`). Zero is not representable: 127 and 128 read as
//!   `∓1/255`.
//!
//! The value goes to r, g and b; alpha is the byte 255 (1 in either format). The PNG's
//! first row is `t = 0` (row-major `t * R + s`).
//!
//! # Quantisation error
//!
//! A texel is off by at most `δ = 0.5/255` (unsigned) or `1/255` (signed); with
//! `|G|, |H| <= 1` the term is off by at most `2^{e_i} (δ_G + δ_H + δ_G δ_H)`, and
//! [`Encoded::quantisation_bound`] sums that over the terms.

use super::factor::{Factors, Table};

/// One term's two textures.
#[derive(Clone, Debug)]
pub struct TermTextures {
    pub signed: bool,
    /// `g_i h_i = 2^exponent G_i H_i`.
    pub exponent: i32,
    /// One byte per texel, `t * R + s`.
    pub g: Vec<u8>,
    pub h: Vec<u8>,
}

/// All kept terms of one BRDF, ready to write and to shade with.
#[derive(Clone, Debug)]
pub struct Encoded {
    pub resolution: usize,
    pub terms: Vec<TermTextures>,
}

/// Exponents stay where `2^e` is a normal f64/f32 and the shifts can reach.
const MIN_EXPONENT: i32 = -60;
const MAX_EXPONENT: i32 = 60;

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

/// The byte of value `v` (clamped to the format's range).
pub fn encode_byte(v: f64, signed: bool) -> u8 {
    let x = if signed {
        (v.clamp(-1.0, 1.0) + 1.0) * 127.5
    } else {
        v.clamp(0.0, 1.0) * 255.0
    };
    x.round().clamp(0.0, 255.0) as u8
}

/// The value the pipeline's sampler reads for byte `c` (same f32 arithmetic).
pub fn decode_byte(c: u8, signed: bool) -> f32 {
    if signed {
        c as f32 / 127.5 - 1.0
    } else {
        c as f32 / 255.0
    }
}

/// Largest rounding error of one texel.
pub fn step_error(signed: bool) -> f64 {
    if signed {
        1.0 / 255.0
    } else {
        0.5 / 255.0
    }
}

impl Encoded {
    pub fn new(factors: &Factors) -> Encoded {
        let terms = factors
            .g
            .iter()
            .zip(&factors.h)
            .enumerate()
            .map(|(i, (g, h))| encode_term(g, h, i > 0 || has_negatives(g, h)))
            .collect();
        Encoded {
            resolution: factors.resolution,
            terms,
        }
    }

    /// `sum_i 2^{e_i}`: a bound on `|sum_i g_i h_i|` as the shader can form it.
    pub fn magnitude_bound(&self) -> f64 {
        self.terms.iter().map(|t| 2f64.powi(t.exponent)).sum()
    }

    /// A bound on `|sum_i 2^{e_i} G'_i H'_i - sum_i g_i h_i|` at any texel (`'`: decoded).
    pub fn quantisation_bound(&self) -> f64 {
        self.terms
            .iter()
            .map(|t| {
                let d = step_error(t.signed);
                2f64.powi(t.exponent) * (2.0 * d + d * d)
            })
            .sum()
    }

    /// The decoded `2^{e_i} G'_i H'_i` summed over the first `terms` terms.
    pub fn reconstruct(&self, terms: usize, row: usize, col: usize) -> f64 {
        self.terms
            .iter()
            .take(terms)
            .map(|t| {
                let g = decode_byte(t.g[row], t.signed) as f64;
                let h = decode_byte(t.h[col], t.signed) as f64;
                2f64.powi(t.exponent) * g * h
            })
            .sum()
    }
}

impl Encoded {
    /// The relative Frobenius error over valid samples of the decoded 8-bit reconstruction
    /// with the first `terms` terms (compare [`crate::brdf::FitReport::relative`]).
    pub fn quantised_relative(&self, table: &Table, terms: usize) -> f64 {
        let n = table.side();
        let (mut e2, mut f2) = (0.0, 0.0);
        for row in 0..n {
            for col in 0..n {
                if table.valid[row * n + col] {
                    let f = table.get(row, col);
                    let e = f - self.reconstruct(terms, row, col);
                    e2 += e * e;
                    f2 += f * f;
                }
            }
        }
        if f2 > 0.0 {
            (e2 / f2).sqrt()
        } else {
            0.0
        }
    }
}

/// Term 0 is stored unsigned unless it has negatives beyond rounding (the plain SVD of a
/// nonnegative table never has; an imputed fit may).
fn has_negatives(g: &[f64], h: &[f64]) -> bool {
    let tiny = |v: &[f64]| 1e-6 * max_abs(v);
    g.iter().any(|&x| x < -tiny(g)) || h.iter().any(|&x| x < -tiny(h))
}

/// `(e_i, a_i, b_i)` of one term (see the module docs): `g h = 2^e (g / a) (h / b)` with
/// `|g / a|, |h / b| <= 1`; `None` for a zero (or non-finite) term.
pub fn term_scale(g: &[f64], h: &[f64]) -> Option<(i32, f64, f64)> {
    let (mg, mh) = (max_abs(g), max_abs(h));
    let q = mg * mh;
    if !(q > 0.0 && q.is_finite()) {
        return None;
    }
    let exponent = (q.log2().ceil() as i32).clamp(MIN_EXPONENT, MAX_EXPONENT);
    let balance = (2f64.powi(exponent) / q).sqrt();
    Some((exponent, mg * balance, mh * balance))
}

/// The exponent a zero term is given (its textures hold the format's nearest value to 0).
pub const ZERO_TERM_EXPONENT: i32 = MIN_EXPONENT;

fn encode_term(g: &[f64], h: &[f64], signed: bool) -> TermTextures {
    let Some((exponent, a, b)) = term_scale(g, h) else {
        // A zero term: the textures hold the format's nearest value to 0.
        return TermTextures {
            signed,
            exponent: MIN_EXPONENT,
            g: vec![encode_byte(0.0, signed); g.len()],
            h: vec![encode_byte(0.0, signed); h.len()],
        };
    };
    TermTextures {
        signed,
        exponent,
        g: g.iter().map(|x| encode_byte(x / a, signed)).collect(),
        h: h.iter().map(|x| encode_byte(x / b, signed)).collect(),
    }
}

/// A PNG of a factor texture (`R x R`, value in r, g, b; alpha 255).
pub fn png(resolution: usize, bytes: &[u8]) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    if bytes.len() != resolution * resolution {
        return Err(format!(
            "{} texels for a {resolution}x{resolution} texture",
            bytes.len()
        ));
    }
    let rgba: Vec<u8> = bytes.iter().flat_map(|&c| [c, c, c, 255]).collect();
    let mut out = Vec::new();
    let side = u32::try_from(resolution).map_err(|e| e.to_string())?;
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&rgba, side, side, image::ExtendedColorType::Rgba8)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_round_trip_within_half_a_step() {
        for signed in [false, true] {
            let lo = if signed { -1.0 } else { 0.0 };
            for k in 0..=1000 {
                let v = lo + (1.0 - lo) * k as f64 / 1000.0;
                let back = decode_byte(encode_byte(v, signed), signed) as f64;
                assert!(
                    (back - v).abs() <= step_error(signed) + 1e-7,
                    "{v} {signed}"
                );
            }
        }
        assert_eq!(encode_byte(f64::NAN, true), encode_byte(-1.0, true));
    }

    #[test]
    fn terms_are_balanced_powers_of_two() {
        let g = vec![0.5, -3.0, 1.0];
        let h = vec![0.1, 0.2, -0.05];
        let t = encode_term(&g, &h, true);
        // q = 3 * 0.2 = 0.6 -> e = 0.
        assert_eq!(t.exponent, 0);
        let gmax =
            t.g.iter()
                .map(|&c| decode_byte(c, true).abs())
                .fold(0.0, f32::max);
        let hmax =
            t.h.iter()
                .map(|&c| decode_byte(c, true).abs())
                .fold(0.0, f32::max);
        assert!((gmax - hmax).abs() < 0.01 && gmax > 0.70 && gmax <= 1.0);
    }
}
