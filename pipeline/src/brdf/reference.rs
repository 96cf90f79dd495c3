//! The exact model of the separable BRDF materials (equations 4, 7 and 8 without the
//! factorisation): per light the analytic `f_R(w_O, w_I)` of [`crate::brdf::model`],
//! uncapped, in the tangent frame of the surface point, times `E_l`.
//!
//! * `Separable`: `sum_l E_l f_R`;
//! * `Diffuse`: `sum_l E_l (d(x) + f_R)` with `d(x) = 2^D` times the diffuse texture
//!   sampled at the exact uv (as the shader's set 2 reads it);
//! * `Blend`: `sum_l E_l ((1 - alpha) f_A + alpha f_B)`, alpha from the board texture's
//!   alpha channel at the exact uv.
//!
//! The textures are sampled with their own filter: the reference is exact in the geometry
//! and the BRDF, and shares the texture data the method is given.

use std::sync::Arc;

use glam::DVec4;

use super::Brdf;
use crate::exact::{ExactShading, LightSample, SurfacePoint};
use crate::texture::Texture;

#[derive(Clone, Debug)]
pub enum Form {
    Separable(Brdf),
    Diffuse {
        brdf: Brdf,
        texture: Arc<Texture>,
        /// `2^D`.
        scale: f64,
    },
    Blend {
        a: Brdf,
        b: Brdf,
        board: Arc<Texture>,
    },
}

#[derive(Clone, Debug)]
pub struct BrdfReference {
    pub form: Form,
    /// The scene lights the shader sums (by index).
    pub lights: Vec<u32>,
}

fn sample(tex: &Texture, at: &SurfacePoint) -> DVec4 {
    let uv = at.uv.as_vec2();
    DVec4::from_array(tex.sample([uv.x, uv.y, 0.0, 1.0], 0.0).map(f64::from))
}

impl ExactShading for BrdfReference {
    fn shade(&self, at: &SurfacePoint, lights: &[LightSample]) -> DVec4 {
        let wo = at.to_tangent(at.wo);
        // Per-point terms that do not depend on the light.
        let (diffuse, alpha) = match &self.form {
            Form::Separable(_) => (DVec4::ZERO, 0.0),
            Form::Diffuse { texture, scale, .. } => (sample(texture, at) * *scale, 0.0),
            Form::Blend { board, .. } => (DVec4::ZERO, sample(board, at).w.clamp(0.0, 1.0)),
        };
        let mut sum = DVec4::ZERO;
        for &l in &self.lights {
            let Some(light) = lights.get(l as usize) else {
                continue;
            };
            let wi = at.to_tangent(light.wi);
            let f = match &self.form {
                Form::Separable(b) => b.eval(wo, wi),
                Form::Diffuse { brdf, .. } => brdf.eval(wo, wi),
                Form::Blend { a, b, .. } => (1.0 - alpha) * a.eval(wo, wi) + alpha * b.eval(wo, wi),
            };
            sum += light.irradiance * (diffuse + DVec4::splat(f));
        }
        sum.w = 1.0;
        sum
    }
}
