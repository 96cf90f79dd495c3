//! Environment maps: an analytic sky ([`sky`]), prefiltered with Phong lobes of chosen
//! widths into cube or dual-paraboloid maps ([`layout`]), sampled by direction.
//! [`reference`](mod@reference) holds the exact glossy shading the Figure 7 shaders approximate, plugged
//! into [`crate::reference`] by a material's `reference = { glossy = [...] }`.
//!
//! # Building
//!
//! [`EnvSpec::build`] evaluates, at every texel centre's direction `d`, the *exact* lobe
//! integral [`Sky::lobe`]`(d, e)` (or the radiance `L(d)` itself for an unfiltered map):
//! prefiltering by the lobe costs a few 1D quadratures per texel instead of a convolution
//! of a sampled map, and a map texel carries no error of its own, so the whole lookup
//! error is the map's interpolation between texel centres (measured in
//! `docs/glossy.md`). Rows are built in parallel (rayon).
//!
//! # Storage
//!
//! One level of `(n + 2)` x `faces * (n + 2)` float texels: face `f` is rows
//! `f * (n + 2) ..`, each face with a one-texel border holding the directions just past
//! its edge (the face plane extended for the cube, the other hemisphere for the
//! paraboloid), so that a bilinear lookup anywhere on a face reads four valid texels and
//! the value is continuous across face edges up to the border's interpolation.
//!
//! # Sampling
//!
//! A map of shape [`Shape::Cube`] or [`Shape::DualParaboloid`] is an ordinary
//! [`Texture`] looked up by direction; the sampler ([`crate::texture::shape`]) picks the
//! face and filters within it.
//!
//! The flat layouts `paraboloid-front` and `paraboloid-back` are ordinary 2D textures of
//! one face (`n` x `n`, no border, clamp), for the paper's route: texgen `r` and a
//! projective texture matrix that computes `s = (r_x + 1 + r_z) / (2 (1 + r_z))` (see
//! `examples/scenes/README.md`).

pub mod bump;
pub mod reference;
pub mod sky;

use glam::DVec3;
use rayon::prelude::*;

pub use crate::texture::layout;
pub use crate::texture::shape::{sample, sample_direction, Shape};
use crate::texture::{Filter, Format, Texture, TextureError, Wrap};
pub use sky::{Cap, Sky, SKY_NAMES};

/// The layouts an environment texture can be built in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvLayout {
    Cube,
    DualParaboloid,
    /// One flat face of the dual paraboloid: +z (front) or -z (back).
    ParaboloidFront,
    ParaboloidBack,
}

/// Largest face side of a built environment map.
pub const MAX_ENV_SIZE: u32 = 512;

/// An environment texture to build: sky, layout, face side, lobe exponent.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvSpec {
    pub sky: Sky,
    pub layout: EnvLayout,
    /// Face side `n` in texels, 1 to [`MAX_ENV_SIZE`].
    pub size: u32,
    /// Phong exponent of the prefiltering lobe; `None` stores the radiance unfiltered.
    pub exponent: Option<f64>,
    /// `nearest` or `bilinear` (trilinear is read as bilinear: the maps have no mipmaps).
    pub filter: Filter,
}

impl EnvSpec {
    /// The value the map stores for direction `d`.
    pub fn value(&self, d: DVec3) -> [f64; 3] {
        match self.exponent {
            Some(e) => self.sky.lobe(d, e),
            None => self.sky.radiance(d),
        }
    }

    pub fn build(&self) -> Result<Texture, TextureError> {
        let n = self.size;
        if n == 0 {
            return Err(TextureError::Empty);
        }
        if n > MAX_ENV_SIZE {
            return Err(TextureError::TooLarge {
                width: n,
                height: n,
            });
        }
        let filter = if self.filter == Filter::Nearest {
            Filter::Nearest
        } else {
            Filter::Bilinear
        };
        let texel = |d: DVec3| {
            let v = self.value(d);
            [v[0] as f32, v[1] as f32, v[2] as f32, 1.0]
        };
        let nf = n as f64;
        let (shape, faces, border) = match self.layout {
            EnvLayout::Cube => (Shape::Cube, layout::CUBE_FACES, 1),
            EnvLayout::DualParaboloid => (Shape::DualParaboloid, layout::PARABOLOID_FACES, 1),
            EnvLayout::ParaboloidFront | EnvLayout::ParaboloidBack => (Shape::Flat, 1, 0),
        };
        let side = n + 2 * border;
        let height = faces * side;
        let texels: Vec<[f32; 4]> = (0..height)
            .into_par_iter()
            .flat_map_iter(|row| {
                let (face, j) = (row / side, row % side);
                let t = (j as f64 - border as f64 + 0.5) / nf;
                (0..side).map(move |i| {
                    let s = (i as f64 - border as f64 + 0.5) / nf;
                    let d = match self.layout {
                        EnvLayout::Cube => layout::cube_direction(face, s, t),
                        EnvLayout::DualParaboloid => layout::paraboloid_direction(face, s, t),
                        EnvLayout::ParaboloidFront => layout::paraboloid_direction(0, s, t),
                        EnvLayout::ParaboloidBack => layout::paraboloid_direction(1, s, t),
                    };
                    texel(d)
                })
            })
            .collect();
        let mut tex = Texture::new(side, height, texels, Format::Float, filter, Wrap::Clamp)?;
        tex.shape = shape;
        Ok(tex)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(layout: EnvLayout, size: u32, exponent: Option<f64>, filter: Filter) -> EnvSpec {
        EnvSpec {
            sky: Sky::day(),
            layout,
            size,
            exponent,
            filter,
        }
    }

    fn stored(tex: &Texture, face: u32, i: usize, j: usize) -> [f32; 4] {
        let side = tex.levels[0].width as usize;
        tex.levels[0].texels[(face as usize * side + j + 1) * side + i + 1]
    }

    #[test]
    fn nearest_lookups_hit_hand_computed_texels() {
        // Cube n = 4, face +y (2), texel (1, 2): s = 0.375, t = 0.625, sc = -0.25,
        // tc = 0.25, so its centre direction is (-0.25, 1, 0.25).
        let cube = spec(EnvLayout::Cube, 4, Some(10.0), Filter::Nearest)
            .build()
            .unwrap();
        assert_eq!(cube.shape, Shape::Cube);
        assert_eq!((cube.width(), cube.height()), (6, 36));
        let d = DVec3::new(-0.25, 1.0, 0.25);
        let want = stored(&cube, 2, 1, 2);
        assert_eq!(sample_direction(&cube, d), want);
        let exact = Sky::day().lobe(d, 10.0);
        for c in 0..3 {
            assert!((want[c] as f64 - exact[c]).abs() < 1e-6);
        }
        // Dual paraboloid n = 4, back face (1), texel (1, 2): x = -0.25, y = 0.25,
        // rho^2 = 0.125, direction (-0.5, 0.5, -0.875) / 1.125.
        let para = spec(EnvLayout::DualParaboloid, 4, None, Filter::Nearest)
            .build()
            .unwrap();
        assert_eq!((para.width(), para.height()), (6, 12));
        let d = DVec3::new(-0.5, 0.5, -0.875) / 1.125;
        assert_eq!(sample_direction(&para, d), stored(&para, 1, 1, 2));
        let r = Sky::day().radiance(d);
        assert!((stored(&para, 1, 1, 2)[2] as f64 - r[2]).abs() < 1e-6);
    }

    #[test]
    fn bilinear_at_a_texel_centre_is_that_texel() {
        let cube = spec(EnvLayout::Cube, 8, Some(1.0), Filter::Bilinear)
            .build()
            .unwrap();
        // Face -z (5), texel (2, 5): s = 2.5 / 8, t = 5.5 / 8.
        let d = layout::cube_direction(5, 2.5 / 8.0, 5.5 / 8.0);
        let got = sample_direction(&cube, d);
        let want = stored(&cube, 5, 2, 5);
        for c in 0..4 {
            assert!((got[c] - want[c]).abs() < 1e-5, "{got:?} vs {want:?}");
        }
    }

    /// Directions just either side of the paraboloid seam (z = 0) and of the cube face
    /// edges give values as close as neighbours within one face do.
    #[test]
    fn seams_are_continuous() {
        for layout in [EnvLayout::DualParaboloid, EnvLayout::Cube] {
            let tex = spec(layout, 32, Some(10.0), Filter::Bilinear)
                .build()
                .unwrap();
            let mut worst = 0.0f32;
            for k in 0..64 {
                let phi = k as f64 / 64.0 * std::f64::consts::TAU;
                let h = DVec3::new(phi.cos(), phi.sin(), 0.0);
                let eps = 1e-4;
                let edges = match layout {
                    // Across z = 0.
                    EnvLayout::DualParaboloid => vec![(h + DVec3::Z * eps, h - DVec3::Z * eps)],
                    // Across the +x / +z face edge and the +y / +x edge.
                    _ => {
                        let a = DVec3::new(1.0, phi.sin() * 0.9, 1.0);
                        let b = DVec3::new(1.0, 1.0, phi.sin() * 0.9);
                        vec![
                            (a + DVec3::X * eps, a + DVec3::Z * eps),
                            (b + DVec3::X * eps, b + DVec3::Y * eps),
                        ]
                    }
                };
                for (p, q) in edges {
                    let (a, b) = (sample_direction(&tex, p), sample_direction(&tex, q));
                    for c in 0..3 {
                        worst = worst.max((a[c] - b[c]).abs());
                    }
                }
            }
            // A lobe of e = 10 changes by well under 1e-2 over 2e-4 rad; the seam may add
            // the border's interpolation error (measured: about 1e-3 at n = 32).
            assert!(worst < 5e-3, "{layout:?}: jump {worst}");
        }
    }

    /// Prefiltered lookups against the exact lobe integral at random directions.
    /// Bounds are the measured maxima (docs/glossy.md) with a margin.
    #[test]
    fn lookups_match_the_exact_integral_within_bounds() {
        let sky = Sky::day();
        for (layout, n, e, bound) in [
            (EnvLayout::Cube, 16, 1.0, 3e-3),
            (EnvLayout::DualParaboloid, 16, 1.0, 6e-3),
            (EnvLayout::Cube, 16, 10.0, 1.2e-2),
            (EnvLayout::DualParaboloid, 32, 10.0, 1.2e-2),
        ] {
            let tex = spec(layout, n, Some(e), Filter::Bilinear).build().unwrap();
            let mut worst = 0.0f64;
            let mut seed = 0x9e37_79b9_7f4a_7c15u64;
            let mut next = || {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
            };
            for _ in 0..400 {
                let d = DVec3::new(next(), next(), next());
                let d = d.try_normalize().unwrap_or(DVec3::Z);
                let got = sample_direction(&tex, d);
                let want = sky.lobe(d, e);
                for c in 0..3 {
                    worst = worst.max((got[c] as f64 - want[c]).abs());
                }
            }
            assert!(worst < bound, "{layout:?} n {n} e {e}: max error {worst}");
        }
    }

    #[test]
    fn degenerate_directions_give_finite_values() {
        for layout in [EnvLayout::Cube, EnvLayout::DualParaboloid] {
            for filter in [Filter::Nearest, Filter::Bilinear] {
                let tex = spec(layout, 4, Some(1.0), filter).build().unwrap();
                for c in [
                    [0.0; 4],
                    [f32::NAN, 0.0, 0.0, 1.0],
                    [f32::INFINITY, f32::NEG_INFINITY, 0.0, 0.0],
                    [1e-40, 0.0, -1e-40, 1.0],
                    [3e38, 3e38, 3e38, 1.0],
                ] {
                    let v = tex.sample(c, 0.0);
                    assert!(v.iter().all(|x| x.is_finite()), "{layout:?} {c:?}: {v:?}");
                }
                // Zero looks up +z.
                assert_eq!(
                    tex.sample([0.0; 4], 0.0),
                    tex.sample([0.0, 0.0, 1.0, 1.0], 0.0)
                );
            }
        }
    }

    #[test]
    fn lane_sampling_equals_single_samples() {
        let tex = spec(EnvLayout::DualParaboloid, 8, Some(10.0), Filter::Bilinear)
            .build()
            .unwrap();
        const N: usize = 16;
        let coords: [[f32; N]; 4] = [
            std::array::from_fn(|i| (i as f32 * 0.7).sin()),
            std::array::from_fn(|i| (i as f32 * 1.3).cos()),
            std::array::from_fn(|i| i as f32 * 0.1 - 0.8),
            [1.0; N],
        ];
        let mut out = [[0.0f32; N]; 4];
        tex.sample_lanes(coords.each_ref(), N, None, &mut out);
        for i in 0..N {
            let want = tex.sample([coords[0][i], coords[1][i], coords[2][i], 1.0], 0.0);
            for k in 0..4 {
                assert_eq!(out[k][i].to_bits(), want[k].to_bits());
            }
        }
    }

    #[test]
    fn flat_faces_are_plain_textures() {
        let front = spec(EnvLayout::ParaboloidFront, 8, None, Filter::Bilinear)
            .build()
            .unwrap();
        assert_eq!(front.shape, Shape::Flat);
        assert_eq!((front.width(), front.height()), (8, 8));
        // The projective route: s = (r_x + 1 + r_z) / (2 (1 + r_z)) for r = +z is 0.5.
        let v = front.sample([0.5, 0.5, 0.0, 1.0], 0.0);
        let cube = spec(EnvLayout::DualParaboloid, 8, None, Filter::Bilinear)
            .build()
            .unwrap();
        assert_eq!(v, cube.sample([0.0, 0.0, 1.0, 1.0], 0.0));
    }

    #[test]
    fn sizes_are_checked() {
        assert_eq!(
            spec(EnvLayout::Cube, 0, None, Filter::Bilinear).build(),
            Err(TextureError::Empty)
        );
        assert!(
            spec(EnvLayout::Cube, MAX_ENV_SIZE + 1, None, Filter::Bilinear)
                .build()
                .is_err()
        );
    }
}
