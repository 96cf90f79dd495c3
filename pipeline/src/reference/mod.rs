//! The exact reference: the scene evaluated in f64 per pixel, so that every method's
//! error is measured against something that does not share its approximations.
//!
//! Per pixel centre `(x + 0.5, y + 0.5)` (OpenGL window coordinates, row 0 at the bottom,
//! as the framebuffer) the camera ray runs from the near to the far plane (the
//! rasteriser's clip volume, through the inverse of the same f32 camera matrices), and
//! its nearest hit among the scene's world-space triangles ([`geometry::World`], a BVH)
//! gives a [`SurfacePoint`]: the barycentric interpolation of the vertex normal, tangent,
//! uv and colour at the hit (the normal renormalised, the tangent made orthogonal to it by
//! Gram-Schmidt, the same frame the vertex stage builds, but at the pixel instead of the
//! vertices), and the exact `w_O` = minus the ray direction. Per light a [`LightSample`]
//! holds the exact `w_I` and `E_l = I_l / a(r) [n·w_I]+` (equation 3, a `constant` light
//! `E = I` with `w_I = n`, a `directional` one no attenuation), times the visibility.
//!
//! # The plug-in interface (one model per material)
//!
//! Each [`crate::scene::Material`] carries a [`MaterialReference`]: either
//! `Exact(Arc<dyn ExactShading>)`, whose [`ExactShading::shade`] turns a surface point and
//! its light samples into a linear colour (clamped here to `[0, 1]` as the fragment
//! colour is), or `Unmeasured(reason)`. A material loaded from a shader file has no
//! analytic model and is `Unmeasured("a shader material has no analytic model")`: its
//! pixels are marked [`Coverage::Unmeasured`], drawn magenta in error maps, and left out of
//! the metrics, which count them separately. A new material kind adds its model by
//! implementing [`ExactShading`] in its own module (as [`brdf::BrdfReference`] does for the
//! separable BRDF materials) and setting the material's `reference` at scene load.
//!
//! # Visibility (the shadow hook)
//!
//! A light's samples are multiplied by an exact visibility (a shadow ray from the hit to
//! the light, any triangle of the scene in between) when [`ReferenceOptions::shadows`]
//! is set for it; lights without the flag are unoccluded. [`ReferenceOptions::for_scene`]
//! sets the flag for exactly the lights with a `shadow` field (a shadow map, see
//! [`crate::shadow`]); objects with `casts_shadow = false` occlude no shadow ray, as they
//! are not drawn into the maps. The shadow ray starts `1e-9 (1 + |p|)` along the ray
//! (no self-hit of the shading triangle in f64); on tessellated curved surfaces, near the terminator, the smooth
//! shading normal can face a light that the facets themselves hide: the reference then
//! says "occluded", as an exact shadow of the tessellated geometry would.
//!
//! # Measured
//!
//! A 256 x 256 view of two 32-segment spheres (4096 triangles) takes well under a second
//! in release on this machine (see `texshade reference` in the README).

pub mod geometry;
pub mod metrics;

use glam::{DMat4, DVec3, DVec4, Vec4Swizzles};
use rayon::prelude::*;

use crate::scene::{check_size, Scene, SceneError};
use crate::vertex::LightKind;

/// The separable BRDF materials' exact model, where it was before it moved to its effect.
pub use crate::brdf::reference as brdf;
pub use crate::exact::{ExactShading, LightSample, MaterialReference, SurfacePoint};
pub use geometry::World;
pub use metrics::{compare, error_map, Metrics};

/// What the reference ray found at a pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Coverage {
    /// No surface: the background colour.
    Background,
    /// A surface whose material has no exact model.
    Unmeasured,
    /// A surface with an exact value.
    Measured,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReferenceOptions {
    /// Overrides the scene's size.
    pub size: Option<(u32, u32)>,
    /// Per light (by index): cast shadow rays. Missing entries are off.
    pub shadows: Vec<bool>,
}

impl ReferenceOptions {
    /// The options the scene asks for: shadow rays for every light with a `shadow`
    /// field (a shadow map), so the reference's visibility is what the maps approximate.
    pub fn for_scene(scene: &Scene, size: Option<(u32, u32)>) -> ReferenceOptions {
        ReferenceOptions {
            size,
            shadows: scene.shadows.iter().map(Option::is_some).collect(),
        }
    }
}

/// The reference image: linear colours (row 0 = bottom) and what each pixel is.
#[derive(Clone, Debug)]
pub struct ReferenceImage {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<[f64; 4]>,
    pub coverage: Vec<Coverage>,
    /// The surface point of each covered pixel (for measurements by angle and the like).
    pub points: Vec<Option<SurfacePoint>>,
    /// `(material, reason)` of each material drawn without an exact model.
    pub unmeasured: Vec<(String, String)>,
}

impl ReferenceImage {
    /// RGBA8 bytes, top row first (for PNG), rounded as the framebuffer quantises.
    pub fn top_down_bytes(&self) -> Vec<u8> {
        let w = self.width as usize;
        let mut out = Vec::with_capacity(self.rgba.len() * 4);
        for row in self.rgba.chunks(w.max(1)).rev() {
            for p in row {
                out.extend(p.map(|c| crate::framebuffer::quantise(c as f32)));
            }
        }
        out
    }
}

fn finite01(v: DVec4) -> [f64; 4] {
    v.to_array().map(|c| {
        if c.is_finite() {
            c.clamp(0.0, 1.0)
        } else {
            0.0
        }
    })
}

/// The scene's lights in world space with the flags of `opts`.
struct Lights<'a> {
    scene: &'a Scene,
    shadows: &'a [bool],
}

impl Lights<'_> {
    fn samples(&self, world: &World, at: &SurfacePoint, out: &mut Vec<LightSample>) {
        out.clear();
        let p = at.position;
        let eps = 1e-9 * (1.0 + p.length());
        for (l, light) in self.scene.lights.iter().enumerate() {
            let intensity = light.intensity.as_dvec4();
            let [k0, k1, k2] = light.attenuation.map(f64::from);
            let (wi, a, far) = match light.kind {
                LightKind::Constant => {
                    out.push(LightSample {
                        wi: at.normal,
                        irradiance: intensity,
                        visible: true,
                    });
                    continue;
                }
                LightKind::Point(q) => {
                    let d = q.as_dvec3() - p;
                    let r = d.length();
                    (
                        d.try_normalize().unwrap_or(at.normal),
                        (k0 + k1 * r + k2 * r * r).max(f64::MIN_POSITIVE),
                        r,
                    )
                }
                LightKind::Directional(d) => (
                    d.as_dvec3().try_normalize().unwrap_or(at.normal),
                    1.0,
                    f64::INFINITY,
                ),
            };
            let cos = at.normal.dot(wi).max(0.0);
            let visible = !(self.shadows.get(l).copied().unwrap_or(false)
                && cos > 0.0
                && world.occluded(p, wi, eps, far));
            let e = if visible {
                intensity * (cos / a)
            } else {
                DVec4::ZERO
            };
            out.push(LightSample {
                wi,
                irradiance: DVec4::from_array(e.to_array().map(|c| {
                    if c.is_finite() {
                        c
                    } else {
                        0.0
                    }
                })),
                visible,
            });
        }
    }
}

/// The surface point of a hit.
fn surface(world: &World, hit: &geometry::Hit, dir: DVec3) -> SurfacePoint {
    let tri = &world.triangles[hit.triangle];
    let w = [1.0 - hit.b1 - hit.b2, hit.b1, hit.b2];
    let mix3 = |v: &[DVec3; 3]| v[0] * w[0] + v[1] * w[1] + v[2] * w[2];
    let position = mix3(&tri.p);
    let normal = mix3(&tri.n)
        .try_normalize()
        .or_else(|| {
            (tri.p[1] - tri.p[0])
                .cross(tri.p[2] - tri.p[0])
                .try_normalize()
        })
        .unwrap_or(DVec3::Z);
    let t = mix3(&tri.t);
    let tangent = (t - normal * normal.dot(t))
        .try_normalize()
        .unwrap_or_else(|| normal.any_orthonormal_vector());
    SurfacePoint {
        position,
        normal,
        tangent,
        bitangent: normal.cross(tangent),
        uv: tri.uv[0] * w[0] + tri.uv[1] * w[1] + tri.uv[2] * w[2],
        color: tri.color[0] * w[0] + tri.color[1] * w[1] + tri.color[2] * w[2],
        wo: (-dir).try_normalize().unwrap_or(normal),
        object: tri.object,
    }
}

/// Render the reference of `scene`.
pub fn render(scene: &Scene, opts: &ReferenceOptions) -> Result<ReferenceImage, SceneError> {
    let (width, height) = opts.size.unwrap_or((scene.width, scene.height));
    check_size("size", width, height)?;
    let camera = scene.camera.camera(width as f32 / height as f32);
    let clip: DMat4 = (camera.projection * camera.view).as_dmat4();
    let unclip = clip.inverse();
    if !unclip.is_finite() {
        return Err(SceneError::invalid(
            "camera",
            "the view matrix is not invertible",
        ));
    }
    let world = World::new(scene);
    let lights = Lights {
        scene,
        shadows: &opts.shadows,
    };
    let background = scene.background.map(f64::from);
    type Row = (Vec<[f64; 4]>, Vec<Coverage>, Vec<Option<SurfacePoint>>);
    let rows: Vec<Row> = (0..height)
        .into_par_iter()
        .map(|y| {
            let mut samples = Vec::with_capacity(scene.lights.len());
            let mut rgba = Vec::with_capacity(width as usize);
            let mut coverage = Vec::with_capacity(width as usize);
            let mut points = Vec::with_capacity(width as usize);
            let ny = 2.0 * (y as f64 + 0.5) / height as f64 - 1.0;
            for x in 0..width {
                let nx = 2.0 * (x as f64 + 0.5) / width as f64 - 1.0;
                let point = |z: f64| {
                    let h = unclip * DVec4::new(nx, ny, z, 1.0);
                    h.xyz() / h.w
                };
                let (near, far) = (point(-1.0), point(1.0));
                let dir = far - near;
                let hit = world.nearest(near, dir, 0.0, 1.0);
                let Some(hit) = hit else {
                    rgba.push(background);
                    coverage.push(Coverage::Background);
                    points.push(None);
                    continue;
                };
                let at = surface(&world, &hit, dir);
                points.push(Some(at));
                let material = &scene.materials[scene.objects[at.object].material];
                match &material.reference {
                    MaterialReference::Exact(model) => {
                        lights.samples(&world, &at, &mut samples);
                        rgba.push(finite01(model.shade(&at, &samples)));
                        coverage.push(Coverage::Measured);
                    }
                    MaterialReference::Unmeasured(_) => {
                        rgba.push([0.0; 4]);
                        coverage.push(Coverage::Unmeasured);
                    }
                }
            }
            (rgba, coverage, points)
        })
        .collect();
    let mut out = ReferenceImage {
        width,
        height,
        rgba: Vec::with_capacity(width as usize * height as usize),
        coverage: Vec::with_capacity(width as usize * height as usize),
        points: Vec::with_capacity(width as usize * height as usize),
        unmeasured: Vec::new(),
    };
    for (r, c, p) in rows {
        out.rgba.extend(r);
        out.coverage.extend(c);
        out.points.extend(p);
    }
    let mut drawn = vec![false; scene.materials.len()];
    for o in &scene.objects {
        drawn[o.material] = true;
    }
    for (m, d) in scene.materials.iter().zip(drawn) {
        if let (true, MaterialReference::Unmeasured(why)) = (d, &m.reference) {
            out.unmeasured.push((m.name.clone(), why.clone()));
        }
    }
    Ok(out)
}
