//! The scene file as written: the serde types the TOML deserialises into, one per table.
//!
//! Nothing here is checked beyond TOML's types; every `Option` is a field the file may
//! leave out, and its default is decided where the field is resolved (the sibling
//! modules). `deny_unknown_fields` everywhere: a misspelt field is an error, not ignored.

use std::collections::BTreeMap;

use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SceneFile {
    pub(super) size: Option<[u32; 2]>,
    pub(super) background: Option<[f32; 4]>,
    pub(super) camera: CameraDef,
    #[serde(default)]
    pub(super) lights: Vec<LightDef>,
    #[serde(default)]
    pub(super) textures: BTreeMap<String, TextureDef>,
    #[serde(default)]
    pub(super) materials: BTreeMap<String, MaterialDef>,
    #[serde(default)]
    pub(super) objects: Vec<ObjectDef>,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub(super) struct CameraDef {
    pub(super) kind: Option<String>,
    pub(super) eye: [f32; 3],
    pub(super) target: [f32; 3],
    pub(super) up: Option<[f32; 3]>,
    pub(super) fov_y: Option<f32>,
    pub(super) height: Option<f32>,
    pub(super) near: Option<f32>,
    pub(super) far: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LightDef {
    pub(super) kind: Option<String>,
    pub(super) position: Option<[f32; 3]>,
    pub(super) direction: Option<[f32; 3]>,
    pub(super) color: [f32; 4],
    pub(super) attenuation: Option<[f32; 3]>,
    pub(super) shadow: Option<ShadowDef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ShadowDef {
    pub(super) size: Option<u32>,
    pub(super) bias: Option<f32>,
    pub(super) slope_bias: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TextureDef {
    pub(super) file: Option<String>,
    pub(super) procedural: Option<String>,
    pub(super) size: Option<[u32; 2]>,
    pub(super) cells: Option<u32>,
    pub(super) colors: Option<Vec<[f32; 4]>>,
    pub(super) format: Option<String>,
    pub(super) filter: Option<String>,
    pub(super) wrap: Option<String>,
    pub(super) amplitude: Option<f32>,
    pub(super) environment: Option<EnvironmentDef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct EnvironmentDef {
    pub(super) sky: Option<String>,
    pub(super) layout: String,
    pub(super) size: Option<u32>,
    pub(super) exponent: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MaterialDef {
    pub(super) shader: Option<String>,
    pub(super) source: Option<String>,
    #[serde(default)]
    pub(super) textures: BTreeMap<String, String>,
    #[serde(default)]
    pub(super) params: BTreeMap<String, [f32; 4]>,
    #[serde(default)]
    pub(super) coords: Vec<CoordDef>,
    /// A separable BRDF material ([`crate::brdf::material`]).
    pub(super) brdf: Option<crate::brdf::material::BrdfDef>,
    /// The exact model a shader material approximates (today: glossy reflection).
    pub(super) reference: Option<ReferenceDef>,
}

/// `reference = { glossy = [1000.0, 10.0], weight = "sum", sky = "day", light = 0 }`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ReferenceDef {
    pub(super) glossy: Vec<f64>,
    pub(super) weight: Option<String>,
    pub(super) sky: Option<String>,
    pub(super) light: Option<u32>,
    /// A bump-mapped mirror (`bump-reflect.tsh`): the `bumps` texture's parameters.
    pub(super) bumps: Option<BumpsDef>,
    /// With `bumps`: the constant the shader multiplies the lookup by.
    pub(super) tint: Option<[f64; 3]>,
}

/// `bumps = { cells = 10, amplitude = 0.3 }` (those of the scene's `bumps` texture).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct BumpsDef {
    pub(super) cells: u32,
    pub(super) amplitude: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CoordDef {
    pub(super) uv: Option<bool>,
    pub(super) texgen: Option<Vec<String>>,
    pub(super) shadow: Option<u32>,
    pub(super) offset: Option<[f32; 2]>,
    pub(super) matrix: Option<[[f32; 4]; 4]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ObjectDef {
    pub(super) mesh: String,
    pub(super) material: String,
    pub(super) translate: Option<[f32; 3]>,
    pub(super) rotate: Option<[f32; 3]>,
    pub(super) scale: Option<[f32; 3]>,
    pub(super) segments: Option<u32>,
    pub(super) radii: Option<[f32; 2]>,
    pub(super) color: Option<[f32; 4]>,
    pub(super) casts_shadow: Option<bool>,
    pub(super) positions: Option<Vec<[f32; 3]>>,
    pub(super) uvs: Option<Vec<[f32; 2]>>,
    pub(super) normals: Option<Vec<[f32; 3]>>,
    pub(super) tangents: Option<Vec<[f32; 3]>>,
    pub(super) colors: Option<Vec<[f32; 4]>>,
    pub(super) triangles: Option<Vec<[u32; 3]>>,
    /// `mesh = "obj"`: the OBJ file, relative to the scene file.
    pub(super) file: Option<String>,
}
