//! The TOML scene format, and its resolution into a [`Scene`] ready to render.
//!
//! ```toml
//! size = [512, 512]                  # default 512 x 512 (the command line may override)
//! background = [0.0, 0.0, 0.0, 1.0]  # clear colour, default opaque black
//! sampler = "exact"                  # or "unorm8": 8-bit textures filtered in fixed point
//!                                    # (8-bit weights), within 2/255 of exact per channel
//!                                    # (bilinear; trilinear 3.5/255, signed twice that;
//!                                    # crate::texture::unorm8); `--sampler` overrides it
//!
//! [camera]
//! kind = "perspective"               # or "orthographic"
//! eye = [0.0, 2.0, 6.0]
//! target = [0.0, 0.0, 0.0]
//! up = [0.0, 1.0, 0.0]               # default +y
//! fov_y = 45.0                       # perspective: vertical field of view, degrees (default 45)
//! height = 2.0                       # orthographic: height of the view volume (default 2)
//! near = 0.1                         # defaults 0.1 and 100
//! far = 100.0
//!
//! [[lights]]                         # light l is `lighting l` in the shaders
//! kind = "point"                     # "point" (default), "directional" or "constant"
//! position = [2.0, 3.0, 2.0]         # point: world position
//! direction = [0.0, 1.0, 0.0]        # directional: towards the light
//! color = [1.0, 0.8, 0.6, 1.0]       # I_l; constant lights deliver exactly this
//! attenuation = [1.0, 0.0, 0.05]     # k0, k1, k2 of a(r) = k0 + k1 r + k2 r^2 (default 1, 0, 0)
//! shadow = { size = 1024, bias = 0.0005, slope_bias = 1.5 }  # a shadow map (point and
//!                                    # directional lights; every field optional, these are
//!                                    # the defaults): see crate::shadow
//!
//! [textures.checker]
//! procedural = "checker"             # "checker", "gradient", "solid" or "bumps"; or `file = "x.png"`
//! size = [256, 256]                  # procedural size (default 256 x 256)
//! cells = 8                          # checker cells per side (default 8)
//! colors = [[0.1, 0.1, 0.1, 1.0], [0.9, 0.9, 0.9, 1.0]]  # two colours (solid: one)
//! # bumps: the slopes (dh/du, dh/dv) of sin(2 pi cells u) sin(2 pi cells v) bumps, each in
//! # [-amplitude, amplitude] (`amplitude`, default 0.25; use format = "signed")
//! format = "unsigned"                # "unsigned", "signed", "float", "depth", "stencil"
//! filter = "trilinear"               # "nearest", "bilinear" (default), "trilinear"
//! wrap = "repeat"                    # "repeat" (default) or "clamp"; depth: also "border"
//! # file + format = "depth": a grey PNG of 8 bits (byte / 255) or 16 bits (value / 65535),
//! # or a `Pf` PFM float file (rows bottom first); a colour image is an error. `border`: a
//! # lookup outside [0, 1]^2 (or with q <= 0) reads +inf, so the compare says lit.
//!
//! [textures.sky_file]                # a cube map from PNG files (crate::texture::files)
//! cube = { cross = "sky-cross.png" } # one horizontal cross of 4n x 3n: +y above, then -x, +z,
//!                                    # +x, -z, then -y below; or six square faces of one size,
//! # cube = { faces = ["px.png", "nx.png", "py.png", "ny.png", "pz.png", "nz.png"] }
//! # in OpenGL's order and orientation (row 0 of a face file is t = 0). Looked up by
//! # direction as an environment map; `format` "unsigned" or "signed", `filter` "nearest"
//! # or "bilinear" (no mipmaps), nothing else besides.
//!
//! [textures.sky_glossy]              # an environment map of an analytic sky (crate::envmap)
//! environment = { sky = "day", layout = "cube", size = 64, exponent = 100.0 }
//! # layout: "cube" | "dual-paraboloid" (looked up by direction: `texture T K` reads
//! # (s, t, r) of set K as a direction, e.g. texgen ["r.xw", "r.yw", "r.zw", "1"]), or
//! # "paraboloid-front" | "paraboloid-back" (one flat face, for a projective matrix);
//! # size: face side in texels (default 64, at most 512); exponent: Phong lobe the map is
//! # prefiltered with (the exact lobe integral per texel), absent = the unfiltered sky;
//! # sky: "day" (default). Only `filter` ("nearest" or "bilinear") may be given besides.
//!
//! [materials.floor]
//! shader = "floor.tsh"               # relative to the scene file; or `source = "..."` inline
//! textures = { albedo = "checker" }  # shader texture name -> scene texture, or
//!                                    # "light:L": light L's shadow map (a depth_texture)
//! params = { tint = [1.0, 1.0, 1.0, 1.0] }
//! # reference = { glossy = [1000.0, 10.0], weight = "sum", sky = "day", light = 0 }
//! #   optional: the exact model a shader material approximates, for crate::reference:
//! #   1 to 3 prefiltering exponents (sharpest first) blended as glossy.tsh ("sum") or
//! #   glossy3.tsh ("half-sum") do, or "none" (one map); `light` gives w_I of the weight
//! #   (crate::envmap::reference). Without it a shader material is unmeasured.
//! # reference = { glossy = [1000.0], bumps = { cells = 10, amplitude = 0.3 }, tint = [0.95, 0.9, 0.85] }
//! #   the bump-mapped mirror of bump-reflect.tsh (crate::envmap::bump): the `bumps`
//! #   texture's cells and amplitude, the env map's exponent, the shader's constant tint.
//! [[materials.floor.coords]]         # coordinate set 0, 1, ... in order
//! uv = true                          # the mesh's (u, v, 0, 1) ...
//! matrix = [[8.0, 0.0, 0.0, 0.0], [0.0, 8.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
//! [[materials.floor.coords]]
//! texgen = ["n.h0", "n.wi0", "0", "1"]  # ... or per component a number or `A.B`, a dot
//!                                       # product of two of xv yv zv xo yo zo xw yw zw wo wiL t n r b hL
//! [[materials.floor.coords]]
//! shadow = 0                         # ... or light 0's shadow-map coordinates: `depth K` is
//! offset = [0.5, -0.5]               # the light-space depth; optional shift in texels (PCF)
//!
//! [[objects]]                        # drawn in order; each picks its material (Shader(i))
//! mesh = "plane"                     # "quad", "plane", "cube", "sphere", "torus", "triangles", "obj"
//! material = "floor"
//! translate = [0.0, -1.0, 0.0]
//! rotate = [0.0, 0.0, 0.0]           # degrees about x, then y, then z
//! scale = [4.0, 1.0, 4.0]
//! segments = 16                      # plane cells, sphere/torus segments
//! radii = [1.0, 0.35]                # torus major, minor
//! color = [1.0, 1.0, 1.0, 1.0]       # the vertex colour (`color`)
//! casts_shadow = true                # drawn into the shadow maps (default true)
//! # mesh = "triangles": positions = [[x, y, z], ...], triangles = [[0, 1, 2], ...],
//! # and optional uvs, normals, tangents, colors of the same length as positions.
//! # mesh = "obj": file = "x.obj" (relative to the scene); normals generated if absent,
//! # tangents always (see crate::obj).
//! ```
//!
//! Shadow maps depend only on the lights and the casters, so their depth passes run once
//! the scene is resolved, for the lights whose map a drawn material binds
//! ([`Scene::shadow_pass`] is their time); a render then samples them like any texture.
//! That step is [`crate::load`]'s, after this module's: resolution leaves every map the
//! far texture, and [`Scene::load`] and [`Scene::parse`] (defined there) resolve, then
//! bake.
//!
//! Unknown fields are errors. Every error ([`SceneError`]) names the field
//! (`materials.floor.coords[1]`), says what is wrong, and points at the line and column
//! where the file writes the field (or the table that would hold it);
//! [`SceneError::render`] shows it against the file as a shader diagnostic is shown.
//! A variation of a scene (the tradeoff sweep) parses it once ([`SceneDocument`]),
//! changes the fields ([`SceneFile`]) and resolves again ([`Scene::from_document`]).
//!
//! # How it is organised, and what holds
//!
//! The data flows `file` (the TOML as written, unchecked) -> one resolver per table
//! (`camera`, `light`, `texture`, `material` with `coords`, `bind` and `reference`,
//! `object`) -> [`Scene`]. Resolution is all or nothing: a [`Scene`] exists only when
//! every field was checked, so a render never meets a non-finite number, an unbound
//! texture or param, a coordinate set or light a shader reads but the scene lacks, or a
//! material index out of range. Textures are shared (`Arc`) between the materials that
//! bind them, built once per scene. Resolution reads files (shaders, PNGs, OBJs) only
//! through `crate::file_limit`; the shadow maps are baked after it, once the casters are
//! known.

mod bind;
mod camera;
mod coords;
mod error;
pub mod file;
mod light;
mod material;
mod object;
mod reference;
mod texture;

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use crate::shadow::{ShadowSpec, ShadowView};
use crate::texture::Precision;
use crate::vertex::Light;

pub use camera::CameraSpec;
pub use error::{Location, SceneError, SceneErrorKind, ShaderErrors};
pub use file::SceneFile;
pub use material::Material;
pub use object::Object;

use camera::resolve_camera;
use light::{resolve_light, resolve_shadow};
use material::resolve_material;
use object::resolve_object;
use texture::resolve_texture;

/// Largest framebuffer side.
pub const MAX_SIZE: u32 = 16384;

fn err<T>(at: impl fmt::Display, what: impl fmt::Display) -> Result<T, SceneError> {
    Err(SceneError::invalid(at.to_string(), what))
}

/// A resolved scene: everything loaded and checked.
#[derive(Clone, Debug)]
pub struct Scene {
    pub width: u32,
    pub height: u32,
    pub background: [f32; 4],
    pub camera: CameraSpec,
    pub lights: Vec<Light>,
    pub materials: Vec<Material>,
    pub objects: Vec<Object>,
    /// Per light: what its `shadow = { .. }` asks for, if it has one.
    pub shadow_specs: Vec<Option<ShadowSpec>>,
    /// Per light: its fitted shadow view when it has `shadow = { .. }` (`None` until the
    /// maps are baked).
    pub shadows: Vec<Option<ShadowView>>,
    /// Time the depth-only passes took when the scene was resolved (the maps depend on
    /// lights and casters only, not on the camera or the framebuffer size).
    pub shadow_pass: Duration,
    /// The sampler precision every material's binding samples at ([`Scene::set_sampler`]).
    pub sampler: Precision,
}

impl Scene {
    /// Sample every material's textures at precision `p` (`--sampler`, over the file's
    /// `sampler`).
    pub fn set_sampler(&mut self, p: Precision) {
        self.sampler = p;
        for m in &mut self.materials {
            m.binding.set_sampler(p);
        }
    }
}

/// The embedded default scene: separable-BRDF torus, sphere and floor under two shadowed
/// point lights.
pub const DEFAULT_SCENE: &str = include_str!("../default_scene.toml");

impl Scene {
    /// Read and resolve a scene file, its shadow maps not baked ([`Scene::load`] bakes
    /// them); shader and texture paths are relative to its directory.
    pub fn resolve_file(path: &Path) -> Result<Scene, SceneError> {
        let doc = SceneDocument::load(path)?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Scene::resolve_document(&doc, &dir)
    }

    /// Parse and resolve scene text, its shadow maps not baked ([`Scene::parse`] bakes
    /// them); `dir` resolves relative paths, `name` is used in messages.
    pub fn resolve_text(text: &str, dir: &Path, name: &str) -> Result<Scene, SceneError> {
        Scene::resolve_document(&SceneDocument::parse(text, name)?, dir)
    }

    /// Resolve a parsed scene (its fields perhaps changed since, as a sweep does), its
    /// shadow maps not baked ([`Scene::from_document`] bakes them); `dir` resolves
    /// relative paths. An error points at its field in the document's text.
    pub fn resolve_document(doc: &SceneDocument, dir: &Path) -> Result<Scene, SceneError> {
        resolve(&doc.file, dir).map_err(|e| e.in_file(&doc.name, &doc.text))
    }
}

/// A scene file as written: its typed fields ([`SceneFile`], checked only for TOML's
/// types) and the text they were read from, which errors found later point into.
#[derive(Clone, Debug)]
pub struct SceneDocument {
    /// The file as messages name it.
    pub name: String,
    pub text: Arc<str>,
    /// The fields; a variation of the scene changes these, not the text.
    pub file: SceneFile,
}

impl SceneDocument {
    /// Parse scene text named `name` in messages.
    pub fn parse(text: &str, name: &str) -> Result<SceneDocument, SceneError> {
        let file = toml::from_str(text).map_err(|e| SceneError::toml(name, text, &e))?;
        Ok(SceneDocument {
            name: name.to_string(),
            text: Arc::from(text),
            file,
        })
    }

    /// Read and parse the scene file at `path`.
    pub fn load(path: &Path) -> Result<SceneDocument, SceneError> {
        let text = crate::file_limit::read_text(path, crate::file_limit::MAX_SCENE_BYTES).map_err(
            |error| {
                SceneError::new(
                    "",
                    SceneErrorKind::Read {
                        path: path.to_path_buf(),
                        error,
                    },
                )
            },
        )?;
        SceneDocument::parse(&text, &path.display().to_string())
    }
}

fn finite<const N: usize>(at: &str, v: [f32; N]) -> Result<[f32; N], SceneError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        err(at, format!("every number must be finite, got {v:?}"))
    }
}

fn choice<T: Copy>(
    at: &str,
    value: Option<&str>,
    default: T,
    options: &[(&str, T)],
) -> Result<T, SceneError> {
    let Some(v) = value else { return Ok(default) };
    match options.iter().find(|(n, _)| *n == v) {
        Some(&(_, t)) => Ok(t),
        None => {
            let names: Vec<&str> = options.iter().map(|(n, _)| *n).collect();
            err(at, format!("`{v}` is not one of {}", names.join(", ")))
        }
    }
}

fn resolve(f: &SceneFile, dir: &Path) -> Result<Scene, SceneError> {
    let [width, height] = f.size.unwrap_or([512, 512]);
    check_size("size", width, height)?;
    let background = finite("background", f.background.unwrap_or([0.0, 0.0, 0.0, 1.0]))?;
    let sampler = choice(
        "sampler",
        f.sampler.as_deref(),
        Precision::Exact,
        &Precision::ALL,
    )?;
    let camera = resolve_camera(&f.camera)?;
    let lights = f
        .lights
        .iter()
        .enumerate()
        .map(|(i, l)| resolve_light(&format!("lights[{i}]"), l))
        .collect::<Result<Vec<_>, _>>()?;
    let shadow_specs = f
        .lights
        .iter()
        .zip(&lights)
        .enumerate()
        .map(|(i, (def, light))| resolve_shadow(&format!("lights[{i}].shadow"), def, light))
        .collect::<Result<Vec<_>, _>>()?;
    let mut textures = BTreeMap::new();
    for (name, t) in &f.textures {
        textures.insert(
            name.clone(),
            Arc::new(resolve_texture(&format!("textures.{name}"), t, dir)?),
        );
    }
    let mut materials = Vec::new();
    let mut material_index = BTreeMap::new();
    for (name, m) in &f.materials {
        let at = format!("materials.{name}");
        material_index.insert(name.clone(), materials.len());
        materials.push(resolve_material(
            &at,
            name,
            m,
            dir,
            &textures,
            &shadow_specs,
        )?);
    }
    let mut objects = Vec::new();
    for (i, o) in f.objects.iter().enumerate() {
        let at = format!("objects[{i}]");
        let Some(&material) = material_index.get(&o.material) else {
            return err(
                format!("{at}.material"),
                format!("no material named `{}`", o.material),
            );
        };
        objects.push(resolve_object(&at, o, material, dir)?);
    }
    let mut scene = Scene {
        width,
        height,
        background,
        camera,
        lights,
        materials,
        objects,
        shadows: vec![None; shadow_specs.len()],
        shadow_specs,
        shadow_pass: Duration::ZERO,
        sampler,
    };
    scene.set_sampler(sampler);
    Ok(scene)
}

pub fn check_size(at: &str, width: u32, height: u32) -> Result<(), SceneError> {
    if width == 0 || height == 0 || width > MAX_SIZE || height > MAX_SIZE {
        return err(
            at,
            format!("{width}x{height} is not a valid size (each side 1 to {MAX_SIZE})"),
        );
    }
    Ok(())
}
