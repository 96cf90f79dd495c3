//! Separable BRDF materials in scenes: fitted at scene load, shaded by a generated shader.
//!
//! ```toml
//! [materials.metal]
//! brdf = { model = "ward", params = "alpha_x=0.1,alpha_y=0.4", terms = 3, resolution = 16 }
//!
//! [materials.wood]                   # equation 7: a diffuse texture plus the BRDF
//! brdf = { model = "cook-torrance", diffuse = "grain", diffuse_exponent = -1 }
//!
//! [materials.board]                  # equation 8: two BRDFs blended by a board's alpha
//! brdf = { model = "ward", blend = { model = "brushed", board = "chess" }, lights = [0, 1] }
//! ```
//!
//! Fields of `brdf` (all but `model` optional):
//!
//! | field | meaning | default |
//! | --- | --- | --- |
//! | `model` | `ward`, `cook-torrance` or `brushed` ([`super::model`]) | |
//! | `params` | `KEY=VALUE,...` of the model (as `texshade factor --params`) | model defaults |
//! | `cap` | largest tabulated `f_R` ([`super::FitOptions::cap`]) | 4 |
//! | `terms` | `N` separable terms fitted | 3 |
//! | `use_terms` | the shader samples only the first `n <= N` of them (truncating the rank-`N` fit, as a sweep over `n` does) | `N` |
//! | `resolution` | `R`: each factor texture is `R x R` | 16 |
//! | `impute` | imputation rounds of the fit | 4 |
//! | `texture_format` | `"8bit"` (the encoded bytes, as PNGs of `texshade factor` hold them) or `"float"` (the same scaled factors unquantised) | `"8bit"` |
//! | `lights` | the lights summed, each with its own two coordinate sets | `[0]` |
//! | `diffuse`, `diffuse_exponent` | equation 7: scene texture holding `d(x) / 2^D`, and `D` | none, 0 |
//! | `blend = { model, params, cap, board }` | equation 8: the second BRDF (same `terms`, `resolution`, format) and the scene texture whose alpha blends them | none |
//!
//! Every light of `lights` with a shadow map (`shadow = { .. }` on the light) shadows the
//! material (equation 9): its term is multiplied by the map's comparison, the map bound
//! as `shadowL` and its coordinates (`shadow = L`) at set `2 L (+ 1 with a surface set) +
//! k` for the `k`-th shadowed light.
//!
//! A `brdf` material takes none of `shader`, `source`, `textures`, `params` and `coords`:
//! it generates them. The fit runs at load (nothing is cached on disk; within one process
//! the last [`FIT_CACHE_SIZE`] fits are kept in memory, keyed by the model and options, so
//! a sweep reloading a scene refits nothing):
//! with the defaults (`R = 16`, 4 imputation rounds) it takes about 0.1 s per BRDF in
//! release; `R = 32` is an SVD of a 1024 x 1024 matrix per round, seconds.
//!
//! # Coordinates and textures
//!
//! For the `k`-th light `l` of `lights`, set `2k` is
//! [`CoordSource::HalfAngle`]`{ light: l, side: Half }` (`(s, t)`) and set `2k + 1` the
//! `Difference` side (`(u, v)`), homogeneous parabolic maps computed per vertex
//! ([`crate::vertex::half_angle`] states the approximation); the diffuse texture and the
//! board read the mesh uv at set `2 L`. Factor textures are named `a_g{i}`, `a_h{i}` (and
//! `b_...` for the blend's second BRDF), bilinear, clamped at the edges (the parabolic
//! disk never reaches them). Term 0 is unsigned, later terms signed (8-bit), or all
//! `float`. The material's reference model is [`crate::brdf::reference::BrdfReference`].

use std::collections::BTreeMap;
use std::fmt;
use std::sync::{Arc, Mutex, OnceLock};

use serde::Deserialize;

use super::encode::{decode_byte, term_scale};
use super::factor::{Fill, FitError};
use super::model::ParamError;
use super::shader::{self, Factored, Form, GenerateError, MAX_LIGHTS};
use super::{fit, Brdf, Fit, FitOptions};
use crate::brdf::reference::{BrdfReference, Form as RefForm};
use crate::exact::MaterialReference;
use crate::texture::{Filter, Format, Texture, TextureError, Wrap};
use crate::vertex::{CoordSet, CoordSource, HalfSide};

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BrdfDef {
    pub model: String,
    pub params: Option<String>,
    pub cap: Option<f64>,
    pub terms: Option<usize>,
    pub use_terms: Option<usize>,
    pub resolution: Option<usize>,
    pub impute: Option<usize>,
    pub texture_format: Option<String>,
    pub lights: Option<Vec<u32>>,
    pub diffuse: Option<String>,
    pub diffuse_exponent: Option<i32>,
    pub blend: Option<BlendDef>,
}

#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BlendDef {
    pub model: String,
    pub params: Option<String>,
    pub cap: Option<f64>,
    pub board: String,
}

pub const DEFAULT_TERMS: usize = 3;
pub const DEFAULT_RESOLUTION: usize = 16;
pub const DEFAULT_IMPUTE: usize = 4;
/// `D` of equation 7 when a `brdf` material names a `diffuse` texture but no exponent.
pub const DEFAULT_DIFFUSE_EXPONENT: i32 = 0;

/// How a factor texture stores its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TextureFormat {
    EightBit,
    Float,
}

impl TextureFormat {
    pub fn parse(s: &str) -> Option<TextureFormat> {
        match s {
            "8bit" => Some(TextureFormat::EightBit),
            "float" => Some(TextureFormat::Float),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            TextureFormat::EightBit => "8bit",
            TextureFormat::Float => "float",
        }
    }
}

/// The fit of one BRDF of a material, for reports.
#[derive(Clone, Debug, PartialEq)]
pub struct FitSummary {
    pub model: String,
    pub terms: usize,
    pub resolution: usize,
    pub format: TextureFormat,
    /// Relative error over valid samples with all `terms` terms (float fit).
    pub relative: f64,
    /// The same with the decoded 8-bit factors.
    pub relative_8bit: f64,
}

/// What a `brdf` material generates.
#[derive(Clone, Debug)]
pub struct Built {
    /// Concise shader text.
    pub text: String,
    /// Shader texture name -> texture.
    pub textures: BTreeMap<String, Arc<Texture>>,
    /// Lights whose shadow map the shader samples, as `shadowL` (bind to `"light:L"`).
    pub shadow_lights: Vec<u32>,
    pub coords: Vec<CoordSet>,
    pub reference: MaterialReference,
    pub fits: Vec<FitSummary>,
}

/// Why a `brdf` material cannot be built: the field it is about
/// (`materials.NAME.brdf.terms`) and what is wrong with it.
#[derive(Clone, Debug)]
pub struct BuildError {
    pub field: String,
    pub reason: BuildReason,
}

/// What is wrong with a field of a `brdf` material.
#[derive(Clone, Debug)]
pub enum BuildReason {
    /// `model` or `params` (the model's message).
    Model(ParamError),
    /// The fit's options, or the fit itself.
    Fit(FitError),
    Texture(TextureError),
    Shader(GenerateError),
    /// A value out of its range, or fields that exclude each other: the reason.
    Invalid(String),
}

impl fmt::Display for BuildReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BuildReason::Model(e) => write!(f, "{e}"),
            BuildReason::Fit(e) => write!(f, "{e}"),
            BuildReason::Texture(e) => write!(f, "factor texture: {e}"),
            BuildReason::Shader(e) => write!(f, "{e}"),
            BuildReason::Invalid(e) => f.write_str(e),
        }
    }
}

impl fmt::Display for BuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl std::error::Error for BuildError {}

fn fail<T>(field: impl Into<String>, reason: BuildReason) -> Result<T, BuildError> {
    Err(BuildError {
        field: field.into(),
        reason,
    })
}

fn invalid<T>(field: impl Into<String>, reason: impl Into<String>) -> Result<T, BuildError> {
    fail(field, BuildReason::Invalid(reason.into()))
}

fn model(at: &str, name: &str, params: Option<&str>) -> Result<Brdf, BuildError> {
    let mut b = match Brdf::by_name(name) {
        Ok(b) => b,
        Err(e) => return fail(format!("{at}.model"), BuildReason::Model(e)),
    };
    if let Err(e) = b.set_all(params.unwrap_or("")) {
        return fail(format!("{at}.params"), BuildReason::Model(e));
    }
    Ok(b)
}

/// The textures of one fitted BRDF under `prefix`.
fn factor_textures(
    prefix: &str,
    f: &Fit,
    terms: usize,
    format: TextureFormat,
    out: &mut BTreeMap<String, Arc<Texture>>,
) -> Result<(), TextureError> {
    let r = f.encoded.resolution;
    let side = r as u32;
    for (i, term) in f.encoded.terms.iter().take(terms).enumerate() {
        let (g, h, fmt): (Vec<f32>, Vec<f32>, Format) = match format {
            TextureFormat::EightBit => (
                term.g
                    .iter()
                    .map(|&c| decode_byte(c, term.signed))
                    .collect(),
                term.h
                    .iter()
                    .map(|&c| decode_byte(c, term.signed))
                    .collect(),
                if term.signed {
                    Format::Signed
                } else {
                    Format::Unsigned
                },
            ),
            TextureFormat::Float => {
                let (fg, fh) = (&f.factors.g[i], &f.factors.h[i]);
                match term_scale(fg, fh) {
                    Some((_, a, b)) => (
                        fg.iter().map(|x| (x / a) as f32).collect(),
                        fh.iter().map(|x| (x / b) as f32).collect(),
                        Format::Float,
                    ),
                    None => (vec![0.0; r * r], vec![0.0; r * r], Format::Float),
                }
            }
        };
        for (sidec, values) in [('g', g), ('h', h)] {
            let texels = values.iter().map(|&v| [v, v, v, 1.0]).collect();
            let tex = Texture::new(side, side, texels, fmt, Filter::Bilinear, Wrap::Clamp)?;
            out.insert(shader::texture_name(prefix, sidec, i), Arc::new(tex));
        }
    }
    Ok(())
}

/// Fits kept in memory per process.
pub const FIT_CACHE_SIZE: usize = 16;

type FitCache = Mutex<Vec<(String, Arc<Fit>)>>;

/// [`fit`], remembered: the key is the model with its parameters and the options.
fn cached_fit(brdf: &Brdf, opts: &FitOptions) -> Result<Arc<Fit>, super::factor::FitError> {
    static CACHE: OnceLock<FitCache> = OnceLock::new();
    let key = format!("{brdf:?} {opts:?}");
    let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
    let lookup = |c: &FitCache| {
        c.lock().ok().and_then(|v| {
            v.iter()
                .find(|(k, _)| *k == key)
                .map(|(_, f)| Arc::clone(f))
        })
    };
    if let Some(f) = lookup(cache) {
        return Ok(f);
    }
    let f = Arc::new(fit(brdf, opts)?);
    if let Ok(mut v) = cache.lock() {
        if v.len() >= FIT_CACHE_SIZE {
            v.remove(0);
        }
        v.push((key, Arc::clone(&f)));
    }
    Ok(f)
}

fn summary(name: &str, f: &Fit, terms: usize, format: TextureFormat) -> FitSummary {
    FitSummary {
        model: name.to_string(),
        terms,
        resolution: f.encoded.resolution,
        format,
        relative: f
            .reports
            .get(terms.saturating_sub(1))
            .map_or(0.0, |r| r.relative),
        relative_8bit: f.encoded.quantised_relative(&f.table, terms),
    }
}

/// Fit, encode and generate the material `at` (for messages) from `def`;
/// `scene_textures` resolves `diffuse` and `board`; the scene has `lights` lights, of
/// which `shadowed[l]` have a shadow map.
pub fn build(
    at: &str,
    def: &BrdfDef,
    scene_textures: &BTreeMap<String, Arc<Texture>>,
    lights: usize,
    shadowed: &[bool],
) -> Result<Built, BuildError> {
    let at = format!("{at}.brdf");
    let a = model(&at, &def.model, def.params.as_deref())?;
    let opts = FitOptions {
        resolution: def.resolution.unwrap_or(DEFAULT_RESOLUTION),
        terms: def.terms.unwrap_or(DEFAULT_TERMS),
        cap: def.cap.unwrap_or(FitOptions::default().cap),
        fill: Fill::Zero,
        impute: def.impute.unwrap_or(DEFAULT_IMPUTE),
    };
    if let Err(e) = opts.validate() {
        return fail(at, BuildReason::Fit(e));
    }
    let format = match def.texture_format.as_deref() {
        None => TextureFormat::EightBit,
        Some(s) => match TextureFormat::parse(s) {
            Some(f) => f,
            None => {
                return invalid(
                    format!("{at}.texture_format"),
                    format!("`{s}` is not one of 8bit, float"),
                )
            }
        },
    };
    let light_list = def.lights.clone().unwrap_or_else(|| vec![0]);
    if light_list.is_empty() || light_list.len() > MAX_LIGHTS {
        return invalid(
            format!("{at}.lights"),
            format!("give 1 to {MAX_LIGHTS} lights"),
        );
    }
    for (i, &l) in light_list.iter().enumerate() {
        if l as usize >= lights {
            return invalid(
                format!("{at}.lights[{i}]"),
                format!("light {l} does not exist (the scene has {lights})"),
            );
        }
        if light_list[..i].contains(&l) {
            return invalid(
                format!("{at}.lights[{i}]"),
                format!("light {l} is listed twice"),
            );
        }
    }
    let scene_tex = |field: &str, name: &str| match scene_textures.get(name) {
        Some(t) => Ok(Arc::clone(t)),
        None => invalid(
            format!("{at}.{field}"),
            format!("no texture named `{name}`"),
        ),
    };
    if def.diffuse.is_some() && def.blend.is_some() {
        return invalid(
            &at,
            "give at most one of `diffuse` (equation 7) and `blend` (equation 8)",
        );
    }
    if def.diffuse.is_none() && def.diffuse_exponent.is_some() {
        return invalid(format!("{at}.diffuse_exponent"), "only with `diffuse`");
    }
    let use_terms = def.use_terms.unwrap_or(opts.terms);
    if !(1..=opts.terms).contains(&use_terms) {
        return invalid(
            format!("{at}.use_terms"),
            format!(
                "{use_terms} is outside 1..={} (the fitted terms)",
                opts.terms
            ),
        );
    }
    let fit = |at: &str, brdf: &Brdf, opts: &FitOptions| {
        cached_fit(brdf, opts).map_err(|e| BuildError {
            field: at.to_string(),
            reason: BuildReason::Fit(e),
        })
    };
    let textures_of = |prefix, f: &Fit, out: &mut BTreeMap<String, Arc<Texture>>| {
        factor_textures(prefix, f, use_terms, format, out).map_err(|e| BuildError {
            field: at.clone(),
            reason: BuildReason::Texture(e),
        })
    };
    let fit_a = fit(&at, &a, &opts)?;
    let mut textures = BTreeMap::new();
    textures_of("a", &fit_a, &mut textures)?;
    let mut fits = vec![summary(a.name(), &fit_a, use_terms, format)];
    let fa = Factored {
        prefix: "a",
        encoded: &fit_a.encoded,
        terms: use_terms,
    };
    let mut needs_surface = false;
    let fit_b: Option<(Brdf, Arc<Fit>, Arc<Texture>)> = match &def.blend {
        None => None,
        Some(bd) => {
            let bat = format!("{at}.blend");
            let b = model(&bat, &bd.model, bd.params.as_deref())?;
            let bopts = FitOptions {
                cap: bd.cap.unwrap_or(opts.cap),
                ..opts
            };
            if let Err(e) = bopts.validate() {
                return fail(bat, BuildReason::Fit(e));
            }
            let fb = fit(&bat, &b, &bopts)?;
            textures_of("b", &fb, &mut textures)?;
            fits.push(summary(b.name(), &fb, use_terms, format));
            let board = scene_tex("blend.board", &bd.board)?;
            textures.insert("board".into(), Arc::clone(&board));
            needs_surface = true;
            Some((b, fb, board))
        }
    };
    let diffuse = match &def.diffuse {
        None => None,
        Some(name) => {
            let tex = scene_tex("diffuse", name)?;
            textures.insert("diffuse".into(), Arc::clone(&tex));
            needs_surface = true;
            Some((
                tex,
                def.diffuse_exponent.unwrap_or(DEFAULT_DIFFUSE_EXPONENT),
            ))
        }
    };
    let (form, ref_form) = match (&fit_b, &diffuse) {
        (Some((b, fb, board)), _) => (
            Form::Blend {
                a: fa,
                b: Factored {
                    prefix: "b",
                    encoded: &fb.encoded,
                    terms: use_terms,
                },
                board: "board",
            },
            RefForm::Blend {
                a,
                b: *b,
                board: Arc::clone(board),
            },
        ),
        (None, Some((tex, exponent))) => (
            Form::Diffuse {
                brdf: fa,
                texture: "diffuse",
                exponent: *exponent,
            },
            RefForm::Diffuse {
                brdf: a,
                texture: Arc::clone(tex),
                scale: 2f64.powi(*exponent),
            },
        ),
        (None, None) => (Form::Separable(fa), RefForm::Separable(a)),
    };
    let first_shadow_set = 2 * light_list.len() as u32 + needs_surface as u32;
    let mut shadow_sets = Vec::new();
    let mut shadow_lights = Vec::new();
    for &l in &light_list {
        if shadowed.get(l as usize).copied().unwrap_or(false) {
            shadow_sets.push(Some(first_shadow_set + shadow_lights.len() as u32));
            shadow_lights.push(l);
        } else {
            shadow_sets.push(None);
        }
    }
    let generated = match shader::generate_shadowed("brdf", &form, &light_list, &shadow_sets) {
        Ok(g) => g,
        Err(e) => return fail(at, BuildReason::Shader(e)),
    };
    let mut coords = Vec::new();
    for &l in &light_list {
        for side in [HalfSide::Half, HalfSide::Difference] {
            coords.push(CoordSet {
                source: CoordSource::HalfAngle { light: l, side },
                matrix: glam::Mat4::IDENTITY,
            });
        }
    }
    if needs_surface {
        coords.push(CoordSet {
            source: CoordSource::Uv,
            matrix: glam::Mat4::IDENTITY,
        });
    }
    for &l in &shadow_lights {
        // The scene fills in the light's map matrix once its view is fitted.
        coords.push(CoordSet {
            source: CoordSource::Shadow {
                light: l,
                offset: [0.0; 2],
                to_map: glam::Mat4::IDENTITY,
            },
            matrix: glam::Mat4::IDENTITY,
        });
    }
    Ok(Built {
        text: generated.text,
        textures,
        shadow_lights,
        coords,
        reference: MaterialReference::Exact(Arc::new(BrdfReference {
            form: ref_form,
            lights: light_list,
        })),
        fits,
    })
}

/// Settings a sweep forces on every `brdf` material of a scene
/// ([`crate::scene::SceneFile::override_brdf`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Override {
    pub terms: Option<usize>,
    pub use_terms: Option<usize>,
    pub resolution: Option<usize>,
    pub format: Option<TextureFormat>,
}

impl Override {
    /// `def` with every setting of `self` written into it; the others as they were.
    pub fn apply(&self, def: &mut BrdfDef) {
        if let Some(n) = self.terms {
            def.terms = Some(n);
        }
        if let Some(n) = self.use_terms {
            def.use_terms = Some(n);
        }
        if let Some(r) = self.resolution {
            def.resolution = Some(r);
        }
        if let Some(f) = self.format {
            def.texture_format = Some(f.name().to_string());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use texshade_vm::{FragmentInputs, TexId};

    /// One fragment: the material's textures sampled at fixed coordinate sets.
    struct Point<'a> {
        program: &'a texshade_vm::Program,
        textures: &'a BTreeMap<String, Arc<Texture>>,
        coords: Vec<[f32; 4]>,
        light: [f32; 4],
    }

    impl FragmentInputs for Point<'_> {
        fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
            let name = &self.program.textures[tex.0 as usize];
            self.textures[name].sample(coord, 0.0)
        }
        fn sample_depth(&self, _: TexId, _: [f32; 4]) -> f32 {
            0.0
        }
        fn coord_set(&self, k: u32) -> [f32; 4] {
            self.coords[k as usize]
        }
        fn light(&self, _: u32) -> [f32; 4] {
            self.light
        }
        fn color(&self) -> [f32; 4] {
            [1.0; 4]
        }
        fn param(&self, _: texshade_vm::ParamId) -> [f32; 4] {
            [0.0; 4]
        }
    }

    /// With a shadow map the light's term is multiplied by `depth <= stored`: the same
    /// value where lit, 0 where shadowed.
    #[test]
    fn shadowed_lights_multiply_by_the_map_comparison() {
        let def: BrdfDef =
            toml::from_str("model = \"ward\"\nterms = 2\nresolution = 8\nimpute = 1").unwrap();
        let plain = build("m", &def, &BTreeMap::new(), 1, &[]).unwrap();
        let built = build("m", &def, &BTreeMap::new(), 1, &[true]).unwrap();
        assert_eq!(built.shadow_lights, vec![0]);
        assert!(
            built.text.contains("depth 2") && built.text.contains("texture shadow0 2"),
            "{}",
            built.text
        );
        assert!(matches!(
            built.coords[2].source,
            CoordSource::Shadow { light: 0, .. }
        ));
        struct Stored<'a>(Point<'a>, f32);
        impl FragmentInputs for Stored<'_> {
            fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
                self.0.sample(tex, coord)
            }
            fn sample_depth(&self, _: TexId, _: [f32; 4]) -> f32 {
                self.1
            }
            fn coord_set(&self, k: u32) -> [f32; 4] {
                self.0.coord_set(k)
            }
            fn light(&self, l: u32) -> [f32; 4] {
                self.0.light(l)
            }
            fn color(&self) -> [f32; 4] {
                [1.0; 4]
            }
            fn param(&self, _: texshade_vm::ParamId) -> [f32; 4] {
                [0.0; 4]
            }
        }
        let (t, n) = (Vec3::X, Vec3::Z);
        let (wo, wi) = (
            Vec3::new(0.3, 0.1, 0.9).normalize(),
            Vec3::new(-0.3, -0.1, 0.9).normalize(),
        );
        let mut coords: Vec<[f32; 4]> = [HalfSide::Half, HalfSide::Difference]
            .map(|side| crate::vertex::half_angle(t, n, wo, wi, side).to_array())
            .to_vec();
        // Fragment depth r / q = 0.5.
        coords.push([0.5, 0.5, 0.5, 1.0]);
        let run = |b: &Built, stored: f32| {
            let (program, _) =
                texshade_compiler::front::parse(&b.text, &texshade_vm::Limits::default()).unwrap();
            let p = Point {
                program: &program,
                textures: &b.textures,
                coords: coords.clone(),
                light: [0.1, 0.1, 0.1, 1.0],
            };
            texshade_vm::run(&program, &Stored(p, stored)).unwrap().0
        };
        let mut want = run(&plain, 0.0);
        assert!(want[0] > 0.0);
        want[3] = 1.0;
        assert_eq!(run(&built, 0.7), want, "lit");
        assert_eq!(run(&built, f32::INFINITY), want, "outside the map: lit");
        assert_eq!(run(&built, 0.3), [0.0, 0.0, 0.0, 1.0], "shadowed, opaque");
    }

    #[test]
    fn generated_shader_follows_the_brdf_at_a_point() {
        let def: BrdfDef = toml::from_str(
            "model = \"ward\"\nparams = \"alpha_x=0.35,alpha_y=0.6\"\nterms = 5\nresolution = 12\n\
             texture_format = \"float\"\nimpute = 1",
        )
        .unwrap();
        let built = build("m", &def, &BTreeMap::new(), 1, &[]).unwrap();
        let (program, _) =
            texshade_compiler::front::parse(&built.text, &texshade_vm::Limits::default()).unwrap();
        let mut brdf = Brdf::by_name("ward").unwrap();
        brdf.set_all("alpha_x=0.35,alpha_y=0.6").unwrap();
        let (t, n) = (Vec3::X, Vec3::Z);
        for (wo, wi) in [
            (Vec3::new(0.3, 0.1, 0.9), Vec3::new(-0.3, -0.1, 0.9)),
            (Vec3::new(0.0, 0.5, 0.8), Vec3::new(0.2, -0.3, 0.9)),
            (Vec3::new(0.6, 0.0, 0.6), Vec3::new(0.0, 0.6, 0.6)),
        ] {
            let (wo, wi) = (wo.normalize(), wi.normalize());
            let coords = [HalfSide::Half, HalfSide::Difference]
                .map(|side| crate::vertex::half_angle(t, n, wo, wi, side).to_array())
                .to_vec();
            let e = 0.1f32;
            let p = Point {
                program: &program,
                textures: &built.textures,
                coords,
                light: [e, e, e, 1.0],
            };
            let got = texshade_vm::run(&program, &p).unwrap().0[0] as f64;
            let want = (brdf.eval(wo.as_dvec3(), wi.as_dvec3()) * e as f64).min(1.0);
            assert!(
                (got - want).abs() < 0.1 * want + 0.01,
                "{got} vs {want} at {wo:?} {wi:?}"
            );
        }
    }
}
