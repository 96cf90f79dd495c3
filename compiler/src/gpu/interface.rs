//! The interface of an emitted shader: what the host binds, under which names, where.
//!
//! The same facts go into the header comment of the GLSL and WGSL text and, as JSON
//! ([`Interface`] serialises), into `texshade compile --emit json`'s `"interface"` and the
//! `--emit glsl|wgsl` header. Layout:
//!
//! * one sampler per texture the output depends on, named after the texture (GLSL: a
//!   `sampler2D`, or `sampler2DShadow` for a depth texture; WGSL: `texture_2d<f32>` or
//!   `texture_depth_2d` named after it and a `sampler`/`sampler_comparison` named
//!   `NAME_sampler`, at `@group(0) @binding(2i + 1)` and `(2i + 2)` for texture i);
//! * one input per coordinate set K, `t{K}` (s, t, r, q), in increasing K: GLSL by name
//!   (`in vec4 t0;`), WGSL at `@location(i)`; then the vertex colour `color` if read;
//! * one vec4 uniform per light L, `E{L}` (its primary colour, SPEC's `lighting`), and per
//!   param P, `p_P`: GLSL plain uniforms; WGSL members of one uniform struct `TsUniforms`
//!   at `@group(0) @binding(0)`, member i at byte offset 16 i (std140 in the GLSL
//!   validation dialect as well);
//! * the fragment colour at output location 0, `ts_frag`.

use serde::Serialize;
use texshade_vm::Cmp;

use super::names::Names;

/// How a colour texture's stored texels become what texshade samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TextureFormat {
    /// The sampled value is used as it stands (a float, UNORM or SNORM texture holding
    /// what texshade's texture holds).
    AsSampled,
    /// Stored biased in an unsigned texture: the shader takes `2x - 1`.
    Signed,
    /// One channel `s` (red): the shader builds `(1, 1, 1, s)`.
    Stencil,
    /// A depth texture: a shadow sampler comparing its texel with a reference.
    Depth,
}

/// One texture's binding.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TextureIface {
    /// The texture's name in the shader file.
    pub name: String,
    /// The GLSL sampler's name and the WGSL texture's name.
    pub sampler: String,
    /// The WGSL sampler's name.
    pub wgsl_sampler: String,
    /// `sampler2D` or `sampler2DShadow`.
    pub glsl_type: &'static str,
    /// `texture_2d<f32>` or `texture_depth_2d`.
    pub wgsl_type: &'static str,
    /// WGSL bindings (group 0) of the texture and its sampler.
    pub wgsl_binding: [u32; 2],
    /// Suggested GL texture unit (its position here).
    pub unit: u32,
    pub format: TextureFormat,
    /// For a depth texture: the sampler's comparison function, as `D_ref OP D_texel`.
    #[serde(serialize_with = "ser_cmp")]
    pub compare: Option<Cmp>,
    /// Looked up at interpolated coordinates (implicit level of detail).
    pub interpolated: bool,
    /// Looked up at coordinates computed by an earlier stage (`texgen`): level 0.
    pub dependent: bool,
}

fn ser_cmp<S: serde::Serializer>(c: &Option<Cmp>, s: S) -> Result<S::Ok, S::Error> {
    match c {
        Some(c) => s.serialize_some(&serde_json::json!({
            "op": cmp_name(*c),
            "gl": gl_func(*c),
            "wgsl": wgsl_func(*c),
        })),
        None => s.serialize_none(),
    }
}

/// The stack op's name.
pub fn cmp_name(c: Cmp) -> &'static str {
    match c {
        Cmp::Lt => "lt",
        Cmp::Le => "le",
        Cmp::Gt => "gt",
        Cmp::Ge => "ge",
        Cmp::Eq => "eq",
        Cmp::Ne => "ne",
    }
}

/// `GL_TEXTURE_COMPARE_FUNC`.
pub fn gl_func(c: Cmp) -> &'static str {
    match c {
        Cmp::Lt => "GL_LESS",
        Cmp::Le => "GL_LEQUAL",
        Cmp::Gt => "GL_GREATER",
        Cmp::Ge => "GL_GEQUAL",
        Cmp::Eq => "GL_EQUAL",
        Cmp::Ne => "GL_NOTEQUAL",
    }
}

/// WebGPU's `GPUCompareFunction`.
pub fn wgsl_func(c: Cmp) -> &'static str {
    match c {
        Cmp::Lt => "less",
        Cmp::Le => "less-equal",
        Cmp::Gt => "greater",
        Cmp::Ge => "greater-equal",
        Cmp::Eq => "equal",
        Cmp::Ne => "not-equal",
    }
}

/// One interpolated coordinate set.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CoordIface {
    /// The absolute set index K.
    pub set: u32,
    pub name: String,
    /// WGSL `@location` (and the GLSL validation dialect's `layout(location)`).
    pub location: u32,
}

/// What a uniform holds.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UniformKind {
    /// The primary colour of light L (absolute index).
    Light(u32),
    /// Host-set param NAME.
    Param(String),
}

/// One vec4 uniform.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct UniformIface {
    pub name: String,
    pub holds: UniformKind,
    /// Byte offset in WGSL's `TsUniforms` (and the std140 block of the validation dialect).
    pub offset: u32,
}

/// Everything a host binds.
#[derive(Clone, Debug, PartialEq, Default, Serialize)]
pub struct Interface {
    pub textures: Vec<TextureIface>,
    pub coord_sets: Vec<CoordIface>,
    pub uniforms: Vec<UniformIface>,
    /// Whether the vertex colour is read (input `color`, after the coordinate sets).
    pub color: bool,
    /// `@location` of `color` when read.
    pub color_location: Option<u32>,
    /// The output: `ts_frag`, location 0.
    pub output: String,
    /// The WGSL uniform struct's binding (group 0) when there are uniforms.
    pub uniform_binding: Option<u32>,
    /// Limits a GPU may not have (e.g. more than 16 textures), said, not refused.
    pub notes: Vec<String>,
}

impl Interface {
    pub(super) fn add_coord_set(&mut self, set: u32) -> usize {
        self.coord_sets.push(CoordIface {
            set,
            name: format!("t{set}"),
            location: 0,
        });
        self.coord_sets.len() - 1
    }

    pub(super) fn add_uniform(&mut self, holds: UniformKind) -> usize {
        let name = match &holds {
            UniformKind::Light(l) => format!("E{l}"),
            UniformKind::Param(p) => format!("p_{p}"),
        };
        self.uniforms.push(UniformIface {
            name,
            holds,
            offset: 0,
        });
        self.uniforms.len() - 1
    }

    pub(super) fn add_texture(&mut self, name: &str, format: TextureFormat) -> usize {
        let depth = format == TextureFormat::Depth;
        self.textures.push(TextureIface {
            name: name.to_string(),
            sampler: String::new(),
            wgsl_sampler: String::new(),
            glsl_type: if depth {
                "sampler2DShadow"
            } else {
                "sampler2D"
            },
            wgsl_type: if depth {
                "texture_depth_2d"
            } else {
                "texture_2d<f32>"
            },
            wgsl_binding: [0, 0],
            unit: 0,
            format,
            compare: None,
            interpolated: false,
            dependent: false,
        });
        self.textures.len() - 1
    }

    /// Sort the inputs, assign names, locations, offsets and bindings.
    pub(super) fn finish(&mut self, mut names: Names) {
        // Coordinate sets and uniforms keep their numbering by index in the statements,
        // so they are not reordered; their locations follow the set numbers.
        let mut order: Vec<usize> = (0..self.coord_sets.len()).collect();
        order.sort_by_key(|&i| self.coord_sets[i].set);
        for (loc, &i) in order.iter().enumerate() {
            self.coord_sets[i].location = loc as u32;
        }
        for c in &self.coord_sets {
            names.fixed(&c.name);
        }
        self.color_location = self.color.then_some(self.coord_sets.len() as u32);
        names.fixed("color");
        self.output = names.fixed("ts_frag");
        for (i, u) in self.uniforms.iter_mut().enumerate() {
            if let UniformKind::Param(p) = &u.holds {
                u.name = names.own(&format!("p_{p}"), "p_", &[]);
            } else {
                names.fixed(&u.name);
            }
            u.offset = 16 * i as u32;
        }
        self.uniform_binding = (!self.uniforms.is_empty()).then_some(0);
        for (i, t) in self.textures.iter_mut().enumerate() {
            t.sampler = names.own(&t.name, "tex_", &["_sampler"]);
            t.wgsl_sampler = format!("{}_sampler", t.sampler);
            t.wgsl_binding = [2 * i as u32 + 1, 2 * i as u32 + 2];
            t.unit = i as u32;
        }
        if self.textures.len() > 16 {
            self.notes.push(format!(
                "{} textures: more than the 16 texture units OpenGL 3.3 and WebGPU guarantee",
                self.textures.len()
            ));
        }
        let inputs = self.coord_sets.len() + self.color as usize;
        if inputs > 15 {
            self.notes.push(format!(
                "{inputs} interpolated vec4 inputs: more than the 15 OpenGL 3.3 and WebGPU guarantee"
            ));
        }
    }

    /// The interface as comment lines (without the comment marker).
    pub fn describe(&self) -> Vec<String> {
        let mut out = Vec::new();
        for t in &self.textures {
            let how = match (t.format, t.compare) {
                (TextureFormat::Depth, Some(c)) => format!(
                    "depth texture `{}`: DEPTH_COMPONENT32F (f32 depths), NEAREST, compare mode COMPARE_REF_TO_TEXTURE, func {} / WebGPU compare `{}` (D_ref {} D_texel)",
                    t.name,
                    gl_func(c),
                    wgsl_func(c),
                    cmp_name(c)
                ),
                (TextureFormat::Depth, None) => format!("depth texture `{}`", t.name),
                (TextureFormat::Signed, _) => format!(
                    "texture `{}`, signed, stored biased in UNORM: the shader takes 2x - 1",
                    t.name
                ),
                (TextureFormat::Stencil, _) => format!(
                    "texture `{}`, stencil: its red channel s, sampled as (1, 1, 1, s)",
                    t.name
                ),
                (TextureFormat::AsSampled, _) => {
                    format!("texture `{}`, sampled values used as they stand", t.name)
                }
            };
            let lod = match (t.interpolated, t.dependent) {
                (true, true) => "; implicit LOD, and level 0 for dependent lookups",
                (false, true) => "; dependent lookups at level 0",
                _ => "",
            };
            out.push(format!(
                "{} {} (unit {}; WGSL {} + {} at bindings {}, {}): {how}{lod}",
                t.glsl_type,
                t.sampler,
                t.unit,
                t.sampler,
                t.wgsl_sampler,
                t.wgsl_binding[0],
                t.wgsl_binding[1]
            ));
        }
        let mut sets: Vec<&CoordIface> = self.coord_sets.iter().collect();
        sets.sort_by_key(|c| c.set);
        for c in sets {
            out.push(format!(
                "in vec4 {} (location {}): coordinate set {} (s, t, r, q)",
                c.name, c.location, c.set
            ));
        }
        if let Some(l) = self.color_location {
            out.push(format!("in vec4 color (location {l}): the vertex colour"));
        }
        for u in &self.uniforms {
            let what = match &u.holds {
                UniformKind::Light(l) => format!("light {l}'s primary colour E{l}"),
                UniformKind::Param(p) => format!("param `{p}`"),
            };
            out.push(format!(
                "uniform vec4 {} (WGSL TsUniforms at offset {}): {what}",
                u.name, u.offset
            ));
        }
        out.push(format!(
            "out vec4 {} (location 0): the fragment colour, each component in [0, 1]",
            self.output
        ));
        for n in &self.notes {
            out.push(format!("note: {n}"));
        }
        out
    }
}
