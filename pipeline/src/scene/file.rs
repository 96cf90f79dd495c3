//! The scene file as written: the serde types the TOML deserialises into, one per table.
//!
//! Nothing here is checked beyond TOML's types; every `Option` is a field the file may
//! leave out, and its default is decided where the field is resolved (the sibling
//! modules). `deny_unknown_fields` everywhere: a misspelt field is an error, not ignored.
//!
//! The types are public: a [`super::SceneDocument`] holds a [`SceneFile`], and a
//! variation of a scene (the tradeoff sweep's [`SceneFile::override_brdf`]) changes its
//! fields and resolves it again, never the TOML text.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::brdf::material::{BrdfDef, Override};

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub size: Option<[u32; 2]>,
    pub background: Option<[f32; 4]>,
    /// The sampler precision, `exact` (default) or `unorm8` (crate::texture::unorm8).
    pub sampler: Option<String>,
    pub camera: CameraDef,
    #[serde(default)]
    pub lights: Vec<LightDef>,
    #[serde(default)]
    pub textures: BTreeMap<String, TextureDef>,
    #[serde(default)]
    pub materials: BTreeMap<String, MaterialDef>,
    #[serde(default)]
    pub objects: Vec<ObjectDef>,
}

impl SceneFile {
    /// Force `o`'s settings on every `brdf` material (a sweep's variation of the scene);
    /// other materials are untouched.
    pub fn override_brdf(&mut self, o: &Override) {
        for def in self.materials.values_mut().filter_map(|m| m.brdf.as_mut()) {
            o.apply(def);
        }
    }

    /// Whether any material is a `brdf` material.
    pub fn has_brdf(&self) -> bool {
        self.materials.values().any(|m| m.brdf.is_some())
    }

    /// Every file the scene reads when it is resolved from `dir` (texture PNGs, shader
    /// files, OBJ meshes), so that a command can refuse to write over one before it
    /// starts: the fields the resolvers read (textures, then shaders, then meshes).
    pub fn files(&self, dir: &Path) -> Vec<PathBuf> {
        let textures = self.textures.values().flat_map(|t| {
            let cube = t
                .cube
                .iter()
                .flat_map(|c| c.faces.iter().flatten().chain(&c.cross));
            t.file.iter().chain(cube)
        });
        let shaders = self.materials.values().filter_map(|m| m.shader.as_ref());
        let meshes = self
            .objects
            .iter()
            .filter(|o| o.mesh == "obj")
            .filter_map(|o| o.file.as_ref());
        textures
            .chain(shaders)
            .chain(meshes)
            .map(|f| dir.join(f))
            .collect()
    }
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraDef {
    pub kind: Option<String>,
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: Option<[f32; 3]>,
    pub fov_y: Option<f32>,
    pub height: Option<f32>,
    pub near: Option<f32>,
    pub far: Option<f32>,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LightDef {
    pub kind: Option<String>,
    pub position: Option<[f32; 3]>,
    pub direction: Option<[f32; 3]>,
    pub color: [f32; 4],
    pub attenuation: Option<[f32; 3]>,
    pub shadow: Option<ShadowDef>,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ShadowDef {
    pub size: Option<u32>,
    pub bias: Option<f32>,
    pub slope_bias: Option<f32>,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TextureDef {
    pub file: Option<String>,
    pub procedural: Option<String>,
    pub size: Option<[u32; 2]>,
    pub cells: Option<u32>,
    pub colors: Option<Vec<[f32; 4]>>,
    pub format: Option<String>,
    pub filter: Option<String>,
    pub wrap: Option<String>,
    pub amplitude: Option<f32>,
    pub environment: Option<EnvironmentDef>,
    /// A cube map from image files ([`crate::texture::files`]).
    pub cube: Option<CubeDef>,
}

/// `cube = { faces = ["px.png", "nx.png", "py.png", "ny.png", "pz.png", "nz.png"] }` (OpenGL's
/// order) or `cube = { cross = "cross.png" }` (one horizontal cross).
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CubeDef {
    pub faces: Option<Vec<String>>,
    pub cross: Option<String>,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentDef {
    pub sky: Option<String>,
    pub layout: String,
    pub size: Option<u32>,
    pub exponent: Option<f64>,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialDef {
    pub shader: Option<String>,
    pub source: Option<String>,
    #[serde(default)]
    pub textures: BTreeMap<String, String>,
    #[serde(default)]
    pub params: BTreeMap<String, [f32; 4]>,
    #[serde(default)]
    pub coords: Vec<CoordDef>,
    /// A separable BRDF material ([`crate::brdf::material`]).
    pub brdf: Option<BrdfDef>,
    /// The exact model a shader material approximates (today: glossy reflection).
    pub reference: Option<ReferenceDef>,
}

/// `reference = { glossy = [1000.0, 10.0], weight = "sum", sky = "day", light = 0 }`.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReferenceDef {
    pub glossy: Vec<f64>,
    pub weight: Option<String>,
    pub sky: Option<String>,
    pub light: Option<u32>,
    /// A bump-mapped mirror (`bump-reflect.tsh`): the `bumps` texture's parameters.
    pub bumps: Option<BumpsDef>,
    /// With `bumps`: the constant the shader multiplies the lookup by.
    pub tint: Option<[f64; 3]>,
}

/// `bumps = { cells = 10, amplitude = 0.3 }` (those of the scene's `bumps` texture).
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BumpsDef {
    pub cells: u32,
    pub amplitude: f64,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CoordDef {
    pub uv: Option<bool>,
    pub texgen: Option<Vec<String>>,
    pub shadow: Option<u32>,
    pub offset: Option<[f32; 2]>,
    pub matrix: Option<[[f32; 4]; 4]>,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObjectDef {
    pub mesh: String,
    pub material: String,
    pub translate: Option<[f32; 3]>,
    pub rotate: Option<[f32; 3]>,
    pub scale: Option<[f32; 3]>,
    pub segments: Option<u32>,
    pub radii: Option<[f32; 2]>,
    pub color: Option<[f32; 4]>,
    pub casts_shadow: Option<bool>,
    pub positions: Option<Vec<[f32; 3]>>,
    pub uvs: Option<Vec<[f32; 2]>>,
    pub normals: Option<Vec<[f32; 3]>>,
    pub tangents: Option<Vec<[f32; 3]>>,
    pub colors: Option<Vec<[f32; 4]>>,
    pub triangles: Option<Vec<[u32; 3]>>,
    /// `mesh = "obj"`: the OBJ file, relative to the scene file.
    pub file: Option<String>,
}
