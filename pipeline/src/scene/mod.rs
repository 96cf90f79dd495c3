//! The TOML scene format, and its resolution into a [`Scene`] ready to render.
//!
//! ```toml
//! size = [512, 512]                  # default 512 x 512 (the command line may override)
//! background = [0.0, 0.0, 0.0, 1.0]  # clear colour, default opaque black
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
//! wrap = "repeat"                    # "repeat" (default) or "clamp"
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
//! Shadow maps depend only on the lights and the casters, so their depth passes run here,
//! when the scene is resolved, for the lights whose map a drawn material binds
//! ([`Scene::shadow_pass`] is their time); a render then samples them like any texture.
//!
//! Unknown fields are errors. Every error names the field (`materials.floor.coords[1]`)
//! and says what is wrong; TOML syntax and type errors come with the line and column.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use glam::{EulerRot, Mat4, Vec2, Vec3, Vec4};
use serde::Deserialize;
use texshade_vm::check::Input;
use texshade_vm::{Limits, ProgramInfo, TextureKind};

use crate::engine::Binding;
use crate::envmap::{EnvLayout, EnvSpec, Shape, Sky, MAX_ENV_SIZE, SKY_NAMES};
use crate::mesh::Mesh;
use crate::needs::{Layout, Needs};
use crate::reference::MaterialReference;
use crate::shadow::{ShadowSpec, ShadowView, MAX_MAP};
use crate::texture::{Filter, Format, Procedural, Texture, Wrap};
use crate::vertex::{Camera, Component, CoordSet, CoordSource, Light, LightKind, Vector};

/// Largest framebuffer side.
pub const MAX_SIZE: u32 = 16384;

#[derive(Clone, Debug, PartialEq)]
pub struct SceneError(pub String);

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SceneError {}

fn err<T>(at: impl fmt::Display, what: impl fmt::Display) -> Result<T, SceneError> {
    Err(SceneError(format!("{at}: {what}")))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    size: Option<[u32; 2]>,
    background: Option<[f32; 4]>,
    camera: CameraDef,
    #[serde(default)]
    lights: Vec<LightDef>,
    #[serde(default)]
    textures: BTreeMap<String, TextureDef>,
    #[serde(default)]
    materials: BTreeMap<String, MaterialDef>,
    #[serde(default)]
    objects: Vec<ObjectDef>,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
struct CameraDef {
    kind: Option<String>,
    eye: [f32; 3],
    target: [f32; 3],
    up: Option<[f32; 3]>,
    fov_y: Option<f32>,
    height: Option<f32>,
    near: Option<f32>,
    far: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LightDef {
    kind: Option<String>,
    position: Option<[f32; 3]>,
    direction: Option<[f32; 3]>,
    color: [f32; 4],
    attenuation: Option<[f32; 3]>,
    shadow: Option<ShadowDef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ShadowDef {
    size: Option<u32>,
    bias: Option<f32>,
    slope_bias: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TextureDef {
    file: Option<String>,
    procedural: Option<String>,
    size: Option<[u32; 2]>,
    cells: Option<u32>,
    colors: Option<Vec<[f32; 4]>>,
    format: Option<String>,
    filter: Option<String>,
    wrap: Option<String>,
    amplitude: Option<f32>,
    environment: Option<EnvironmentDef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvironmentDef {
    sky: Option<String>,
    layout: String,
    size: Option<u32>,
    exponent: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialDef {
    shader: Option<String>,
    source: Option<String>,
    #[serde(default)]
    textures: BTreeMap<String, String>,
    #[serde(default)]
    params: BTreeMap<String, [f32; 4]>,
    #[serde(default)]
    coords: Vec<CoordDef>,
    /// A separable BRDF material ([`crate::brdf::material`]).
    brdf: Option<crate::brdf::material::BrdfDef>,
    /// The exact model a shader material approximates (today: glossy reflection).
    reference: Option<ReferenceDef>,
}

/// `reference = { glossy = [1000.0, 10.0], weight = "sum", sky = "day", light = 0 }`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ReferenceDef {
    glossy: Vec<f64>,
    weight: Option<String>,
    sky: Option<String>,
    light: Option<u32>,
    /// A bump-mapped mirror (`bump-reflect.tsh`): the `bumps` texture's parameters.
    bumps: Option<BumpsDef>,
    /// With `bumps`: the constant the shader multiplies the lookup by.
    tint: Option<[f64; 3]>,
}

/// `bumps = { cells = 10, amplitude = 0.3 }` (those of the scene's `bumps` texture).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BumpsDef {
    cells: u32,
    amplitude: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CoordDef {
    uv: Option<bool>,
    texgen: Option<Vec<String>>,
    shadow: Option<u32>,
    offset: Option<[f32; 2]>,
    matrix: Option<[[f32; 4]; 4]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectDef {
    mesh: String,
    material: String,
    translate: Option<[f32; 3]>,
    rotate: Option<[f32; 3]>,
    scale: Option<[f32; 3]>,
    segments: Option<u32>,
    radii: Option<[f32; 2]>,
    color: Option<[f32; 4]>,
    casts_shadow: Option<bool>,
    positions: Option<Vec<[f32; 3]>>,
    uvs: Option<Vec<[f32; 2]>>,
    normals: Option<Vec<[f32; 3]>>,
    tangents: Option<Vec<[f32; 3]>>,
    colors: Option<Vec<[f32; 4]>>,
    triangles: Option<Vec<[u32; 3]>>,
    /// `mesh = "obj"`: the OBJ file, relative to the scene file.
    file: Option<String>,
}

/// The camera as written; the aspect ratio comes from the framebuffer at render time.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSpec {
    pub orthographic: bool,
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub fov_y: f32,
    pub height: f32,
    pub near: f32,
    pub far: f32,
}

impl CameraSpec {
    pub fn camera(&self, aspect: f32) -> Camera {
        if self.orthographic {
            Camera::orthographic(
                self.eye,
                self.target,
                self.up,
                self.height,
                aspect,
                self.near,
                self.far,
            )
        } else {
            Camera::perspective(
                self.eye,
                self.target,
                self.up,
                self.fov_y,
                aspect,
                self.near,
                self.far,
            )
        }
    }
}

/// A material: a checked shader bound to textures and params, and its coordinate sets.
#[derive(Clone, Debug)]
pub struct Material {
    pub name: String,
    pub binding: Binding,
    /// The checked program's facts; `info.warnings` are rendered against `shader_text`.
    pub info: ProgramInfo,
    /// The shader's name in diagnostics: its file path as the scene resolves it,
    /// `materials.NAME.source` or `materials.NAME (generated)`.
    pub shader_name: String,
    /// The shader's text, kept so a caller can show its warnings against the source.
    pub shader_text: String,
    pub needs: Needs,
    pub layout: Layout,
    pub coords: Vec<CoordSet>,
    /// (tex id, coordinate set, width, height) of the mipmapped textures.
    pub lod_textures: Vec<(usize, u32, u32, u32)>,
    /// The exact model [`crate::reference`] evaluates for this material.
    pub reference: MaterialReference,
    /// The fits of a `brdf` material (empty otherwise).
    pub brdf_fits: Vec<crate::brdf::material::FitSummary>,
    /// (tex id, light) of the textures bound to a light's shadow map (`"light:L"`).
    pub shadow_maps: Vec<(usize, u32)>,
}

#[derive(Clone, Debug)]
pub struct Object {
    pub mesh: Mesh,
    pub model: Mat4,
    pub material: usize,
    pub color: Vec4,
    /// Drawn into the shadow maps (`casts_shadow`, default true).
    pub casts_shadow: bool,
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
    /// Per light: its fitted shadow view when it has `shadow = { .. }`.
    pub shadows: Vec<Option<ShadowView>>,
    /// Time the depth-only passes took when the scene was resolved (the maps depend on
    /// lights and casters only, not on the camera or the framebuffer size).
    pub shadow_pass: Duration,
}

/// The embedded default scene: separable-BRDF torus, sphere and floor under two shadowed
/// point lights.
pub const DEFAULT_SCENE: &str = include_str!("../default_scene.toml");

impl Scene {
    /// Read a scene file; shader and texture paths are relative to its directory.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = crate::file_limit::read_text(path, crate::file_limit::MAX_SCENE_BYTES)
            .map_err(|e| SceneError(format!("cannot read `{}`: {e}", path.display())))?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Scene::parse(&text, &dir, &path.display().to_string())
    }

    /// The embedded default scene.
    pub fn default_scene() -> Result<Scene, SceneError> {
        Scene::parse(DEFAULT_SCENE, Path::new("."), "<default scene>")
    }

    /// Parse scene text; `dir` resolves relative paths, `name` is used in messages.
    pub fn parse(text: &str, dir: &Path, name: &str) -> Result<Scene, SceneError> {
        let file: SceneFile =
            toml::from_str(text).map_err(|e| SceneError(format!("{name}: {e}")))?;
        resolve(file, dir).map_err(|SceneError(m)| SceneError(format!("{name}: {m}")))
    }
}

fn finite<const N: usize>(at: &str, v: [f32; N]) -> Result<[f32; N], SceneError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        err(at, format!("every number must be finite, got {v:?}"))
    }
}

fn resolve(f: SceneFile, dir: &Path) -> Result<Scene, SceneError> {
    let [width, height] = f.size.unwrap_or([512, 512]);
    check_size("size", width, height)?;
    let background = finite("background", f.background.unwrap_or([0.0, 0.0, 0.0, 1.0]))?;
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
    let (shadows, shadow_pass) =
        crate::shadow::bake(&lights, &shadow_specs, &mut materials, &objects);
    Ok(Scene {
        width,
        height,
        background,
        camera,
        lights,
        materials,
        objects,
        shadows,
        shadow_pass,
    })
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

fn resolve_camera(c: &CameraDef) -> Result<CameraSpec, SceneError> {
    let orthographic = match c.kind.as_deref().unwrap_or("perspective") {
        "perspective" => false,
        "orthographic" => true,
        k => {
            return err(
                "camera.kind",
                format!("`{k}` is not a camera kind (perspective, orthographic)"),
            )
        }
    };
    let eye = Vec3::from(finite("camera.eye", c.eye)?);
    let target = Vec3::from(finite("camera.target", c.target)?);
    let up = Vec3::from(finite("camera.up", c.up.unwrap_or([0.0, 1.0, 0.0]))?);
    let forward = target - eye;
    if forward.length_squared() == 0.0 {
        return err("camera.target", "must differ from camera.eye");
    }
    if forward.cross(up).length_squared() < 1e-12 {
        return err("camera.up", "must not be parallel to the view direction");
    }
    let fov_y = c.fov_y.unwrap_or(45.0);
    if !(fov_y > 0.0 && fov_y < 180.0) {
        return err(
            "camera.fov_y",
            format!("{fov_y} is not in (0, 180) degrees"),
        );
    }
    let height = c.height.unwrap_or(2.0);
    if !(height > 0.0 && height.is_finite()) {
        return err("camera.height", format!("{height} must be positive"));
    }
    let (near, far) = (c.near.unwrap_or(0.1), c.far.unwrap_or(100.0));
    let near_ok = if orthographic {
        near.is_finite()
    } else {
        near > 0.0
    };
    if !near_ok || !far.is_finite() || far <= near {
        return err(
            "camera.near",
            format!("near {near} and far {far} need 0 < near < far (orthographic: near < far)"),
        );
    }
    Ok(CameraSpec {
        orthographic,
        eye,
        target,
        up,
        fov_y,
        height,
        near,
        far,
    })
}

fn resolve_light(at: &str, l: &LightDef) -> Result<Light, SceneError> {
    let kind = match l.kind.as_deref().unwrap_or("point") {
        "point" => match l.position {
            Some(p) => LightKind::Point(Vec3::from(finite(&format!("{at}.position"), p)?)),
            None => return err(at, "a point light needs `position`"),
        },
        "directional" => match l.direction {
            Some(d) => LightKind::Directional(Vec3::from(finite(&format!("{at}.direction"), d)?)),
            None => return err(at, "a directional light needs `direction`"),
        },
        "constant" => LightKind::Constant,
        k => {
            return err(
                format!("{at}.kind"),
                format!("`{k}` is not a light kind (point, directional, constant)"),
            )
        }
    };
    let attenuation = finite(
        &format!("{at}.attenuation"),
        l.attenuation.unwrap_or([1.0, 0.0, 0.0]),
    )?;
    if attenuation.iter().any(|&k| k < 0.0) || attenuation.iter().all(|&k| k == 0.0) {
        return err(
            format!("{at}.attenuation"),
            "k0, k1, k2 must be >= 0 and not all 0",
        );
    }
    Ok(Light {
        kind,
        intensity: Vec4::from(finite(&format!("{at}.color"), l.color)?),
        attenuation,
    })
}

fn resolve_shadow(
    at: &str,
    def: &LightDef,
    light: &Light,
) -> Result<Option<ShadowSpec>, SceneError> {
    let Some(d) = &def.shadow else {
        return Ok(None);
    };
    if light.kind == LightKind::Constant {
        return err(
            at,
            "a constant light has no position or direction to cast from",
        );
    }
    let dflt = ShadowSpec::default();
    let size = d.size.unwrap_or(dflt.size);
    if !(1..=MAX_MAP).contains(&size) {
        return err(
            format!("{at}.size"),
            format!("{size} is not in 1..={MAX_MAP}"),
        );
    }
    let mut spec = ShadowSpec { size, ..dflt };
    for (field, v, slot) in [
        ("bias", d.bias, &mut spec.bias),
        ("slope_bias", d.slope_bias, &mut spec.slope_bias),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v.abs() <= 1e3) {
                return err(
                    format!("{at}.{field}"),
                    format!("{v} must be finite, |x| <= 1000"),
                );
            }
            *slot = v;
        }
    }
    Ok(Some(spec))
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

fn resolve_texture(at: &str, t: &TextureDef, dir: &Path) -> Result<Texture, SceneError> {
    let format = choice(
        &format!("{at}.format"),
        t.format.as_deref(),
        Format::Unsigned,
        &[
            ("unsigned", Format::Unsigned),
            ("signed", Format::Signed),
            ("float", Format::Float),
            ("depth", Format::Depth),
            ("stencil", Format::Stencil),
        ],
    )?;
    let filter = choice(
        &format!("{at}.filter"),
        t.filter.as_deref(),
        Filter::Bilinear,
        &[
            ("nearest", Filter::Nearest),
            ("bilinear", Filter::Bilinear),
            ("trilinear", Filter::Trilinear),
        ],
    )?;
    let wrap = choice(
        &format!("{at}.wrap"),
        t.wrap.as_deref(),
        Wrap::Repeat,
        &[("repeat", Wrap::Repeat), ("clamp", Wrap::Clamp)],
    )?;
    if let Some(env) = &t.environment {
        return resolve_environment(at, t, env, filter);
    }
    match (&t.file, &t.procedural) {
        (Some(file), None) => {
            for (field, set) in [
                ("size", t.size.is_some()),
                ("cells", t.cells.is_some()),
                ("colors", t.colors.is_some()),
                ("amplitude", t.amplitude.is_some()),
            ] {
                if set {
                    return err(
                        format!("{at}.{field}"),
                        "only procedural textures take this field",
                    );
                }
            }
            let path: PathBuf = dir.join(file);
            Texture::load_png(&path, format, filter, wrap)
                .map_err(|e| SceneError(format!("{at}.file: {e}")))
        }
        (None, Some(kind)) => {
            let [w, h] = t.size.unwrap_or([256, 256]);
            let colors = t
                .colors
                .clone()
                .unwrap_or_else(|| vec![[0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0]]);
            for (i, c) in colors.iter().enumerate() {
                finite(&format!("{at}.colors[{i}]"), *c)?;
            }
            let two = |colors: &[[f32; 4]]| -> Result<[[f32; 4]; 2], SceneError> {
                match colors {
                    [a, b] => Ok([*a, *b]),
                    _ => err(
                        format!("{at}.colors"),
                        format!("needs two colours, got {}", colors.len()),
                    ),
                }
            };
            let p = match kind.as_str() {
                "checker" => Procedural::Checker {
                    cells: t.cells.unwrap_or(8),
                    colors: two(&colors)?,
                },
                "gradient" => Procedural::Gradient {
                    colors: two(&colors)?,
                },
                "solid" => Procedural::Solid {
                    color: *colors.first().unwrap_or(&[1.0; 4]),
                },
                "bumps" => {
                    let amplitude = t.amplitude.unwrap_or(0.25);
                    if !(amplitude.is_finite() && (0.0..=1.0).contains(&amplitude)) {
                        return err(
                            format!("{at}.amplitude"),
                            format!("{amplitude} is not in [0, 1]"),
                        );
                    }
                    Procedural::Bumps {
                        cells: t.cells.unwrap_or(8),
                        amplitude,
                    }
                }
                k => {
                    return err(
                        format!("{at}.procedural"),
                        format!("`{k}` is not one of checker, gradient, solid, bumps"),
                    )
                }
            };
            if t.amplitude.is_some() && kind != "bumps" {
                return err(
                    format!("{at}.amplitude"),
                    "only `procedural = \"bumps\"` takes an amplitude",
                );
            }
            let texels = p
                .texels(w, h, format)
                .map_err(|e| SceneError(format!("{at}.size: {e}")))?;
            Texture::new(w, h, texels, format, filter, wrap)
                .map_err(|e| SceneError(format!("{at}: {e}")))
        }
        _ => err(
            at,
            "give exactly one of `file`, `procedural` and `environment`",
        ),
    }
}

fn resolve_environment(
    at: &str,
    t: &TextureDef,
    env: &EnvironmentDef,
    filter: Filter,
) -> Result<Texture, SceneError> {
    for (field, set) in [
        ("file", t.file.is_some()),
        ("procedural", t.procedural.is_some()),
        ("size", t.size.is_some()),
        ("cells", t.cells.is_some()),
        ("colors", t.colors.is_some()),
        ("format", t.format.is_some()),
        ("wrap", t.wrap.is_some()),
        ("amplitude", t.amplitude.is_some()),
    ] {
        if set {
            return err(
                format!("{at}.{field}"),
                "an environment texture takes only `environment` and `filter`",
            );
        }
    }
    let sky_name = env.sky.as_deref().unwrap_or("day");
    let Some(sky) = Sky::named(sky_name) else {
        return err(
            format!("{at}.environment.sky"),
            format!("`{sky_name}` is not one of {}", SKY_NAMES.join(", ")),
        );
    };
    let layout = choice(
        &format!("{at}.environment.layout"),
        Some(env.layout.as_str()),
        EnvLayout::Cube,
        &[
            ("cube", EnvLayout::Cube),
            ("dual-paraboloid", EnvLayout::DualParaboloid),
            ("paraboloid-front", EnvLayout::ParaboloidFront),
            ("paraboloid-back", EnvLayout::ParaboloidBack),
        ],
    )?;
    let size = env.size.unwrap_or(64);
    if size == 0 || size > MAX_ENV_SIZE {
        return err(
            format!("{at}.environment.size"),
            format!("{size} is not a face side from 1 to {MAX_ENV_SIZE}"),
        );
    }
    if let Some(e) = env.exponent {
        if !(e.is_finite() && (0.0..=1e6).contains(&e)) {
            return err(
                format!("{at}.environment.exponent"),
                format!("{e} is not a Phong exponent from 0 to 1e6"),
            );
        }
    }
    EnvSpec {
        sky,
        layout,
        size,
        exponent: env.exponent,
        filter,
    }
    .build()
    .map_err(|e| SceneError(format!("{at}.environment: {e}")))
}

fn parse_component(at: &str, s: &str) -> Result<Component, SceneError> {
    if let Ok(k) = s.trim().parse::<f32>() {
        if k.is_finite() {
            return Ok(Component::Constant(k));
        }
    }
    let parsed = s.split_once('.').and_then(|(a, b)| {
        Some(Component::Dot(
            Vector::parse(a.trim())?,
            Vector::parse(b.trim())?,
        ))
    });
    parsed.map_or_else(
        || err(at, format!("`{s}` is neither a number nor a dot product `A.B` of xv yv zv xo yo zo xw yw zw wo wiL t n r b hL")),
        Ok,
    )
}

fn resolve_coords(
    at: &str,
    c: &CoordDef,
    shadows: &[Option<ShadowSpec>],
) -> Result<CoordSet, SceneError> {
    let lights = shadows.len();
    if c.offset.is_some() && c.shadow.is_none() {
        return err(
            format!("{at}.offset"),
            "only `shadow = L` coordinates take an offset",
        );
    }
    let source = match (c.uv, &c.texgen, c.shadow) {
        (Some(true), None, None) => CoordSource::Uv,
        (None, None, Some(l)) => {
            if shadows.get(l as usize).is_none_or(Option::is_none) {
                return err(
                    format!("{at}.shadow"),
                    format!("light {l} does not exist or has no `shadow = {{ .. }}`"),
                );
            }
            let offset = finite(&format!("{at}.offset"), c.offset.unwrap_or([0.0; 2]))?;
            CoordSource::Shadow {
                light: l,
                offset,
                to_map: Mat4::IDENTITY,
            }
        }
        (None, Some(tg), None) => {
            if tg.is_empty() || tg.len() > 4 {
                return err(
                    format!("{at}.texgen"),
                    format!("needs 1 to 4 components, got {}", tg.len()),
                );
            }
            let mut comps = [
                Component::Constant(0.0),
                Component::Constant(0.0),
                Component::Constant(0.0),
                Component::Constant(1.0),
            ];
            for (i, s) in tg.iter().enumerate() {
                let comp = parse_component(&format!("{at}.texgen[{i}]"), s)?;
                if let Component::Dot(a, b) = comp {
                    for l in [a.light(), b.light()].into_iter().flatten() {
                        if l as usize >= lights {
                            return err(
                                format!("{at}.texgen[{i}]"),
                                format!("light {l} does not exist (the scene has {lights})"),
                            );
                        }
                    }
                }
                comps[i] = comp;
            }
            CoordSource::TexGen(comps)
        }
        _ => {
            return err(
                at,
                "give exactly one of `uv = true`, `texgen` and `shadow = L`",
            )
        }
    };
    let matrix = match c.matrix {
        Some(rows) => {
            for (i, r) in rows.iter().enumerate() {
                finite(&format!("{at}.matrix[{i}]"), *r)?;
            }
            Mat4::from_cols_array_2d(&rows).transpose()
        }
        None => Mat4::IDENTITY,
    };
    Ok(CoordSet { source, matrix })
}

fn resolve_material(
    at: &str,
    name: &str,
    m: &MaterialDef,
    dir: &Path,
    textures: &BTreeMap<String, Arc<Texture>>,
    shadows: &[Option<ShadowSpec>],
) -> Result<Material, SceneError> {
    let lights = shadows.len();
    if let Some(def) = &m.brdf {
        if m.shader.is_some()
            || m.source.is_some()
            || m.reference.is_some()
            || !m.textures.is_empty()
            || !m.params.is_empty()
            || !m.coords.is_empty()
        {
            return err(
                at,
                "a `brdf` material generates its shader, textures and coords: give none of \
                 `shader`, `source`, `textures`, `params`, `coords`, `reference`",
            );
        }
        let shadowed: Vec<bool> = shadows.iter().map(Option::is_some).collect();
        let built = crate::brdf::material::build(at, def, textures, lights, &shadowed)
            .map_err(SceneError)?;
        let mut bindings: BTreeMap<String, String> = built
            .textures
            .keys()
            .map(|k| (k.clone(), k.clone()))
            .collect();
        for l in &built.shadow_lights {
            bindings.insert(format!("shadow{l}"), format!("light:{l}"));
        }
        let mut material = bind_material(
            at,
            name,
            &built.text,
            &format!("{at} (generated)"),
            &bindings,
            &BTreeMap::new(),
            &built.textures,
            shadows,
        )?;
        material.coords = built.coords;
        check_coords(at, &material)?;
        material.reference = built.reference;
        material.brdf_fits = built.fits;
        return Ok(material);
    }
    let (text, shown) = match (&m.shader, &m.source) {
        (Some(file), None) => {
            let path = dir.join(file);
            let text = crate::file_limit::read_text(&path, crate::file_limit::MAX_SHADER_BYTES)
                .map_err(|e| {
                    SceneError(format!(
                        "{at}.shader: cannot read `{}`: {e}",
                        path.display()
                    ))
                })?;
            (text, path.display().to_string())
        }
        (None, Some(src)) => (src.clone(), format!("{at}.source")),
        _ => {
            return err(
                at,
                "give exactly one of `shader` (a file) and `source` (inline text)",
            )
        }
    };
    let mut material = bind_material(
        at,
        name,
        &text,
        &shown,
        &m.textures,
        &m.params,
        textures,
        shadows,
    )?;
    material.coords = m
        .coords
        .iter()
        .enumerate()
        .map(|(i, c)| resolve_coords(&format!("{at}.coords[{i}]"), c, shadows))
        .collect::<Result<Vec<_>, _>>()?;
    check_coords(at, &material)?;
    if let Some(r) = &m.reference {
        material.reference = resolve_reference(&format!("{at}.reference"), r, lights)?;
    }
    Ok(material)
}

/// A shader material's declared exact model ([`crate::envmap::reference`]).
fn resolve_reference(
    at: &str,
    r: &ReferenceDef,
    lights: usize,
) -> Result<MaterialReference, SceneError> {
    use crate::envmap::reference::{GlossyBlend, GlossyReference, Weight};
    if r.glossy.is_empty()
        || r.glossy.len() > 3
        || r.glossy
            .iter()
            .any(|e| !(e.is_finite() && (0.0..=1e6).contains(e)))
    {
        return err(
            format!("{at}.glossy"),
            "needs 1 to 3 Phong exponents from 0 to 1e6, sharpest first",
        );
    }
    let default = match r.glossy.len() {
        1 => "none",
        2 => "sum",
        _ => "half-sum",
    };
    let weight = choice(
        &format!("{at}.weight"),
        Some(r.weight.as_deref().unwrap_or(default)),
        Weight::None,
        &[
            ("none", Weight::None),
            ("sum", Weight::Sum),
            ("half-sum", Weight::HalfSum),
        ],
    )?;
    let sky_name = r.sky.as_deref().unwrap_or("day");
    let Some(sky) = Sky::named(sky_name) else {
        return err(
            format!("{at}.sky"),
            format!("`{sky_name}` is not one of {}", SKY_NAMES.join(", ")),
        );
    };
    if r.tint.is_some() && r.bumps.is_none() {
        return err(
            format!("{at}.tint"),
            "only a `bumps` reference takes a tint",
        );
    }
    if let Some(b) = &r.bumps {
        return bump_reference(at, r, b, sky);
    }
    let light = r.light.unwrap_or(0);
    if weight != Weight::None && light as usize >= lights {
        return err(
            format!("{at}.light"),
            format!("light {light} does not exist (the scene has {lights})"),
        );
    }
    Ok(MaterialReference::Exact(Arc::new(GlossyReference {
        blend: GlossyBlend {
            exponents: r.glossy.clone(),
            weight,
        },
        sky,
        light,
    })))
}

/// `reference = { glossy = [e], bumps = {...}, tint = [...] }`: the bump-mapped mirror
/// ([`crate::envmap::bump`]); `e` is the env map's prefiltering exponent.
fn bump_reference(
    at: &str,
    r: &ReferenceDef,
    b: &BumpsDef,
    sky: Sky,
) -> Result<MaterialReference, SceneError> {
    use crate::envmap::bump::{BumpReflection, Bumps};
    if r.glossy.len() != 1 || r.weight.is_some() || r.light.is_some() {
        return err(
            format!("{at}.glossy"),
            "a `bumps` reference takes one exponent (the map's) and no weight or light",
        );
    }
    if !(b.amplitude.is_finite() && (0.0..=1.0).contains(&b.amplitude)) {
        return err(
            format!("{at}.bumps.amplitude"),
            format!("{} is not in [0, 1]", b.amplitude),
        );
    }
    let tint = r.tint.unwrap_or([1.0; 3]);
    if !tint.iter().all(|c| c.is_finite()) {
        return err(format!("{at}.tint"), "needs finite components");
    }
    Ok(MaterialReference::Exact(Arc::new(BumpReflection {
        sky,
        exponent: Some(r.glossy[0]),
        bumps: Bumps {
            cells: b.cells,
            amplitude: b.amplitude,
        },
        tint,
    })))
}

/// The shader's coordinate sets all defined.
fn check_coords(at: &str, m: &Material) -> Result<(), SceneError> {
    if let Some(&set) = m
        .needs
        .coord_sets
        .iter()
        .find(|&&s| s as usize >= m.coords.len())
    {
        return err(
            format!("{at}.coords"),
            format!(
                "the shader reads coordinate set {set} but only {} are defined",
                m.coords.len()
            ),
        );
    }
    Ok(())
}

/// Parse and check shader `text` and bind its textures (`bindings`: shader name -> key of
/// `textures`) and params; the coordinate sets are left empty for the caller.
#[allow(clippy::too_many_arguments)]
fn bind_material(
    at: &str,
    name: &str,
    text: &str,
    shown: &str,
    bindings: &BTreeMap<String, String>,
    param_values: &BTreeMap<String, [f32; 4]>,
    textures: &BTreeMap<String, Arc<Texture>>,
    shadows: &[Option<ShadowSpec>],
) -> Result<Material, SceneError> {
    let lights = shadows.len();
    let (program, info) =
        texshade_compiler::front::parse(text, &Limits::default()).map_err(|diags| {
            let rendered = texshade_compiler::front::render(&diags, shown, text);
            SceneError(format!("{at}: the shader has errors:\n{rendered}"))
        })?;
    let mut bound = Vec::with_capacity(program.textures.len());
    let mut shadow_maps = Vec::new();
    // A light's shadow map until the depth pass has run: nothing casts.
    let far = Arc::new(crate::shadow::far_texture());
    for (i, tname) in program.textures.iter().enumerate() {
        let Some(scene_name) = bindings.get(tname) else {
            return err(
                format!("{at}.textures"),
                format!("the shader samples `{tname}` but no texture is bound to it"),
            );
        };
        let light_map = scene_name
            .strip_prefix("light:")
            .map(|l| l.trim().parse::<u32>());
        let tex = match light_map {
            Some(Ok(l)) if shadows.get(l as usize).is_some_and(Option::is_some) => {
                shadow_maps.push((i, l));
                Some(&far)
            }
            Some(_) => {
                return err(
                    format!("{at}.textures.{tname}"),
                    format!("`{scene_name}`: no light of that number has `shadow = {{ .. }}`"),
                )
            }
            None => textures.get(scene_name),
        };
        let Some(tex) = tex else {
            return err(
                format!("{at}.textures.{tname}"),
                format!("no texture named `{scene_name}`"),
            );
        };
        let depth = program.texture_kinds.get(i) == Some(&TextureKind::Depth);
        if depth != (tex.format == Format::Depth) {
            return err(
                format!("{at}.textures.{tname}"),
                if depth {
                    "the shader declares a depth texture: bind a texture of format depth"
                } else {
                    "a depth texture can only be bound to a `depth_texture` of the shader"
                },
            );
        }
        bound.push(Arc::clone(tex));
    }
    if let Some(extra) = bindings.keys().find(|k| program.find_texture(k).is_none()) {
        return err(
            format!("{at}.textures.{extra}"),
            "the shader samples no texture of that name",
        );
    }
    let mut params = vec![[0.0; 4]; program.params.len()];
    for (pname, v) in param_values {
        let Some(id) = program.find_param(pname) else {
            return err(
                format!("{at}.params.{pname}"),
                "the shader reads no param of that name",
            );
        };
        params[id.0 as usize] = finite(&format!("{at}.params.{pname}"), *v)?;
    }
    if let Some(missing) = program
        .params
        .iter()
        .find(|p| !param_values.contains_key(*p))
    {
        return err(
            format!("{at}.params"),
            format!("the shader reads `param {missing}` but no value is given"),
        );
    }
    let mut needs = Needs::of(&program, &info, |t| {
        bound
            .get(t.0 as usize)
            .is_some_and(|x| x.filter == Filter::Trilinear)
    });
    // An environment map reads (s, t, r) as a direction: the sets it samples keep `r`.
    for input in info.stages.iter().flat_map(|s| &s.inputs) {
        if let Input::Texture { tex, set } = *input {
            if bound
                .get(tex.0 as usize)
                .is_some_and(|x| x.shape != Shape::Flat)
            {
                needs.r_unread.retain(|&s| s != set);
            }
        }
    }
    if let Some(&l) = needs.lights.iter().find(|&&l| l as usize >= lights) {
        return err(
            at,
            format!("the shader reads `lighting {l}` but the scene has {lights} light(s)"),
        );
    }
    let lod_textures = needs
        .lod
        .iter()
        .map(|&(t, set)| {
            let tex = &bound[t.0 as usize];
            (t.0 as usize, set, tex.width(), tex.height())
        })
        .collect();
    let layout = needs.layout();
    Ok(Material {
        name: name.to_string(),
        binding: Binding {
            program,
            textures: bound,
            params,
        },
        info,
        shader_name: shown.to_string(),
        shader_text: text.to_string(),
        needs,
        layout,
        coords: Vec::new(),
        lod_textures,
        reference: MaterialReference::default(),
        brdf_fits: Vec::new(),
        shadow_maps,
    })
}

fn resolve_object(
    at: &str,
    o: &ObjectDef,
    material: usize,
    dir: &Path,
) -> Result<Object, SceneError> {
    let explicit = [
        ("positions", o.positions.is_some()),
        ("uvs", o.uvs.is_some()),
        ("normals", o.normals.is_some()),
        ("tangents", o.tangents.is_some()),
        ("colors", o.colors.is_some()),
        ("triangles", o.triangles.is_some()),
    ];
    if o.mesh != "triangles" {
        if let Some((field, _)) = explicit.iter().find(|(_, set)| *set) {
            return err(
                format!("{at}.{field}"),
                "only `mesh = \"triangles\"` takes vertex data",
            );
        }
    }
    let segments = o.segments.unwrap_or(32);
    let mesh = match o.mesh.as_str() {
        "quad" => Mesh::quad(),
        "plane" => Mesh::plane(o.segments.unwrap_or(8)),
        "cube" => Mesh::cube(),
        "sphere" => Mesh::sphere(segments),
        "torus" => {
            let [major, minor] = finite(&format!("{at}.radii"), o.radii.unwrap_or([1.0, 0.35]))?;
            Mesh::torus(major, minor, segments)
        }
        "triangles" => explicit_mesh(at, o)?,
        "obj" => {
            let Some(file) = &o.file else {
                return err(at, "`mesh = \"obj\"` needs `file`");
            };
            crate::obj::load(&dir.join(file)).map_err(|e| SceneError(format!("{at}.file: {e}")))?
        }
        m => {
            return err(
                format!("{at}.mesh"),
                format!("`{m}` is not one of quad, plane, cube, sphere, torus, triangles, obj"),
            )
        }
    };
    if o.file.is_some() && o.mesh != "obj" {
        return err(format!("{at}.file"), "only `mesh = \"obj\"` takes a file");
    }
    mesh.validate()
        .map_err(|e| SceneError(format!("{at}: {e}")))?;
    let t = Vec3::from(finite(
        &format!("{at}.translate"),
        o.translate.unwrap_or([0.0; 3]),
    )?);
    let r = finite(&format!("{at}.rotate"), o.rotate.unwrap_or([0.0; 3]))?.map(f32::to_radians);
    let s = Vec3::from(finite(&format!("{at}.scale"), o.scale.unwrap_or([1.0; 3]))?);
    let model = Mat4::from_translation(t)
        * Mat4::from_euler(EulerRot::ZYX, r[2], r[1], r[0])
        * Mat4::from_scale(s);
    Ok(Object {
        mesh,
        model,
        material,
        color: Vec4::from(finite(&format!("{at}.color"), o.color.unwrap_or([1.0; 4]))?),
        casts_shadow: o.casts_shadow.unwrap_or(true),
    })
}

fn explicit_mesh(at: &str, o: &ObjectDef) -> Result<Mesh, SceneError> {
    let Some(positions) = &o.positions else {
        return err(at, "`mesh = \"triangles\"` needs `positions`");
    };
    let Some(triangles) = &o.triangles else {
        return err(at, "`mesh = \"triangles\"` needs `triangles`");
    };
    let n = positions.len();
    let positions: Vec<Vec3> = positions.iter().map(|&p| Vec3::from(p)).collect();
    // Default normals: the first triangle's geometric normal using the vertex, else +z.
    let mut normals = vec![Vec3::Z; n];
    if o.normals.is_none() {
        for t in triangles.iter().rev() {
            if t.iter().all(|&i| (i as usize) < n) {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                let g = (b - a).cross(c - a).normalize_or(Vec3::Z);
                for &i in t {
                    normals[i as usize] = g;
                }
            }
        }
    }
    Ok(Mesh {
        normals: o
            .normals
            .as_ref()
            .map_or(normals, |v| v.iter().map(|&x| Vec3::from(x)).collect()),
        tangents: o.tangents.as_ref().map_or(vec![Vec3::X; n], |v| {
            v.iter().map(|&x| Vec3::from(x)).collect()
        }),
        uvs: o.uvs.as_ref().map_or(vec![Vec2::ZERO; n], |v| {
            v.iter().map(|&x| Vec2::from(x)).collect()
        }),
        colors: o
            .colors
            .as_ref()
            .map(|v| v.iter().map(|&x| Vec4::from(x)).collect()),
        triangles: triangles.clone(),
        positions,
    })
}
