//! The exact-shading interface: what the reference renderer ([`crate::reference`]) asks of
//! a material's exact model, and what the effects (`brdf`, `envmap`) implement.
//!
//! It sits below both so that an effect can provide its model without importing the
//! reference, and the scene can carry a material's model without knowing how it is
//! evaluated. The reference's docs say how these values are computed per pixel.

use std::fmt;
use std::sync::Arc;

use glam::{DVec2, DVec3, DVec4};

/// What a surface looks like at one pixel, exactly (world space, f64).
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    pub position: DVec3,
    /// Unit shading normal: the interpolated vertex normals, renormalised.
    pub normal: DVec3,
    /// Unit tangent orthogonal to `normal` (the interpolated vertex tangents by
    /// Gram-Schmidt; a degenerate one falls back to `normal.any_orthonormal_vector()`).
    pub tangent: DVec3,
    /// `normal × tangent`: the frame `(tangent, bitangent, normal)` is right-handed.
    pub bitangent: DVec3,
    pub uv: DVec2,
    pub color: DVec4,
    /// Unit direction towards the eye.
    pub wo: DVec3,
    pub object: usize,
}

impl SurfacePoint {
    /// `w` in the tangent frame `(t, b, n)`.
    pub fn to_tangent(&self, w: DVec3) -> DVec3 {
        DVec3::new(
            w.dot(self.tangent),
            w.dot(self.bitangent),
            w.dot(self.normal),
        )
    }
}

/// One light seen from a surface point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction towards the light (`normal` for a constant light).
    pub wi: DVec3,
    /// `E_l = I_l / a(r) [n·w_I]+` times the visibility (0 when occluded).
    pub irradiance: DVec4,
    pub visible: bool,
}

/// An exact shading model for one material.
pub trait ExactShading: Send + Sync + fmt::Debug {
    /// The linear colour at `at` under `lights` (indexed like the scene's lights); the
    /// caller clamps it to `[0, 1]` and replaces non-finite components by 0.
    fn shade(&self, at: &SurfacePoint, lights: &[LightSample]) -> DVec4;
}

/// A material's reference model.
#[derive(Clone, Debug)]
pub enum MaterialReference {
    Exact(Arc<dyn ExactShading>),
    /// No exact model: why (shown by the CLI).
    Unmeasured(String),
}

impl Default for MaterialReference {
    fn default() -> MaterialReference {
        MaterialReference::Unmeasured("a shader material has no analytic model".into())
    }
}
