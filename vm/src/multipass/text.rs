//! The plan's text form: one block per pass, then the totals.

use std::fmt::Write;

use crate::Input;

use super::plan::{Expr, Leaf, Map, Plan};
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

/// Stages of `e` in evaluation order; returns the name of `e`'s value.
fn chain(e: &Expr, plan: &Plan, names: (&[String], &[String]), out: &mut Vec<String>) -> String {
    match e {
        Expr::Leaf(l) => leaf_name(l, plan, names.0, names.1),
        Expr::Stage { op, shift, args } => {
            let a: Vec<String> = args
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
            let scale = match shift.get() {
                0 => String::new(),
                s if s > 0 => format!(" x{}", 1u32 << s),
                s => format!(" /{}", 1u32 << -s),
            };
            let r = format!("r{}", out.len());
            out.push(format!("{r} = {} {}{scale}", op.name(), a.join(", ")));
            r
        }
    }
}

impl Plan {
    /// The plan as text: a block per pass (textures bound, combiner chain, blend,
    /// destination) and the totals.
    pub fn text(&self, textures: &[String], params: &[String]) -> String {
        let mut out = String::new();
        let st = self.stats();
        let _ = writeln!(
            out,
            "target {} ({} texture units, {} combiner stages, {} buffers)",
            self.target.name,
            self.target.texture_units,
            self.target.combiner_stages,
            self.target.buffer_format.name()
        );
        for (i, p) in self.passes.iter().enumerate() {
            let kind = if p.expr.reads_geometry() {
                "geometry"
            } else {
                "screen quad"
            };
            let _ = writeln!(out, "pass {} ({kind})", i + 1);
            let mut leaves = Vec::new();
            collect_textures(&p.expr, &mut leaves);
            let bound: Vec<String> = leaves
                .iter()
                .map(|l| leaf_name(l, self, textures, params))
                .collect();
            let _ = writeln!(
                out,
                "  textures: {}",
                if bound.is_empty() {
                    "-".into()
                } else {
                    bound.join(", ")
                }
            );
            let mut stages = Vec::new();
            let v = chain(&p.expr, self, (textures, params), &mut stages);
            for s in &stages {
                let _ = writeln!(out, "  {s}");
            }
            let dest = if p.dest == self.output {
                "framebuffer".to_string()
            } else {
                format!("buf{}", p.dest)
            };
            let how = match p.blend {
                None => format!("{dest} = {v}"),
                Some(BlendOp::Add) => format!("{dest} = {dest} + {v}"),
                Some(BlendOp::Multiply) => format!("{dest} = {dest} * {v}"),
            };
            let bias = if p.biased {
                "  (stored biased: (x+1)/2)"
            } else {
                ""
            };
            let _ = writeln!(out, "  write: {how}{bias}");
        }
        let _ = writeln!(
            out,
            "totals: {} passes, {} geometry passes, {} bytes/pixel of off-screen buffers \
             ({} live at peak), {} biased buffers, {} bit(s) lost to biasing",
            st.passes,
            st.geometry_passes,
            st.buffer_bytes_per_pixel,
            st.live_buffers,
            st.biased_buffers,
            st.bias_bits_lost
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
