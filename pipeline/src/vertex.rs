//! The vertex stage: transforms, per-light primary colours and texture coordinate
//! generation (section 4 of the paper), computed at the vertices only for what the bound
//! shader reads, then interpolated by the rasteriser (as OpenGL's per-vertex lighting).
//!
//! Everything is evaluated in eye (view) space: positions and tangents by the model/view
//! matrix, normals by its inverse transpose, all direction vectors normalised.
//!
//! * Primary colours (equation 3 and section 4.3): `E_l = I_l / a_l(r_l) * [n . w_I,l]+`
//!   with `a(r) = k0 + k1 r + k2 r^2`; each light is delivered separately. A `constant`
//!   light delivers `I_l` everywhere (and its `w_I` is `n`); a `directional` one has no
//!   attenuation.
//! * Texgen vectors (equations 10-12): `r = 2n(n . w_O) - w_O`, `b = t x n`,
//!   `h_l = norm(w_I,l + w_O)`; `x_V, y_V, z_V` are the eye axes, `x_O, y_O, z_O` the object
//!   axes in eye space, `x_W, y_W, z_W` the world axes in eye space (ours: `r . x_W` is the
//!   world x component of `r`, what a world-fixed environment map is looked up with),
//!   `w_O` the direction to the eye, `w_I,l` the direction to light l.
//!
//! # Fallbacks (no NaN ever leaves this stage)
//!
//! A vector that cannot be normalised (zero length or not finite) is replaced: `n` by
//! `z_V` (facing the viewer), `t` by a unit vector perpendicular to `n`, `w_O` by `z_V`,
//! `w_I` by `n`, `h` by `n`, an object axis by the matching eye axis. An attenuation of
//! zero or less is treated as the smallest positive f32, and non-finite results as 0.

use glam::{Mat3, Mat4, Vec2, Vec3, Vec4};
use rayon::prelude::*;

use crate::mesh::Mesh;
use crate::needs::Layout;

/// A vector of section 4.2.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Vector {
    XV,
    YV,
    ZV,
    XO,
    YO,
    ZO,
    /// The world axes in eye space (not in the paper: for world-fixed environment maps).
    XW,
    YW,
    ZW,
    /// `w_O`: towards the viewer.
    WO,
    /// `w_I,l`: towards light l.
    WI(u32),
    T,
    N,
    R,
    B,
    H(u32),
}

impl Vector {
    /// `xv yv zv xo yo zo xw yw zw wo wi0 t n r b h0` (light index after `wi` and `h`).
    pub fn parse(s: &str) -> Option<Vector> {
        Some(match s {
            "xv" => Vector::XV,
            "yv" => Vector::YV,
            "zv" => Vector::ZV,
            "xo" => Vector::XO,
            "yo" => Vector::YO,
            "zo" => Vector::ZO,
            "xw" => Vector::XW,
            "yw" => Vector::YW,
            "zw" => Vector::ZW,
            "wo" => Vector::WO,
            "t" => Vector::T,
            "n" => Vector::N,
            "r" => Vector::R,
            "b" => Vector::B,
            _ => {
                if let Some(l) = s.strip_prefix("wi") {
                    Vector::WI(l.parse().ok()?)
                } else if let Some(l) = s.strip_prefix('h') {
                    Vector::H(l.parse().ok()?)
                } else {
                    return None;
                }
            }
        })
    }

    pub fn light(self) -> Option<u32> {
        match self {
            Vector::WI(l) | Vector::H(l) => Some(l),
            _ => None,
        }
    }
}

/// One component of a generated coordinate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Component {
    Constant(f32),
    Dot(Vector, Vector),
}

/// Where a coordinate set comes from, before its texture matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CoordSource {
    /// The mesh's texture coordinates as `(u, v, 0, 1)`.
    Uv,
    TexGen([Component; 4]),
    /// The separable-BRDF coordinates of light `light` (section 3.1, [`crate::brdf::param`]):
    /// the parabolic map of `h` (`Half`, the `(s, t)` set) or of `w_I` in the half-vector
    /// frame (`Difference`, the `(u, v)` set), as homogeneous coordinates (see
    /// [`half_angle`]).
    HalfAngle {
        light: u32,
        side: HalfSide,
    },
    /// Light `light`'s shadow-map coordinates of the world position, `to_map * (x, y,
    /// z, 1)` (see [`crate::shadow`]); `offset` in texels is folded into `to_map`, which
    /// the scene fills in once the light's view is fitted.
    Shadow {
        light: u32,
        offset: [f32; 2],
        to_map: Mat4,
    },
}

/// Which parabolic map a [`CoordSource::HalfAngle`] set holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HalfSide {
    /// `(s, t)`: the half vector `h` in the tangent frame.
    Half,
    /// `(u, v)`: `d = w_I` in the half-vector frame `(t_h, b_h, h)`.
    Difference,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoordSet {
    pub source: CoordSource,
    /// The texture matrix, applied to the column vector `(s, t, r, q)`.
    pub matrix: Mat4,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// A point light at a position (world space).
    Point(Vec3),
    /// Light arriving from a direction (world space, towards the light).
    Directional(Vec3),
    /// `E = I` everywhere.
    Constant,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    /// `I_l`, per channel.
    pub intensity: Vec4,
    /// `[k0, k1, k2]`.
    pub attenuation: [f32; 3],
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub view: Mat4,
    pub projection: Mat4,
}

impl Camera {
    /// `fov_y` in degrees; OpenGL clip conventions (z in [-w, w]).
    pub fn perspective(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        fov_y: f32,
        aspect: f32,
        near: f32,
        far: f32,
    ) -> Camera {
        Camera {
            view: Mat4::look_at_rh(eye, target, up),
            projection: Mat4::perspective_rh_gl(fov_y.to_radians(), aspect, near, far),
        }
    }

    /// A view volume `height` tall and `height * aspect` wide around the view axis.
    pub fn orthographic(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        height: f32,
        aspect: f32,
        near: f32,
        far: f32,
    ) -> Camera {
        let (h, w) = (height * 0.5, height * 0.5 * aspect);
        Camera {
            view: Mat4::look_at_rh(eye, target, up),
            projection: Mat4::orthographic_rh_gl(-w, w, -h, h, near, far),
        }
    }
}

/// Lights in eye space, ready for the vertex stage.
#[derive(Clone, Copy, Debug)]
struct EyeLight {
    light: Light,
    /// Position (point) or direction (directional) in eye space.
    at: Vec3,
}

/// The vertex stage's output for one object: clip positions and the needed varyings.
#[derive(Clone, Debug, Default)]
pub struct ClipMesh {
    pub clip: Vec<Vec4>,
    /// `layout.stride` floats per vertex.
    pub varyings: Vec<f32>,
    pub triangles: Vec<[u32; 3]>,
}

/// The geometric frame at one vertex, in eye space; vectors computed on demand.
struct Frame<'a> {
    p: Vec3,
    /// World-space position (for shadow-map coordinates).
    world: Vec3,
    n: Vec3,
    t: Vec3,
    model_view: &'a Mat4,
    view: &'a Mat4,
    lights: &'a [EyeLight],
}

impl Frame<'_> {
    fn wo(&self) -> Vec3 {
        (-self.p).normalize_or(Vec3::Z)
    }

    fn wi(&self, l: u32) -> Vec3 {
        match self.lights.get(l as usize) {
            Some(EyeLight {
                light:
                    Light {
                        kind: LightKind::Point(_),
                        ..
                    },
                at,
            }) => (*at - self.p).normalize_or(self.n),
            Some(EyeLight {
                light:
                    Light {
                        kind: LightKind::Directional(_),
                        ..
                    },
                at,
            }) => at.normalize_or(self.n),
            _ => self.n,
        }
    }

    fn vector(&self, v: Vector) -> Vec3 {
        let axis =
            |a: Vec3, fallback: Vec3| self.model_view.transform_vector3(a).normalize_or(fallback);
        let world = |a: Vec3| self.view.transform_vector3(a).normalize_or(a);
        match v {
            Vector::XV => Vec3::X,
            Vector::YV => Vec3::Y,
            Vector::ZV => Vec3::Z,
            Vector::XO => axis(Vec3::X, Vec3::X),
            Vector::YO => axis(Vec3::Y, Vec3::Y),
            Vector::ZO => axis(Vec3::Z, Vec3::Z),
            Vector::XW => world(Vec3::X),
            Vector::YW => world(Vec3::Y),
            Vector::ZW => world(Vec3::Z),
            Vector::WO => self.wo(),
            Vector::WI(l) => self.wi(l),
            Vector::T => self.t,
            Vector::N => self.n,
            Vector::R => {
                let wo = self.wo();
                // Equation 10 with unit n and w_O: a unit vector.
                self.n * (2.0 * self.n.dot(wo)) - wo
            }
            Vector::B => self.t.cross(self.n),
            Vector::H(l) => (self.wi(l) + self.wo()).normalize_or(self.n),
        }
    }

    fn primary(&self, l: u32) -> Vec4 {
        let Some(el) = self.lights.get(l as usize) else {
            return Vec4::ZERO;
        };
        let light = el.light;
        let (r, cos) = match light.kind {
            LightKind::Constant => return finite(light.intensity),
            LightKind::Point(_) => ((el.at - self.p).length(), self.n.dot(self.wi(l))),
            LightKind::Directional(_) => (0.0, self.n.dot(self.wi(l))),
        };
        let [k0, k1, k2] = match light.kind {
            LightKind::Directional(_) => [1.0, 0.0, 0.0],
            _ => light.attenuation,
        };
        let a = (k0 + k1 * r + k2 * r * r).max(f32::MIN_POSITIVE);
        finite(light.intensity * (cos.max(0.0) / a))
    }
}

fn finite(v: Vec4) -> Vec4 {
    Vec4::from_array(v.to_array().map(|c| if c.is_finite() { c } else { 0.0 }))
}

/// Per-object inputs of the vertex stage.
pub struct VertexInputs<'a> {
    pub mesh: &'a Mesh,
    pub model: Mat4,
    pub camera: &'a Camera,
    pub lights: &'a [Light],
    /// Coordinate sets of the material, by index.
    pub coord_sets: &'a [CoordSet],
    /// The object's colour where the mesh has none.
    pub color: Vec4,
}

/// Transform and light the vertices of one object, writing the varyings `layout` names.
pub fn run(inputs: &VertexInputs, layout: &Layout) -> ClipMesh {
    let model_view = inputs.camera.view * inputs.model;
    let normal_matrix = Mat3::from_mat4(model_view).inverse().transpose();
    let clip_matrix = inputs.camera.projection * model_view;
    let eye_lights: Vec<EyeLight> = inputs
        .lights
        .iter()
        .map(|&light| EyeLight {
            light,
            at: match light.kind {
                LightKind::Point(p) => inputs.camera.view.transform_point3(p),
                LightKind::Directional(d) => inputs.camera.view.transform_vector3(d),
                LightKind::Constant => Vec3::ZERO,
            },
        })
        .collect();
    let mesh = inputs.mesh;
    let n = mesh.positions.len();
    // Chunks of vertices in parallel, each appended to its own arrays and then joined in
    // order (the values do not depend on the chunking): an object of many vertices was a
    // serial part of every frame (bump-env's sphere: 5 % of a frame, callgrind).
    let chunk = |range: std::ops::Range<usize>| {
        let mut clip = Vec::with_capacity(range.len());
        let mut varyings = Vec::with_capacity(range.len() * layout.stride);
        for v in range {
            let p_obj = mesh.positions[v];
            clip.push(clip_matrix * p_obj.extend(1.0));
            let p = model_view.transform_point3(p_obj);
            let nrm = (normal_matrix * mesh.normals[v]).normalize_or(Vec3::Z);
            let t = model_view.transform_vector3(mesh.tangents[v]);
            // Keep t perpendicular to n as the paper assumes; fall back to any perpendicular.
            let t = (t - nrm * nrm.dot(t)).normalize_or(nrm.any_orthonormal_vector());
            let frame = Frame {
                p,
                world: inputs.model.transform_point3(p_obj),
                n: nrm,
                t,
                model_view: &model_view,
                view: &inputs.camera.view,
                lights: &eye_lights,
            };
            let start = varyings.len();
            varyings.resize(start + layout.stride, 0.0);
            let vary = &mut varyings[start..];
            for &(set, off) in &layout.coords {
                let c = coordinate(&frame, inputs.coord_sets.get(set as usize), mesh.uvs[v]);
                vary[off..off + 4].copy_from_slice(&c.to_array());
            }
            for &(l, off) in &layout.lights {
                vary[off..off + 4].copy_from_slice(&frame.primary(l).to_array());
            }
            if let Some(off) = layout.color {
                let c = mesh.colors.as_ref().map_or(inputs.color, |c| c[v]);
                vary[off..off + 4].copy_from_slice(&c.to_array());
            }
        }
        (clip, varyings)
    };
    let parts: Vec<(Vec<Vec4>, Vec<f32>)> = (0..n.div_ceil(VERTEX_CHUNK))
        .into_par_iter()
        .map(|k| chunk(k * VERTEX_CHUNK..((k + 1) * VERTEX_CHUNK).min(n)))
        .collect();
    let mut out = ClipMesh {
        clip: Vec::with_capacity(n),
        varyings: Vec::with_capacity(n * layout.stride),
        triangles: mesh.triangles.clone(),
    };
    for (clip, varyings) in parts {
        out.clip.extend(clip);
        out.varyings.extend(varyings);
    }
    out
}

/// Vertices per task of [`run`].
const VERTEX_CHUNK: usize = 256;

fn coordinate(frame: &Frame, set: Option<&CoordSet>, uv: Vec2) -> Vec4 {
    let Some(set) = set else {
        return Vec4::ZERO;
    };
    let raw = match set.source {
        CoordSource::Uv => Vec4::new(uv.x, uv.y, 0.0, 1.0),
        CoordSource::TexGen(cs) => Vec4::from_array(cs.map(|c| match c {
            Component::Constant(k) => k,
            Component::Dot(a, b) => frame.vector(a).dot(frame.vector(b)),
        })),
        CoordSource::HalfAngle { light, side } => {
            half_angle(frame.t, frame.n, frame.wo(), frame.wi(light), side)
        }
        CoordSource::Shadow { to_map, .. } => to_map * frame.world.extend(1.0),
    };
    finite(set.matrix * raw)
}

/// The homogeneous parabolic coordinates of one side of `P(w_O, w_I)` (equation 5) at a
/// vertex with unit normal `n` and unit tangent `t` orthogonal to it.
///
/// The frame is `(t, b, n)` with `b = n × t` (right-handed, as [`crate::reference`] uses;
/// note that the texgen vector `b` is `t × n`). With `v` the unit vector of the side in
/// that frame (`h = norm(w_I + w_O)`, or `d = w_I` in `(t_h, b_h, h)`, `t_h = norm(t_x -
/// (t_x·h) h)` for the frame's x axis `t_x`, `b_h = h × t_h`, as [`crate::brdf::param`])
/// and `z = max(v_z, 0)`, the set is
///
/// ```text
/// (1 + z + v_x, 1 + z + v_y, 0, 2 (1 + z))
/// ```
///
/// whose `(s/q, t/q)` is the parabolic map `1/2 + v_xy / (2 (1 + z))` exactly at the
/// vertex. The rasteriser interpolates the four components perspective-correctly and the
/// sampler divides by `q`, so a fragment reads the parabolic map of the *interpolated*
/// (unnormalised) vector `v̄` with its length taken as 1: exact where the vertex vectors
/// agree, and off by the shortening `1 - |v̄|` where they differ (the approximation the
/// paper's per-vertex `texgen` makes too; measured against [`crate::reference`] in
/// `tests/brdf_scene.rs`). `q >= 2`, so the divide is always defined.
///
/// Degenerate inputs are defined, never NaN: `w_I = -w_O` (no half vector) takes `h = n`;
/// `h` along `t_x` (on the horizon) takes `t_h` any unit vector orthogonal to `h`.
pub fn half_angle(t: Vec3, n: Vec3, wo: Vec3, wi: Vec3, side: HalfSide) -> Vec4 {
    let b = n.cross(t);
    let to = |w: Vec3| Vec3::new(w.dot(t), w.dot(b), w.dot(n));
    let (wo, wi) = (to(wo), to(wi));
    let h = (wo + wi).normalize_or(Vec3::Z);
    let v = match side {
        HalfSide::Half => h,
        HalfSide::Difference => {
            let th = (Vec3::X - h * h.x).normalize_or(h.any_orthonormal_vector());
            let bh = h.cross(th);
            Vec3::new(wi.dot(th), wi.dot(bh), wi.dot(h))
        }
    };
    let z = v.z.max(0.0);
    finite(Vec4::new(
        1.0 + z + v.x,
        1.0 + z + v.y,
        0.0,
        2.0 * (1.0 + z),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One vertex at object (1, 0, 0) seen from eye (0, 0, 5) looking at the origin, a
    /// point light at (1, 3, 4) (world), normal +x rotated... the identity model.
    fn frame_case() -> (Mesh, Camera, Vec<Light>) {
        let mesh = Mesh {
            positions: vec![Vec3::new(1.0, 0.0, 0.0)],
            normals: vec![Vec3::new(0.0, 0.0, 2.0)],
            tangents: vec![Vec3::new(3.0, 0.0, 0.0)],
            uvs: vec![Vec2::new(0.25, 0.75)],
            colors: None,
            triangles: vec![],
        };
        let cam = Camera::perspective(
            Vec3::new(0.0, 0.0, 5.0),
            Vec3::ZERO,
            Vec3::Y,
            60.0,
            1.0,
            0.1,
            100.0,
        );
        let lights = vec![Light {
            kind: LightKind::Point(Vec3::new(1.0, 3.0, 4.0)),
            intensity: Vec4::new(1.0, 0.5, 0.25, 1.0),
            attenuation: [1.0, 0.0, 0.1],
        }];
        (mesh, cam, lights)
    }

    /// The coordinate set `components` generates at [`frame_case`]'s vertex under `cam`.
    fn generated(cam: &Camera, components: [Component; 4]) -> Vec<f32> {
        let (mesh, _, lights) = frame_case();
        let sets = [CoordSet {
            source: CoordSource::TexGen(components),
            matrix: Mat4::IDENTITY,
        }];
        let layout = Layout {
            coords: vec![(0, 0)],
            stride: 4,
            ..Layout::default()
        };
        let out = run(
            &VertexInputs {
                mesh: &mesh,
                model: Mat4::IDENTITY,
                camera: cam,
                lights: &lights,
                coord_sets: &sets,
                color: Vec4::ONE,
            },
            &layout,
        );
        out.varyings[0..4].to_vec()
    }

    fn gen(a: Vector, b: Vector) -> f32 {
        let (_, cam, _) = frame_case();
        let c = |v| Component::Constant(v);
        generated(&cam, [Component::Dot(a, b), c(0.0), c(0.0), c(1.0)])[0]
    }

    #[test]
    fn texgen_vectors_match_their_formulas() {
        // Eye space = world shifted by -5 in z (camera on +z looking at -z).
        let p = Vec3::new(1.0, 0.0, -5.0);
        let n = Vec3::Z;
        let t = Vec3::X;
        let wo = (-p).normalize();
        let light = Vec3::new(1.0, 3.0, -1.0);
        let wi = (light - p).normalize();
        let r = 2.0 * n * n.dot(wo) - wo;
        let b = t.cross(n);
        let h = (wi + wo).normalize();
        let close = |a: f32, b: f32| assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        close(gen(Vector::N, Vector::ZV), 1.0);
        close(gen(Vector::T, Vector::XV), 1.0);
        close(gen(Vector::B, Vector::YV), b.y);
        assert!((b.y + 1.0).abs() < 1e-6); // X x Z = -Y
        close(gen(Vector::WO, Vector::XV), wo.x);
        close(gen(Vector::WI(0), Vector::YV), wi.y);
        close(gen(Vector::R, Vector::XV), r.x);
        close(gen(Vector::H(0), Vector::N), h.dot(n));
        close(gen(Vector::XO, Vector::XV), 1.0);
        close(gen(Vector::ZO, Vector::ZV), 1.0);
        close(gen(Vector::YO, Vector::ZV), 0.0);
        // The camera looks down world -z with +y up: world axes are the eye axes here.
        close(gen(Vector::XW, Vector::XV), 1.0);
        close(gen(Vector::ZW, Vector::ZV), 1.0);
        close(gen(Vector::R, Vector::YW), r.y);
    }

    /// World axes under a camera on +x looking at the origin: world x is the eye's +z,
    /// world z the eye's -x, world y stays y.
    #[test]
    fn world_axes_follow_the_view() {
        let cam = Camera::perspective(
            Vec3::new(5.0, 0.0, 0.0),
            Vec3::ZERO,
            Vec3::Y,
            60.0,
            1.0,
            0.1,
            100.0,
        );
        let comp = |a: Vector| Component::Dot(a, Vector::ZV);
        let out = generated(
            &cam,
            [
                comp(Vector::XW),
                comp(Vector::YW),
                Component::Dot(Vector::ZW, Vector::XV),
                Component::Constant(1.0),
            ],
        );
        let v = &out[0..3];
        assert!(
            (v[0] - 1.0).abs() < 1e-6 && v[1].abs() < 1e-6 && (v[2] + 1.0).abs() < 1e-6,
            "{v:?}"
        );
    }

    #[test]
    fn primary_colour_follows_equation_3() {
        let (mesh, cam, lights) = frame_case();
        let layout = Layout {
            lights: vec![(0, 0)],
            stride: 4,
            ..Layout::default()
        };
        let out = run(
            &VertexInputs {
                mesh: &mesh,
                model: Mat4::IDENTITY,
                camera: &cam,
                lights: &lights,
                coord_sets: &[],
                color: Vec4::ONE,
            },
            &layout,
        );
        // World: p = (1,0,0), light (1,3,4): r = 5, w_I = (0, 0.6, 0.8), n = +z.
        let a = 1.0 + 0.1 * 25.0;
        let e = 0.8 / a;
        let got = &out.varyings[0..4];
        for (g, i) in got.iter().zip([1.0, 0.5, 0.25, 1.0]) {
            assert!((g - i * e).abs() < 1e-6, "{got:?}");
        }
    }

    #[test]
    fn zero_normals_and_tangents_fall_back_without_nan() {
        let (mut mesh, cam, lights) = frame_case();
        mesh.normals[0] = Vec3::ZERO;
        mesh.tangents[0] = Vec3::ZERO;
        let all = [
            Vector::N,
            Vector::T,
            Vector::B,
            Vector::R,
            Vector::H(0),
            Vector::WI(0),
            Vector::WO,
        ];
        let sets: Vec<CoordSet> = all
            .iter()
            .map(|&v| CoordSet {
                source: CoordSource::TexGen([
                    Component::Dot(v, Vector::XV),
                    Component::Dot(v, Vector::YV),
                    Component::Dot(v, Vector::ZV),
                    Component::Constant(1.0),
                ]),
                matrix: Mat4::IDENTITY,
            })
            .collect();
        let layout = Layout {
            coords: (0..all.len() as u32).map(|s| (s, s as usize * 4)).collect(),
            lights: vec![(0, all.len() * 4)],
            stride: all.len() * 4 + 4,
            ..Layout::default()
        };
        let out = run(
            &VertexInputs {
                mesh: &mesh,
                model: Mat4::from_scale(Vec3::ZERO), // singular: the normal matrix is not finite
                camera: &cam,
                lights: &lights,
                coord_sets: &sets,
                color: Vec4::ONE,
            },
            &layout,
        );
        assert!(
            out.varyings.iter().all(|v| v.is_finite()),
            "{:?}",
            out.varyings
        );
        // n fell back to z_V, t to a unit vector perpendicular to it.
        assert_eq!(&out.varyings[0..3], &[0.0, 0.0, 1.0]);
        let t = Vec3::from_slice(&out.varyings[4..7]);
        assert!((t.length() - 1.0).abs() < 1e-5 && t.z.abs() < 1e-6);
    }

    #[test]
    fn texture_matrix_applies_to_uv() {
        let (mesh, cam, lights) = frame_case();
        let m = Mat4::from_cols_array(&[
            1.7, 0.0, 0.0, 0.0, 0.0, 1.7, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.1, 0.1, 0.0, 1.0,
        ]);
        let sets = [CoordSet {
            source: CoordSource::Uv,
            matrix: m,
        }];
        let layout = Layout {
            coords: vec![(0, 0)],
            stride: 4,
            ..Layout::default()
        };
        let out = run(
            &VertexInputs {
                mesh: &mesh,
                model: Mat4::IDENTITY,
                camera: &cam,
                lights: &lights,
                coord_sets: &sets,
                color: Vec4::ONE,
            },
            &layout,
        );
        let close = |a: f32, b: f32| assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        close(out.varyings[0], 0.25 * 1.7 + 0.1);
        close(out.varyings[1], 0.75 * 1.7 + 0.1);
        assert_eq!(out.varyings[3], 1.0);
    }

    #[test]
    fn vector_names_parse() {
        assert_eq!(Vector::parse("h1"), Some(Vector::H(1)));
        assert_eq!(Vector::parse("wi0"), Some(Vector::WI(0)));
        assert_eq!(Vector::parse("xo"), Some(Vector::XO));
        assert_eq!(Vector::parse("q"), None);
        assert_eq!(Vector::parse("hx"), None);
    }
}
