//! The plan's text form: one block per pass, then the totals.

use std::fmt::Write;

use crate::Input;

use super::plan::{Expr, Leaf, Map, Plan, PlanStats};
use super::target::BlendOp;

fn leaf_name(l: &Leaf, plan: &Plan, textures: &[String], params: &[String]) -> String {
    let buf = |b: u32| {
        if b == plan.output {
            "framebuffer".to_string()
        } else {
            format!("buf{b}")
        }
    };
    match *l {
        Leaf::Input(Input::Texture { tex, set }) => format!(
            "{}({set})",
            textures.get(tex.0 as usize).map_or("?", |s| s.as_str())
        ),
        Leaf::Input(Input::TexCoord(k)) => format!("texcoord{k}"),
        Leaf::Input(Input::Lighting(k)) => format!("E{k}"),
        Leaf::Input(Input::Color) => "color".into(),
        Leaf::Input(Input::Depth(k)) => format!("depth{k}"),
        Leaf::Const(bits) => {
            let v = bits.map(f32::from_bits);
            if v.iter().all(|&x| x.to_bits() == v[0].to_bits()) {
                format!("{}", v[0])
            } else {
                format!("({}, {}, {}, {})", v[0], v[1], v[2], v[3])
            }
        }
        Leaf::Param(p) => params
            .get(p.0 as usize)
            .map_or("param?".into(), |s| format!("param {s}")),
        Leaf::Buffer(b) => buf(b),
        Leaf::Expanded(b) => format!("expand({})", buf(b)),
    }
}

/// One combiner stage as the plan shows it: `result = op args scale`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StageView {
    /// The stage's register, `r0`, `r1`, ... in evaluation order.
    pub result: String,
    pub op: &'static str,
    /// Operands with their input mapping written on (`-x`, `1-x`).
    pub args: Vec<String>,
    /// The output scale, a power of two (`2` for `x2`, `0.5` for `/2`).
    pub scale: f32,
}

/// One pass as the plan shows it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PassView {
    /// Re-rasterises the geometry (`true`) or is a screen-aligned quad over buffers.
    pub geometry: bool,
    /// The textures and buffers bound, in first-use order.
    pub textures: Vec<String>,
    pub stages: Vec<StageView>,
    /// `framebuffer` or `bufN`.
    pub dest: String,
    /// `null`: the result replaces the destination; `add` or `multiply`: blended into it.
    pub blend: Option<&'static str>,
    /// The value written: a stage register or a leaf.
    pub value: String,
    /// Stored scaled and biased, `(x + 1) / 2`.
    pub biased: bool,
}

/// A plan with its names resolved: what `texshade compile --target multipass` prints as
/// text and, serialised, as `--emit json`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PlanView {
    pub target: String,
    pub texture_units: u32,
    pub combiner_stages: u32,
    pub buffer_format: &'static str,
    pub passes: Vec<PassView>,
    pub totals: PlanStats,
}

/// Stages of `e` in evaluation order; returns the name of `e`'s value.
fn chain(e: &Expr, plan: &Plan, names: (&[String], &[String]), out: &mut Vec<StageView>) -> String {
    match e {
        Expr::Leaf(l) => leaf_name(l, plan, names.0, names.1),
        Expr::Stage { op, shift, args } => {
            let args: Vec<String> = args
                .iter()
                .map(|(m, x)| {
                    let n = chain(x, plan, names, out);
                    match m {
                        Map::Identity => n,
                        Map::Negate => format!("-{n}"),
                        Map::Invert => format!("1-{n}"),
                    }
                })
                .collect();
            let result = format!("r{}", out.len());
            out.push(StageView {
                result: result.clone(),
                op: op.name(),
                args,
                scale: 2f32.powi(shift.get() as i32),
            });
            result
        }
    }
}

impl StageView {
    fn text(&self) -> String {
        let scale = match self.scale {
            1.0 => String::new(),
            s if s > 1.0 => format!(" x{s}"),
            s => format!(" /{}", 1.0 / s),
        };
        format!(
            "{} = {} {}{scale}",
            self.result,
            self.op,
            self.args.join(", ")
        )
    }
}

impl Plan {
    /// The plan with texture and param names resolved, pass by pass.
    pub fn view(&self, textures: &[String], params: &[String]) -> PlanView {
        let buf = |b: u32| {
            if b == self.output {
                "framebuffer".to_string()
            } else {
                format!("buf{b}")
            }
        };
        let passes = self
            .passes
            .iter()
            .map(|p| {
                let mut leaves = Vec::new();
                collect_textures(&p.expr, &mut leaves);
                let mut stages = Vec::new();
                let value = chain(&p.expr, self, (textures, params), &mut stages);
                PassView {
                    geometry: p.expr.reads_geometry(),
                    textures: leaves
                        .iter()
                        .map(|l| leaf_name(l, self, textures, params))
                        .collect(),
                    stages,
                    dest: buf(p.dest),
                    blend: p.blend.map(|b| match b {
                        BlendOp::Add => "add",
                        BlendOp::Multiply => "multiply",
                    }),
                    value,
                    biased: p.biased,
                }
            })
            .collect();
        PlanView {
            target: self.target.name.clone(),
            texture_units: self.target.texture_units,
            combiner_stages: self.target.combiner_stages,
            buffer_format: self.target.buffer_format.name(),
            passes,
            totals: self.stats(),
        }
    }

    /// The plan as text: a block per pass (textures bound, combiner chain, blend,
    /// destination) and the totals.
    pub fn text(&self, textures: &[String], params: &[String]) -> String {
        self.view(textures, params).text()
    }
}

impl PlanView {
    /// The text form (`texshade compile --target multipass`).
    pub fn text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "target {} ({} texture units, {} combiner stages, {} buffers)",
            self.target, self.texture_units, self.combiner_stages, self.buffer_format
        );
        for (i, p) in self.passes.iter().enumerate() {
            let kind = if p.geometry {
                "geometry"
            } else {
                "screen quad"
            };
            let _ = writeln!(out, "pass {} ({kind})", i + 1);
            let _ = writeln!(
                out,
                "  textures: {}",
                if p.textures.is_empty() {
                    "-".into()
                } else {
                    p.textures.join(", ")
                }
            );
            for s in &p.stages {
                let _ = writeln!(out, "  {}", s.text());
            }
            let (dest, v) = (&p.dest, &p.value);
            let how = match p.blend {
                None => format!("{dest} = {v}"),
                Some("add") => format!("{dest} = {dest} + {v}"),
                Some(_) => format!("{dest} = {dest} * {v}"),
            };
            let bias = if p.biased {
                "  (stored biased: (x+1)/2)"
            } else {
                ""
            };
            let _ = writeln!(out, "  write: {how}{bias}");
        }
        let t = &self.totals;
        let _ = writeln!(
            out,
            "totals: {} passes, {} geometry passes, {} bytes/pixel of off-screen buffers \
             ({} live at peak), {} biased buffers, {} bit(s) lost to biasing",
            t.passes,
            t.geometry_passes,
            t.buffer_bytes_per_pixel,
            t.live_buffers,
            t.biased_buffers,
            t.bias_bits_lost
        );
        out
    }
}

fn collect_textures(e: &Expr, out: &mut Vec<Leaf>) {
    match e {
        Expr::Leaf(
            l @ (Leaf::Input(Input::Texture { .. }) | Leaf::Buffer(_) | Leaf::Expanded(_)),
        ) => {
            if !out.contains(l) {
                out.push(*l);
            }
        }
        Expr::Leaf(_) => {}
        Expr::Stage { args, .. } => args.iter().for_each(|(_, x)| collect_textures(x, out)),
    }
}
