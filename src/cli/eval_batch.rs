//! `texshade eval FILE --batch INPUTS.json`: many fragments at once, each with its own
//! inputs, for comparing texshade with another implementation of the same shader (such as
//! the GLSL that `compile --emit glsl` writes, run by tools/gl_check.py).
//!
//! Every number is an f32 bit pattern (a u32), so NaNs, infinities and signed zeros pass
//! through exactly. The input file:
//!
//! ```json
//! { "fragments": N,
//!   "coord_sets": { "K": [4N bits] },          // set K of each fragment, (s, t, r, q)
//!   "lights": { "L": [4N or 4 bits] },          // light L's primary colour
//!   "params": { "NAME": [4N or 4 bits] },
//!   "color": [4N or 4 bits],                    // the vertex colour
//!   "textures": { "NAME": { "width": W, "height": H, "texels": [4WH bits, row 0 = v = 0],
//!                           "filter": "nearest" | "bilinear", "wrap": "repeat" | "clamp",
//!                           "format": "float" | "depth" } } }
//! ```
//!
//! Textures are sampled by texshade's own sampler (`texshade_pipeline::texture::Texture`,
//! level 0; a depth texture's red channel, nearest); anything not given reads as
//! (0, 0, 0, 0). The output is `{"fragments": N, "rgba_bits": [4N bits]}`: each
//! fragment's colour, on the naive interpreter (the oracle) or the VM.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;
use texshade_compiler::machine::Machine;
use texshade_pipeline::file_limit;
use texshade_pipeline::texture::{Filter, Format, Texture, Wrap};
use texshade_vm::{FragmentInputs, ParamId, Program, TexId};

use super::eval::Engine;
use super::source::Source;
use super::{CmdResult, Failure};

/// Largest batch file read (texels and fragments as JSON numbers).
const MAX_BATCH_BYTES: u64 = 256 << 20;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BatchFile {
    fragments: usize,
    #[serde(default)]
    coord_sets: BTreeMap<String, Vec<u32>>,
    #[serde(default)]
    lights: BTreeMap<String, Vec<u32>>,
    #[serde(default)]
    params: BTreeMap<String, Vec<u32>>,
    #[serde(default)]
    color: Option<Vec<u32>>,
    #[serde(default)]
    textures: BTreeMap<String, TextureDef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TextureDef {
    width: u32,
    height: u32,
    texels: Vec<u32>,
    #[serde(default = "nearest")]
    filter: String,
    #[serde(default = "repeat")]
    wrap: String,
    #[serde(default = "float")]
    format: String,
}

fn nearest() -> String {
    "nearest".into()
}
fn repeat() -> String {
    "repeat".into()
}
fn float() -> String {
    "float".into()
}

/// Per-fragment 4-vectors: one for all fragments, or one each.
struct PerFrag(Vec<[f32; 4]>);

impl PerFrag {
    fn new(what: &str, bits: &[u32], n: usize) -> Result<PerFrag, String> {
        if bits.len() != 4 && bits.len() != 4 * n {
            return Err(format!(
                "{what}: {} numbers; expected 4 (the same for every fragment) or 4 x {n} fragments",
                bits.len()
            ));
        }
        Ok(PerFrag(
            bits.chunks_exact(4)
                .map(|c| [0, 1, 2, 3].map(|i| f32::from_bits(c[i])))
                .collect(),
        ))
    }

    fn at(&self, i: usize) -> [f32; 4] {
        match self.0.len() {
            1 => self.0[0],
            _ => self.0.get(i).copied().unwrap_or([0.0; 4]),
        }
    }
}

/// The batch's inputs, indexed as the program numbers them.
struct Batch {
    sets: Vec<Option<PerFrag>>,
    lights: Vec<Option<PerFrag>>,
    params: Vec<Option<PerFrag>>,
    color: Option<PerFrag>,
    textures: Vec<Option<Texture>>,
}

fn index(what: &str, key: &str) -> Result<usize, String> {
    key.parse::<u32>()
        .map(|k| k as usize)
        .map_err(|_| format!("{what} `{key}`: expected a number"))
}

fn place(v: &mut Vec<Option<PerFrag>>, i: usize, p: PerFrag) {
    if v.len() <= i {
        v.resize_with(i + 1, || None);
    }
    v[i] = Some(p);
}

impl Batch {
    fn new(file: BatchFile, program: &Program) -> Result<Batch, String> {
        let n = file.fragments;
        let mut b = Batch {
            sets: Vec::new(),
            lights: Vec::new(),
            params: Vec::new(),
            color: None,
            textures: (0..program.textures.len()).map(|_| None).collect(),
        };
        for (k, bits) in &file.coord_sets {
            let i = index("coordinate set", k)?;
            if i > 255 {
                return Err(format!("coordinate set {k}: at most 255"));
            }
            place(
                &mut b.sets,
                i,
                PerFrag::new(&format!("coordinate set {k}"), bits, n)?,
            );
        }
        for (l, bits) in &file.lights {
            let i = index("light", l)?;
            if i > 255 {
                return Err(format!("light {l}: at most 255"));
            }
            place(
                &mut b.lights,
                i,
                PerFrag::new(&format!("light {l}"), bits, n)?,
            );
        }
        for (name, bits) in &file.params {
            let id = program
                .find_param(name)
                .ok_or_else(|| format!("param `{name}`: the shader reads no param of that name"))?;
            place(
                &mut b.params,
                id.0 as usize,
                PerFrag::new(&format!("param {name}"), bits, n)?,
            );
        }
        if let Some(bits) = &file.color {
            b.color = Some(PerFrag::new("color", bits, n)?);
        }
        for (name, t) in file.textures {
            let id = program.find_texture(&name).ok_or_else(|| {
                format!("texture `{name}`: the shader samples no texture of that name")
            })?;
            let at = |e: String| format!("texture `{name}`: {e}");
            let filter = match t.filter.as_str() {
                "nearest" => Filter::Nearest,
                "bilinear" => Filter::Bilinear,
                f => return Err(at(format!("filter `{f}`: expected nearest or bilinear"))),
            };
            let wrap = match t.wrap.as_str() {
                "repeat" => Wrap::Repeat,
                "clamp" => Wrap::Clamp,
                w => return Err(at(format!("wrap `{w}`: expected repeat or clamp"))),
            };
            let format = match t.format.as_str() {
                "float" => Format::Float,
                "depth" => Format::Depth,
                f => return Err(at(format!("format `{f}`: expected float or depth"))),
            };
            if t.texels.len() as u64 != 4 * t.width as u64 * t.height as u64 {
                return Err(at(format!(
                    "{} numbers for {}x{} texels (4 each)",
                    t.texels.len(),
                    t.width,
                    t.height
                )));
            }
            let texels = t
                .texels
                .chunks_exact(4)
                .map(|c| [0, 1, 2, 3].map(|i| f32::from_bits(c[i])))
                .collect();
            let tex = Texture::new(t.width, t.height, texels, format, filter, wrap)
                .map_err(|e| at(e.to_string()))?;
            b.textures[id.0 as usize] = Some(tex);
        }
        Ok(b)
    }
}

/// Fragment `i` of the batch.
struct Fragment<'a>(&'a Batch, usize);

fn get(v: &[Option<PerFrag>], k: usize, i: usize) -> [f32; 4] {
    v.get(k)
        .and_then(Option::as_ref)
        .map_or([0.0; 4], |p| p.at(i))
}

impl FragmentInputs for Fragment<'_> {
    fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
        match self.0.textures.get(tex.0 as usize).and_then(Option::as_ref) {
            Some(t) => t.sample(coord, 0.0),
            None => [0.0; 4],
        }
    }
    fn sample_depth(&self, tex: TexId, coord: [f32; 4]) -> f32 {
        match self.0.textures.get(tex.0 as usize).and_then(Option::as_ref) {
            Some(t) => t.sample_depth(coord),
            None => 0.0,
        }
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        get(&self.0.sets, set as usize, self.1)
    }
    fn light(&self, light: u32) -> [f32; 4] {
        get(&self.0.lights, light as usize, self.1)
    }
    fn color(&self) -> [f32; 4] {
        self.0.color.as_ref().map_or([0.0; 4], |p| p.at(self.1))
    }
    fn param(&self, param: ParamId) -> [f32; 4] {
        get(&self.0.params, param.0 as usize, self.1)
    }
}

pub fn run(file: &str, batch: &str, engine: Option<Engine>, machine: &Machine) -> CmdResult {
    let source = Source::read(file)?;
    let (program, _info) = source.program(&machine.limits())?;
    let text = file_limit::read_text(Path::new(batch), MAX_BATCH_BYTES)
        .map_err(|e| Failure::Error(format!("error: cannot read `{batch}`: {e}")))?;
    let parsed: BatchFile =
        serde_json::from_str(&text).map_err(|e| Failure::Error(format!("error: {batch}: {e}")))?;
    let n = parsed.fragments;
    let inputs =
        Batch::new(parsed, &program).map_err(|e| Failure::Error(format!("error: {batch}: {e}")))?;
    let failed = |e: &dyn std::fmt::Display| Failure::Error(format!("error: {}: {e}", source.name));
    let colours: Vec<[f32; 4]> = match engine.unwrap_or(Engine::Naive) {
        Engine::Naive => (0..n)
            .map(|i| texshade_vm::run(&program, &Fragment(&inputs, i)).map(|v| v.0))
            .collect::<Result<_, _>>()
            .map_err(|e| failed(&e))?,
        Engine::Vm => {
            let shader = texshade_compiler::Shader::compile(&source.text, machine)
                .map_err(|e| failed(&e))?;
            shader.shade(n, |i| Fragment(&inputs, i))
        }
        Engine::Lowp => {
            return Err(Failure::Usage(
                "error: --batch runs on the naive interpreter or the vm, not lowp".into(),
            ))
        }
    };
    let bits: Vec<u32> = colours.iter().flatten().map(|x| x.to_bits()).collect();
    let mut out = serde_json::json!({ "fragments": n, "rgba_bits": bits }).to_string();
    out.push('\n');
    super::output::emit(None, out.as_bytes())
}
