//! The exact (f64) bump-mapped environment reflection that `tests/shaders/bump-reflect.tsh`
//! (scene `examples/scenes/bump-env.toml`, paper section 4.6) approximates, per pixel.
//!
//! The shader's intended formula, evaluated without its approximations:
//!
//! * slopes `(s_u, s_v) = a (cos(k u) sin(k v), sin(k u) cos(k v))`, `k = 2 pi cells`: the
//!   exact derivative of the height field that [`crate::texture::Procedural::Bumps`] samples
//!   at texel centres, here evaluated at the pixel's own `uv` (no texel grid, no bilinear
//!   filtering of the slopes);
//! * `n' = n + s_u t + s_v b` in the reference's exact surface frame, with `b = t x n` as the
//!   vertex stage defines texgen `b` ([`crate::exact::SurfacePoint::bitangent`] is
//!   `n x t`, the opposite sign), then normalised exactly (the shader takes one Newton step);
//! * `r = 2 (n'.w_O) n' - w_O` (the shader computes `r / 2` from the interpolated vectors);
//! * the map's value in direction `r`: the env texture is prefiltered with a Phong lobe of
//!   exponent `e` (1000 in the scene), so the reference is the exact lobe integral
//!   [`Sky::lobe`]`(r, e)`, not the radiance (`exponent = None` gives the radiance, for an
//!   unfiltered map). Clamped to [-1, 1] as `texture` clamps, times the shader's constant
//!   tint, clamped to [0, 1] as the fragment is.
//!
//! What the difference to a render is made of is measured in `docs/glossy.md`.

use glam::{DVec2, DVec3, DVec4};

use super::sky::Sky;
use crate::exact::{ExactShading, LightSample, SurfacePoint};

/// The `bumps` procedural height field's parameters (as in its texture definition).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bumps {
    pub cells: u32,
    pub amplitude: f64,
}

impl Bumps {
    /// The exact slopes `(dh/du, dh/dv)` at `uv`: what the texture stores at texel centres.
    pub fn slopes(&self, uv: DVec2) -> DVec2 {
        let k = std::f64::consts::TAU * self.cells.max(1) as f64;
        let (su, cu) = (k * uv.x).sin_cos();
        let (sv, cv) = (k * uv.y).sin_cos();
        DVec2::new(self.amplitude * cu * sv, self.amplitude * su * cv)
    }
}

/// The reference model of a bump-mapped mirror (the plug-in for [`crate::reference`]).
#[derive(Clone, Debug)]
pub struct BumpReflection {
    pub sky: Sky,
    /// The map's prefiltering exponent; `None`: the unfiltered radiance.
    pub exponent: Option<f64>,
    pub bumps: Bumps,
    /// The constant the shader multiplies the lookup by.
    pub tint: [f64; 3],
}

impl BumpReflection {
    /// The exactly normalised perturbed normal at `at` (falls back to the unperturbed
    /// normal if the tilt cancels it, which a slope amplitude under 1 cannot do).
    pub fn normal(&self, at: &SurfacePoint) -> DVec3 {
        let s = self.bumps.slopes(at.uv);
        let b = at.tangent.cross(at.normal);
        (at.normal + at.tangent * s.x + b * s.y)
            .try_normalize()
            .unwrap_or(at.normal)
    }

    /// The mirror direction of `w_O` about the perturbed normal.
    pub fn reflection(&self, at: &SurfacePoint) -> DVec3 {
        let n = self.normal(at);
        n * (2.0 * n.dot(at.wo)) - at.wo
    }

    /// The colour in [0, 1] at `at`.
    pub fn color(&self, at: &SurfacePoint) -> [f64; 3] {
        let r = self.reflection(at);
        let map = match self.exponent {
            Some(e) => self.sky.lobe(r, e),
            None => self.sky.radiance(r),
        };
        std::array::from_fn(|c| {
            let v = map[c].clamp(-1.0, 1.0) * self.tint[c];
            if v.is_finite() {
                v.clamp(0.0, 1.0)
            } else {
                0.0
            }
        })
    }
}

impl ExactShading for BumpReflection {
    fn shade(&self, at: &SurfacePoint, _lights: &[LightSample]) -> DVec4 {
        let [r, g, b] = self.color(at);
        DVec4::new(r, g, b, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envmap::reference::GlossyBlend;
    use crate::texture::{Format, Procedural};

    fn point(normal: DVec3, tangent: DVec3, wo: DVec3, uv: DVec2) -> SurfacePoint {
        SurfacePoint {
            position: DVec3::ZERO,
            normal,
            tangent,
            bitangent: normal.cross(tangent),
            uv,
            color: DVec4::ONE,
            wo,
            object: 0,
        }
    }

    /// The slopes are the ones the procedural texture stores at its texel centres.
    #[test]
    fn slopes_match_the_procedural_texture() {
        let (w, h) = (64, 32);
        let texels = Procedural::Bumps {
            cells: 5,
            amplitude: 0.3,
        }
        .texels(w, h, Format::Float)
        .unwrap();
        let b = Bumps {
            cells: 5,
            amplitude: 0.3,
        };
        for (idx, t) in texels.iter().enumerate() {
            let (i, j) = (idx as u32 % w, idx as u32 / w);
            let uv = DVec2::new((i as f64 + 0.5) / w as f64, (j as f64 + 0.5) / h as f64);
            let s = b.slopes(uv);
            assert!((s.x - t[0] as f64).abs() < 1e-5, "{s} {t:?}");
            assert!((s.y - t[1] as f64).abs() < 1e-5, "{s} {t:?}");
        }
    }

    /// Zero amplitude: exactly the single-map glossy mirror reference times the tint.
    #[test]
    fn flat_bumps_are_the_glossy_mirror() {
        let sky = Sky::day();
        let model = BumpReflection {
            sky: sky.clone(),
            exponent: Some(1000.0),
            bumps: Bumps {
                cells: 10,
                amplitude: 0.0,
            },
            tint: [1.0; 3],
        };
        let mirror = GlossyBlend::single(1000.0);
        for k in 0..50 {
            let a = k as f64 * 0.37;
            let n = DVec3::new(a.cos(), (1.3 * a).sin(), a.sin()).normalize();
            let t = n.any_orthonormal_vector();
            let wo = DVec3::new(0.2, 0.3, 1.0).normalize();
            let at = point(n, t, wo, DVec2::new(0.1 * a, 0.05 * a));
            let got = model.color(&at);
            let want = mirror.shade(&sky, n, n, wo);
            for c in 0..3 {
                assert!((got[c] - want[c]).abs() < 1e-12, "{got:?} {want:?}");
            }
        }
    }

    /// The tilt goes along t for s_u and along t x n for s_v, and the normal stays unit.
    #[test]
    fn tilt_follows_the_shader_frame() {
        let model = BumpReflection {
            sky: Sky::day(),
            exponent: None,
            bumps: Bumps {
                cells: 1,
                amplitude: 0.3,
            },
            tint: [1.0; 3],
        };
        // u = 0, v = 1/4: s = (0.3, 0).
        let at = point(DVec3::Z, DVec3::X, DVec3::Z, DVec2::new(0.0, 0.25));
        let n = model.normal(&at);
        assert!((n - DVec3::new(0.3, 0.0, 1.0).normalize()).length() < 1e-12);
        // u = 1/4, v = 0: s = (0, 0.3), along t x n = x cross z = -y.
        let at = point(DVec3::Z, DVec3::X, DVec3::Z, DVec2::new(0.25, 0.0));
        let n = model.normal(&at);
        assert!((n - DVec3::new(0.0, -0.3, 1.0).normalize()).length() < 1e-12);
        let r = model.reflection(&at);
        assert!((r.length() - 1.0).abs() < 1e-12);
        let c = model.color(&point(
            DVec3::splat(f64::NAN),
            DVec3::ZERO,
            DVec3::Z,
            DVec2::ZERO,
        ));
        assert!(c.iter().all(|v| v.is_finite()));
    }
}
