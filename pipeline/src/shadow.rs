//! Shadow maps (section 3.3 of the paper, equation 9): a depth-only pass per shadowing
//! light into a depth texture, and the light's view-projection for the projected lookups.
//!
//! # What is computed
//!
//! A light with `shadow = { .. }` gets a square map of `size` texels. Its view encloses
//! every shadow-casting object (every object unless `casts_shadow = false`), fitted to the
//! casters' vertices: a perspective frustum from a point light aimed at the casters'
//! bounding-box centre, an orthographic box along a directional light. The depth pass
//! rasterises only the casters' positions ([`crate::raster::depth_map`]) into window depth
//! `z_ndc / 2 + 1/2`, cleared to `+inf`, and only for lights whose map some drawn
//! material binds (`textures = { shadow0 = "light:0" }`).
//!
//! A coordinate set `shadow = L` is `B * P_L * V_L * world position` with the bias matrix
//! `B` taking NDC `[-1, 1]` to `[0, 1]` in s, t and r (q is the light's clip w), so in the
//! shader `depth K` (`r / q`) is the fragment's window depth seen from the light and
//! `texture shadowL K` (at `(s / q, t / q)`) the nearest stored depth: `le` gives 1 where
//! lit, the paper's comparison in the shader. `offset = [dx, dy]` shifts the lookup by
//! texels (for percentage-closer filtering written in the shader: several lookups, one
//! compare each, averaged).
//!
//! # Bias
//!
//! Applied in the depth pass, where the caster's slope in light space is known: each
//! caster triangle's stored depth is `z + bias + slope_bias * max(|dz/dx|, |dz/dy|)` (per
//! texel). A receiver sampled at a texel centre up to half a texel away in x and y differs
//! from the stored plane by at most `max(|dz/dx|, |dz/dy|)`, so `slope_bias >= 1` removes
//! the acne of nearest-texel quantisation on planar casters; `bias` covers rounding (and
//! a PCF offset of k texels needs `slope_bias >= 1 + k`). Too much bias detaches shadows
//! from their contact points (peter-panning); docs/shadows.md has the measured numbers.
//!
//! # Invariants
//!
//! * Outside the map (`(s/q, t/q)` outside `[0, 1]^2`, or `q <= 0`: behind a point light)
//!   a lookup reads `+inf` ([`crate::texture::Wrap::Border`]): lit. Because the light's
//!   view encloses every caster, this is exact: a ray from the light to such a point
//!   stays outside the volume holding the casters. The one exception is a point light
//!   within the casters' hull (its frustum cannot enclose them all): it gets a
//!   [`INSIDE_FOV`]-degree cone towards the casters' centre (straight down when it is at
//!   the centre); casters outside that cone, or nearer than its near plane, cast nothing.
//! * No NaN: every matrix is finite (degenerate fits fall back to defined ones), and a
//!   non-finite coordinate compares as lit or shadowed, never as NaN (comparisons yield 0
//!   or 1).

use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::{Mat4, Vec3, Vec4};

use crate::mesh::Mesh;
use crate::raster::{self, DepthOffset};
use crate::texture::{Filter, Format, Texture, Wrap};
use crate::vertex::{CoordSet, CoordSource, Light, LightKind};

/// Field of view of a point light that sits within its casters (degrees).
pub const INSIDE_FOV: f32 = 120.0;
/// Largest map side.
pub const MAX_MAP: u32 = 8192;

/// What a scene asks of a shadowing light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowSpec {
    /// Map side in texels.
    pub size: u32,
    /// Constant depth offset (window depth units).
    pub bias: f32,
    /// Offset per unit of the caster's depth slope (window depth per texel).
    pub slope_bias: f32,
}

impl Default for ShadowSpec {
    fn default() -> ShadowSpec {
        ShadowSpec {
            size: 1024,
            bias: 0.0005,
            slope_bias: 1.5,
        }
    }
}

/// A fitted shadowing light: its view and projection (OpenGL clip conventions).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowView {
    pub spec: ShadowSpec,
    pub view: Mat4,
    pub projection: Mat4,
    /// World to map coordinates `(s, t, r, q)`: the bias matrix times projection and view.
    pub to_map: Mat4,
}

/// `[-1, 1]` to `[0, 1]` in x, y and z: `x' = x / 2 + w / 2`.
pub fn bias_matrix() -> Mat4 {
    Mat4::from_cols(
        Vec4::new(0.5, 0.0, 0.0, 0.0),
        Vec4::new(0.0, 0.5, 0.0, 0.0),
        Vec4::new(0.0, 0.0, 0.5, 0.0),
        Vec4::new(0.5, 0.5, 0.5, 1.0),
    )
}

impl ShadowView {
    /// Map coordinates for `shadow = L, offset = [dx, dy]`: shifted by texels.
    pub fn to_map_offset(&self, offset: [f32; 2]) -> Mat4 {
        let s = self.spec.size as f32;
        // s' = s + (dx / size) q: a shift of the projected coordinate by dx texels.
        let shift = Mat4::from_cols(
            Vec4::X,
            Vec4::Y,
            Vec4::Z,
            Vec4::new(offset[0] / s, offset[1] / s, 0.0, 1.0),
        );
        shift * self.to_map
    }

    /// Fit the light's view to the casters' world-space vertices. `None` for a constant
    /// light (it has no position or direction to cast from).
    pub fn fit(light: &Light, spec: ShadowSpec, casters: &[Vec3]) -> Option<ShadowView> {
        let (view, projection) = match light.kind {
            LightKind::Constant => return None,
            LightKind::Point(p) => fit_point(p, casters),
            LightKind::Directional(d) => fit_directional(d, casters),
        };
        let (view, projection) = if view.is_finite() && projection.is_finite() {
            (view, projection)
        } else {
            // Unreachable for finite inputs; keep a defined, finite view regardless.
            (
                Mat4::look_at_rh(Vec3::Y, Vec3::ZERO, Vec3::Z),
                Mat4::orthographic_rh_gl(-1.0, 1.0, -1.0, 1.0, 0.0, 2.0),
            )
        };
        Some(ShadowView {
            spec,
            view,
            projection,
            to_map: bias_matrix() * projection * view,
        })
    }

    /// The depth-only pass over the casters (`(world-space positions, triangles)` per
    /// object), as a depth texture with [`Wrap::Border`].
    pub fn render(&self, casters: &[(Vec<Vec3>, &[[u32; 3]])]) -> Texture {
        let vp = self.projection * self.view;
        let clips: Vec<Vec<Vec4>> = casters
            .iter()
            .map(|(ps, _)| ps.iter().map(|p| vp * p.extend(1.0)).collect())
            .collect();
        let meshes: Vec<(&[Vec4], &[[u32; 3]])> = clips
            .iter()
            .zip(casters)
            .map(|(c, (_, t))| (c.as_slice(), *t))
            .collect();
        let n = self.spec.size;
        let depth = raster::depth_map(
            n,
            n,
            &meshes,
            DepthOffset {
                constant: self.spec.bias,
                slope: self.spec.slope_bias,
            },
        );
        let texels = depth.into_iter().map(|z| [z, 0.0, 0.0, 1.0]).collect();
        Texture::new(n, n, texels, Format::Depth, Filter::Nearest, Wrap::Border)
            .unwrap_or_else(|_| far_texture())
    }
}

/// An object drawn into the shadow maps: its mesh and model transform.
#[derive(Clone, Copy, Debug)]
pub struct Caster<'a> {
    pub mesh: &'a Mesh,
    pub model: Mat4,
}

/// A material's share of the shadow maps, filled in by [`bake`].
#[derive(Debug)]
pub struct Receiver<'a> {
    /// Whether some drawn object uses the material (only those make a map worth a pass).
    pub drawn: bool,
    /// (tex id, light) of the textures bound to a light's map (`"light:L"`).
    pub shadow_maps: &'a [(usize, u32)],
    /// The material's textures by tex id: the bound maps are replaced.
    pub textures: &'a mut [Arc<Texture>],
    /// The material's coordinate sets: those of `shadow = L` get light L's map matrix.
    pub coords: &'a mut [CoordSet],
}

/// Fit every shadowing light (`specs`, per light) to the casters, run the depth pass of
/// each light whose map a drawn receiver binds, and bind the maps and the map coordinates
/// into the receivers. Returns the views (per light) and the time the depth passes took.
pub fn bake(
    lights: &[Light],
    specs: &[Option<ShadowSpec>],
    receivers: &mut [Receiver],
    casters: &[Caster],
) -> (Vec<Option<ShadowView>>, Duration) {
    let start = Instant::now();
    if specs.iter().all(Option::is_none) {
        return (vec![None; lights.len()], Duration::ZERO);
    }
    let casters: Vec<(Vec<Vec3>, &[[u32; 3]])> = casters
        .iter()
        .map(|c| {
            let world = c
                .mesh
                .positions
                .iter()
                .map(|&p| c.model.transform_point3(p))
                .collect();
            (world, c.mesh.triangles.as_slice())
        })
        .collect();
    let points: Vec<Vec3> = casters
        .iter()
        .flat_map(|(w, _)| w.iter().copied())
        .collect();
    let views: Vec<Option<ShadowView>> = lights
        .iter()
        .zip(specs)
        .map(|(l, s)| s.and_then(|s| ShadowView::fit(l, s, &points)))
        .collect();
    let sampled = |l: usize| {
        receivers
            .iter()
            .any(|r| r.drawn && r.shadow_maps.iter().any(|&(_, ml)| ml as usize == l))
    };
    let maps: Vec<Option<Arc<Texture>>> = views
        .iter()
        .enumerate()
        .map(|(l, v)| {
            v.as_ref()
                .filter(|_| sampled(l))
                .map(|v| Arc::new(v.render(&casters)))
        })
        .collect();
    for r in receivers.iter_mut() {
        for &(tex, l) in r.shadow_maps {
            if let (Some(Some(map)), Some(slot)) = (maps.get(l as usize), r.textures.get_mut(tex)) {
                *slot = Arc::clone(map);
            }
        }
        for c in r.coords.iter_mut() {
            if let CoordSource::Shadow {
                light,
                offset,
                to_map,
            } = &mut c.source
            {
                if let Some(Some(v)) = views.get(*light as usize) {
                    *to_map = v.to_map_offset(*offset);
                }
            }
        }
    }
    (views, start.elapsed())
}

/// A 1x1 map holding `+inf`: nothing casts (used until the depth pass has run, and for a
/// light no drawn material samples).
pub fn far_texture() -> Texture {
    Texture {
        format: Format::Depth,
        filter: Filter::Nearest,
        wrap: Wrap::Border,
        levels: vec![crate::texture::Level {
            width: 1,
            height: 1,
            texels: vec![[f32::INFINITY, 0.0, 0.0, 1.0]],
        }],
        shape: crate::texture::Shape::Flat,
        packed: None,
        depths: None,
        planes: None,
    }
}

/// An up vector not parallel to `forward`.
fn up_for(forward: Vec3) -> Vec3 {
    if forward.normalize_or(Vec3::Y).y.abs() > 0.99 {
        Vec3::Z
    } else {
        Vec3::Y
    }
}

fn bounds(casters: &[Vec3]) -> (Vec3, f32) {
    if casters.is_empty() {
        return (Vec3::ZERO, 1.0);
    }
    let lo = casters.iter().fold(Vec3::splat(f32::MAX), |a, &p| a.min(p));
    let hi = casters.iter().fold(Vec3::splat(f32::MIN), |a, &p| a.max(p));
    let c = (lo + hi) * 0.5;
    let r = casters
        .iter()
        .map(|&p| (p - c).length())
        .fold(0.0, f32::max);
    (c, if r > 1e-6 { r } else { 1.0 })
}

fn fit_point(p: Vec3, casters: &[Vec3]) -> (Mat4, Mat4) {
    let (c, r) = bounds(casters);
    let to_c = c - p;
    let forward = if to_c.length() > 1e-4 * r {
        to_c
    } else {
        -Vec3::Y
    };
    let view = Mat4::look_at_rh(p, p + forward, up_for(forward));
    // In view space the light looks down -z: depth is -z, the half-width tan is |x| / -z.
    let mut tan: f32 = 0.0;
    let (mut near, mut far) = (f32::MAX, 0.0f32);
    let mut inside = casters.is_empty();
    for &q in casters {
        let v = view.transform_point3(q);
        let d = -v.z;
        if d <= 1e-3 * r {
            inside = true;
            break;
        }
        tan = tan.max(v.x.abs() / d).max(v.y.abs() / d);
        near = near.min(d);
        far = far.max(d);
    }
    let max_tan = (0.5 * 170.0f32).to_radians().tan();
    if inside || tan > max_tan {
        let fov = INSIDE_FOV.to_radians();
        let projection = Mat4::perspective_rh_gl(fov, 1.0, 0.01 * r, to_c.length() + 2.0 * r);
        return (view, projection);
    }
    // A little margin so the outermost casters' texels are inside the map.
    let fov = 2.0 * (tan * 1.02).atan();
    let projection = Mat4::perspective_rh_gl(fov, 1.0, near * 0.99, far * 1.01);
    (view, projection)
}

fn fit_directional(d: Vec3, casters: &[Vec3]) -> (Mat4, Mat4) {
    let (c, r) = bounds(casters);
    let d = d.normalize_or(Vec3::Y);
    let eye = c + d * (2.0 * r);
    let view = Mat4::look_at_rh(eye, c, up_for(-d));
    let mut lo = Vec3::splat(f32::MAX);
    let mut hi = Vec3::splat(f32::MIN);
    for &q in casters {
        let v = view.transform_point3(q);
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if casters.is_empty() {
        lo = Vec3::splat(-1.0);
        hi = Vec3::splat(1.0);
    }
    let margin = 0.01 * r;
    let projection = Mat4::orthographic_rh_gl(
        lo.x - margin,
        hi.x + margin,
        lo.y - margin,
        hi.y + margin,
        -hi.z - margin,
        -lo.z + margin,
    );
    (view, projection)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(p: Vec3) -> Light {
        Light {
            kind: LightKind::Point(p),
            intensity: Vec4::ONE,
            attenuation: [1.0, 0.0, 0.0],
        }
    }

    /// One quad at y = 0, x and z in [-1, 1], under a directional light straight down:
    /// every covered texel holds the quad's window depth plus the offset.
    #[test]
    fn depth_pass_of_a_quad_under_a_directional_light() {
        let quad = vec![
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(-1.0, 0.0, 1.0),
        ];
        let tris = [[0u32, 1, 2], [0, 2, 3]];
        let light = Light {
            kind: LightKind::Directional(Vec3::Y),
            intensity: Vec4::ONE,
            attenuation: [1.0, 0.0, 0.0],
        };
        let spec = ShadowSpec {
            size: 8,
            bias: 0.001,
            slope_bias: 4.0,
        };
        let sv = ShadowView::fit(&light, spec, &quad).unwrap();
        let map = sv.render(&[(quad.clone(), &tris)]);
        // Hand computation: r = sqrt(2) (bounding sphere), eye at y = 2r looking down;
        // the quad is at view depth 2r, the z range is [2r, 2r] with margin 0.01r on
        // each side, so the window depth is exactly 1/2 (flat: no slope offset).
        let z = 0.5 + 0.001;
        // The quad's x, y extent is the box minus 0.01 r margins: every texel centre of
        // an 8 x 8 map is inside the quad.
        let level = &map.levels[0];
        assert_eq!((level.width, level.height), (8, 8));
        for t in &level.texels {
            assert!((t[0] - z).abs() < 1e-5, "{}", t[0]);
        }
        // The projected lookup of a point on the quad reads that texel and `depth` gives
        // the same value before the offset.
        let c = sv.to_map * Vec4::new(0.3, 0.0, -0.6, 1.0);
        assert!((c.z / c.w - 0.5).abs() < 1e-5);
        assert!((map.sample_depth(c.to_array()) - z).abs() < 1e-5);
        // Outside the light's box: +inf, lit.
        let c = sv.to_map * Vec4::new(3.0, 0.0, 0.0, 1.0);
        assert_eq!(map.sample_depth(c.to_array()), f32::INFINITY);
    }

    /// A tilted quad's slope offset: depth rises by `slope` per texel, so the stored
    /// value is the plane plus `bias + slope_bias * slope`.
    #[test]
    fn slope_scaled_offset_follows_the_plane() {
        // Screen-space triangle (clip = NDC, w = 1) with z_ndc = x_ndc: window depth
        // (x_ndc + 1) / 2 changes by 1/8 per texel of an 8-texel map.
        let clip = vec![
            Vec4::new(-1.0, -1.0, -1.0, 1.0),
            Vec4::new(3.0, -1.0, 3.0, 1.0),
            Vec4::new(-1.0, 3.0, -1.0, 1.0),
        ];
        let off = DepthOffset {
            constant: 0.25,
            slope: 2.0,
        };
        let map = raster::depth_map(8, 8, &[(&clip, &[[0, 1, 2]])], off);
        // Texel (i, j) centre at x_ndc = (i + 0.5) / 4 - 1: depth (i + 0.5) / 8,
        // then + 0.25 + 2 * 1/8.
        for j in 0..8 {
            for i in 0..8 {
                let plane = (i as f32 + 0.5) / 8.0;
                let want = plane + 0.25 + 2.0 / 8.0;
                let got = map[j * 8 + i];
                assert!((got - want).abs() < 1e-6, "({i}, {j}): {got} vs {want}");
            }
        }
    }

    #[test]
    fn offsets_shift_the_projected_lookup_by_texels() {
        let casters = vec![Vec3::ZERO, Vec3::X, Vec3::Z];
        let spec = ShadowSpec {
            size: 64,
            ..ShadowSpec::default()
        };
        let sv = ShadowView::fit(&point(Vec3::new(0.3, 4.0, 0.2)), spec, &casters).unwrap();
        let p = Vec4::new(0.4, 0.0, 0.3, 1.0);
        let (a, b) = (sv.to_map * p, sv.to_map_offset([1.0, -2.0]) * p);
        assert!((b.x / b.w - a.x / a.w - 1.0 / 64.0).abs() < 1e-6);
        assert!((b.y / b.w - a.y / a.w + 2.0 / 64.0).abs() < 1e-6);
        // Depth and q are unchanged: one `depth K` serves every offset lookup.
        assert_eq!((a.z, a.w), (b.z, b.w));
    }

    #[test]
    fn point_light_frustum_encloses_the_casters() {
        let casters: Vec<Vec3> = (0..27)
            .map(|k| Vec3::new((k % 3) as f32, (k / 3 % 3) as f32, (k / 9) as f32) - 1.0)
            .collect();
        let sv = ShadowView::fit(
            &point(Vec3::new(3.0, 6.0, 2.0)),
            ShadowSpec::default(),
            &casters,
        )
        .unwrap();
        for &p in &casters {
            let c = sv.to_map * p.extend(1.0);
            let (s, t, r) = (c.x / c.w, c.y / c.w, c.z / c.w);
            assert!(c.w > 0.0);
            for v in [s, t, r] {
                assert!((0.0..=1.0).contains(&v), "{p} -> {c}");
            }
        }
    }

    #[test]
    fn degenerate_lights_give_finite_views() {
        let casters = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
        for p in [Vec3::ZERO, Vec3::new(0.3, 0.3, 0.0), Vec3::splat(1e30)] {
            let sv = ShadowView::fit(&point(p), ShadowSpec::default(), &casters).unwrap();
            assert!(sv.to_map.is_finite(), "{p}: {:?}", sv.to_map);
        }
        let sv = ShadowView::fit(&point(Vec3::ONE), ShadowSpec::default(), &[]).unwrap();
        assert!(sv.to_map.is_finite());
        for d in [Vec3::Y, Vec3::ZERO, Vec3::new(0.0, -1.0, 0.0)] {
            let l = Light {
                kind: LightKind::Directional(d),
                intensity: Vec4::ONE,
                attenuation: [1.0, 0.0, 0.0],
            };
            let sv = ShadowView::fit(&l, ShadowSpec::default(), &casters).unwrap();
            assert!(sv.to_map.is_finite());
        }
    }
}
