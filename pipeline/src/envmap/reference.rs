//! The exact (f64) glossy reflection the Figure 7 shaders approximate, per shading point:
//! what a reference renderer evaluates with the exact geometry, to measure the maps.
//!
//! A [`GlossyBlend`] is a list of Phong exponents (sharpest first) and the weight rule of
//! its shader; [`GlossyBlend::shade`] reflects `w_O` about `n`, integrates each lobe
//! exactly against the sky ([`Sky::lobe`]) and blends piecewise-linearly, then clamps as
//! the shader does (`texture` clamps each lookup to [-1, 1], the fragment to [0, 1]):
//!
//! * `glossy.tsh` is [`GlossyBlend::paper`]`(e_sharp, e_blurred)`: weight
//!   `min(1, [w_I . n]+ + [w_O . n]+)`, `lerp(sharp, blurred, weight)`;
//! * `glossy3.tsh` is [`GlossyBlend::three`]`(e0, e1, e2)`: weight half that sum,
//!   `lerp(lerp(m0, m1, min(2w, 1)), m2, max(2w - 1, 0))`;
//! * a single map (`texture env 0`) is [`GlossyBlend::single`]`(e)`.
//!
//! The difference between this and a rendered pixel is the method's whole error: texel
//! interpolation of the prefiltered map (measured in `docs/glossy.md`) plus per-vertex
//! interpolation of `r` and of the weights across the tessellated surface.

use glam::{DVec3, DVec4};

use super::sky::Sky;
use crate::exact::{ExactShading, LightSample, SurfacePoint};

/// How the blend weight comes from the geometry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Weight {
    /// `min(1, [w_I . n]+ + [w_O . n]+)` (the paper's Figure 7, `glossy.tsh`).
    Sum,
    /// Half of `[w_I . n]+ + [w_O . n]+` (`glossy3.tsh`).
    HalfSum,
    /// No blend: the first map only.
    None,
}

#[derive(Clone, Debug, PartialEq)]
pub struct GlossyBlend {
    /// Phong exponents of the maps, sharpest first (1 to 3 of them).
    pub exponents: Vec<f64>,
    pub weight: Weight,
}

impl GlossyBlend {
    pub fn single(e: f64) -> GlossyBlend {
        GlossyBlend {
            exponents: vec![e],
            weight: Weight::None,
        }
    }

    pub fn paper(sharp: f64, blurred: f64) -> GlossyBlend {
        GlossyBlend {
            exponents: vec![sharp, blurred],
            weight: Weight::Sum,
        }
    }

    pub fn three(sharp: f64, mid: f64, blurred: f64) -> GlossyBlend {
        GlossyBlend {
            exponents: vec![sharp, mid, blurred],
            weight: Weight::HalfSum,
        }
    }

    /// The blend weight in [0, 1] for unit `n`, `w_i`, `w_o`.
    pub fn weight(&self, n: DVec3, w_i: DVec3, w_o: DVec3) -> f64 {
        let sum = n.dot(w_i).max(0.0) + n.dot(w_o).max(0.0);
        match self.weight {
            Weight::Sum => sum.min(1.0),
            Weight::HalfSum => (0.5 * sum).min(1.0),
            Weight::None => 0.0,
        }
    }

    /// The exact colour at a point with normal `n`, direction to the light `w_i` and to the
    /// eye `w_o` (any lengths; degenerate vectors fall back as the vertex stage does: `n`
    /// to `w_o`, `w_o` and `w_i` to `n`), clamped to [0, 1] as the fragment is.
    pub fn shade(&self, sky: &Sky, n: DVec3, w_i: DVec3, w_o: DVec3) -> [f64; 3] {
        let w_o = w_o.try_normalize().unwrap_or(DVec3::Z);
        let n = n.try_normalize().unwrap_or(w_o);
        let w_i = w_i.try_normalize().unwrap_or(n);
        let r = n * (2.0 * n.dot(w_o)) - w_o;
        let w = self.weight(n, w_i, w_o);
        let map = |e: f64| sky.lobe(r, e).map(|v| v.clamp(-1.0, 1.0));
        let lerp = |a: [f64; 3], b: [f64; 3], t: f64| -> [f64; 3] {
            std::array::from_fn(|c| a[c] * (1.0 - t) + b[c] * t)
        };
        let out = match self.exponents.as_slice() {
            [] => [0.0; 3],
            [e] => map(*e),
            [a, b] => lerp(map(*a), map(*b), w),
            [a, b, c, ..] => lerp(
                lerp(map(*a), map(*b), (2.0 * w).min(1.0)),
                map(*c),
                (2.0 * w - 1.0).max(0.0),
            ),
        };
        out.map(|v| v.clamp(0.0, 1.0))
    }
}

/// The plug-in for [`crate::reference`]: a shader material declared with
/// `reference = { glossy = [...], weight = "...", sky = "...", light = L }` in its scene
/// (see `examples/scenes/README.md`) is shaded by its [`GlossyBlend`] with the exact
/// surface normal, `w_O` and light `L`'s `w_I` of the reference ray's hit.
#[derive(Clone, Debug)]
pub struct GlossyReference {
    pub blend: GlossyBlend,
    pub sky: Sky,
    /// The light whose `w_I` the weight reads.
    pub light: u32,
}

impl ExactShading for GlossyReference {
    fn shade(&self, at: &SurfacePoint, lights: &[LightSample]) -> DVec4 {
        let w_i = lights.get(self.light as usize).map_or(at.normal, |l| l.wi);
        let [r, g, b] = self.blend.shade(&self.sky, at.normal, w_i, at.wo);
        DVec4::new(r, g, b, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envmap::{sample_direction, EnvLayout, EnvSpec};
    use crate::texture::Filter;

    #[test]
    fn weights_follow_the_shaders() {
        let g = GlossyBlend::paper(1000.0, 10.0);
        let n = DVec3::Y;
        // Light and eye overhead: the sum is 2, clamped to 1.
        assert_eq!(g.weight(n, DVec3::Y, DVec3::Y), 1.0);
        // Grazing eye, light below: weight 0, the sharp map alone.
        assert_eq!(g.weight(n, -DVec3::Y, DVec3::X), 0.0);
        let h = GlossyBlend::three(1000.0, 100.0, 10.0);
        assert_eq!(h.weight(n, DVec3::Y, DVec3::X), 0.5);
    }

    #[test]
    fn degenerate_vectors_give_finite_colours() {
        let sky = Sky::day();
        for g in [
            GlossyBlend::single(100.0),
            GlossyBlend::paper(1000.0, 10.0),
            GlossyBlend::three(1000.0, 100.0, 10.0),
        ] {
            for (n, wi, wo) in [
                (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO),
                (DVec3::splat(f64::NAN), DVec3::Y, DVec3::Z),
                (DVec3::Y, DVec3::splat(f64::INFINITY), -DVec3::Y),
            ] {
                let c = g.shade(&sky, n, wi, wo);
                assert!(c.iter().all(|v| v.is_finite()), "{g:?}: {c:?}");
            }
        }
    }

    /// The map-based blend (f32 lookups of real maps, the shader's formula) against the
    /// exact blend at random geometry: within the lookup bound of the blurriest map's
    /// neighbours (n = 32 cube, e = 100 and 10: measured max 1.1e-2 and 1.6e-3).
    #[test]
    fn map_blend_matches_the_exact_blend() {
        let sky = Sky::day();
        let build = |e: f64| {
            EnvSpec {
                sky: sky.clone(),
                layout: EnvLayout::Cube,
                size: 32,
                exponent: Some(e),
                filter: Filter::Bilinear,
            }
            .build()
            .unwrap()
        };
        let (sharp, blur) = (build(100.0), build(10.0));
        let g = GlossyBlend::paper(100.0, 10.0);
        let mut seed = 0x1234_5678_9abc_def1u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut worst = 0.0f64;
        for _ in 0..200 {
            let n = DVec3::new(next(), next(), next()).normalize();
            let w_o = DVec3::new(next(), next(), next()).normalize();
            let w_i = DVec3::new(0.5, 0.55, 0.65).normalize();
            let exact = g.shade(&sky, n, w_i, w_o);
            let r = n * (2.0 * n.dot(w_o)) - w_o;
            let w = g.weight(n, w_i, w_o);
            let (a, b) = (sample_direction(&sharp, r), sample_direction(&blur, r));
            for c in 0..3 {
                let m = |x: f32| (x as f64).clamp(-1.0, 1.0);
                let got = (m(a[c]) * (1.0 - w) + m(b[c]) * w).clamp(0.0, 1.0);
                worst = worst.max((got - exact[c]).abs());
            }
        }
        assert!(worst < 1.5e-2, "max {worst}");
    }
}
