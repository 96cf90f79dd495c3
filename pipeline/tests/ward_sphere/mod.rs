//! The Ward-sphere test scene: one sphere of a separable Ward BRDF material under a point
//! light, seen from +z. Written once here so that a change of the scene format is made in
//! one place; used by pipeline/tests (brdf_scene.rs, multipass.rs) and, through
//! `#[path]`, by the root tests (multipass_table.rs, reference_cli.rs).
//!
//! Each test keeps its own size, tessellation and BRDF fit, since its measured numbers
//! were taken with them.

// Each test crate uses a different subset.
#![allow(dead_code)]

use std::path::Path;

use texshade_pipeline::brdf::material::Override;
use texshade_pipeline::scene::SceneDocument;
use texshade_pipeline::Scene;

/// The anisotropic Ward lobe most of the tests fit.
pub const WARD_PARAMS: &str = "alpha_x=0.35,alpha_y=0.6,rho_s=0.5,rho_d=0.2";

/// The scene's variable parts.
#[derive(Clone, Copy, Debug)]
pub struct WardSphere {
    /// Image width and height.
    pub size: u32,
    /// The sphere's tessellation.
    pub segments: u32,
    /// The material's `params`.
    pub params: &'static str,
    /// The material's `terms`, `resolution` and `impute` (`None`: not written, the default).
    pub terms: u32,
    pub resolution: u32,
    pub impute: Option<u32>,
    /// More scene text after the sphere: further materials and objects.
    pub extra: &'static str,
}

impl WardSphere {
    /// A `size` x `size` image of the sphere with `segments`, fitting [`WARD_PARAMS`] with
    /// 3 terms at resolution 8 with imputing.
    pub fn new(size: u32, segments: u32) -> WardSphere {
        WardSphere {
            size,
            segments,
            params: WARD_PARAMS,
            terms: 3,
            resolution: 8,
            impute: Some(1),
            extra: "",
        }
    }

    /// The scene file's text.
    pub fn toml(&self) -> String {
        let impute = self
            .impute
            .map_or(String::new(), |i| format!(", impute = {i}"));
        format!(
            r#"
size = [{size}, {size}]
[camera]
eye = [0.0, 0.0, 4.0]
target = [0.0, 0.0, 0.0]
fov_y = 35.0
[[lights]]
position = [3.0, 3.0, 4.0]
color = [1.0, 1.0, 1.0, 1.0]
[materials.metal]
brdf = {{ model = "ward", params = "{params}", terms = {terms}, resolution = {resolution}{impute} }}
[[objects]]
mesh = "sphere"
material = "metal"
segments = {segments}
{extra}"#,
            size = self.size,
            params = self.params,
            terms = self.terms,
            resolution = self.resolution,
            segments = self.segments,
            extra = self.extra,
        )
    }

    /// The scene with the material's fit overridden by `o` (as the tradeoff sweep does),
    /// named `name`.
    pub fn scene(&self, o: &Override, name: &str) -> Scene {
        let mut doc = SceneDocument::parse(&self.toml(), name).unwrap();
        doc.file.override_brdf(o);
        Scene::from_document(&doc, Path::new(".")).unwrap()
    }
}
