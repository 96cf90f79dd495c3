//! GPU back ends: a checked program as a GLSL or WGSL fragment shader with texshade's
//! exact semantics (SPEC section 1), so that a shader runs on any GPU.
//!
//! The back ends generate from the expression DAG ([`crate::dag::build`], not optimised),
//! the level where every value is an explicit op over explicit operands: the stack ops,
//! `base_light`/`base_param`, `shift` and `texgen` have become edges and fields, and the
//! meaning of each node is [`texshade_vm::Op::apply`]'s (the naive interpreter's). [`lower`]
//! turns it into a list of statements per stage ([`Lowered`]) and decides the interface
//! ([`Interface`]); [`glsl`] and [`wgsl`] print them. What the emitted code does, op by op:
//!
//! * every op's f32 result `x` becomes `clamp(x * 2^shift, -1, 1)`, the factor an exact
//!   power-of-two literal, left out for shift 0 (exact: `x * 1 = x`, and no op on values
//!   in [-1, 1] yields a NaN or an infinity, so the clamp alone is the result rule);
//! * access ops (samples, coordinate sets, lights, params, the vertex colour) go through
//!   `ts_in`: NaN -> 0 and +-inf -> +-1 decided on the bits (`isnan` may be compiled away
//!   under fast-math rules), then the clamp;
//! * `min`/`max`/`and`/`or` are `a < b ? a : b` and `a > b ? a : b` per component (as x86
//!   `minps`/`maxps`, which GLSL's `min` does not promise for signed zeros), `select` is
//!   `m > 0 ? a : b`, comparisons give 1 or 0;
//! * `dot3` is `(a.r*b.r + a.g*b.g) + a.b*b.b`, `dot4` adds `+ a.a*b.a` last, `lerp` is
//!   `a*(1-t) + b*t`, `mad` is `a*b + c`, written in that order. No fused multiply-add:
//!   GLSL declares their results `precise` (which needs `#version 400`; a shader without
//!   them is `#version 330`); WGSL has no `precise`, so each product inside them passes
//!   through a clamp to bounds it cannot exceed (|a*b| <= 1, |a*(1-t)| <= 2), an exact
//!   identity that no contraction can see through;
//! * the fragment colour is `x > 0 ? x : 0` of the output stage's result (already in
//!   [-1, 1]), as [`texshade_vm::value::fragment_component`];
//! * stages joined by `texgen` are computed in order in one shader, an earlier stage's
//!   result the coordinates of a later stage's lookups (dependent lookups, at level 0 as
//!   texshade's sampler does when there are no derivatives).
//!
//! Sampling is the host's business in texshade ([`texshade_vm::FragmentInputs::sample`]);
//! the shader reproduces the coordinate rule of texshade's sampler (`(s/q, t/q)` when q is
//! finite and neither 0 nor 1, `(s, t)` otherwise, non-finite results read as 0) and leaves
//! filtering and wrapping to the sampler state, which the interface documents
//! (docs/gpu.md says where GL's filtering differs from texshade's).
//!
//! Refused, with the reason ([`GpuError`]): a comparison between two depth textures (a
//! shadow sampler compares a texel with a reference, not two texels), and one depth
//! texture compared under two different functions (the function is sampler state).

pub mod glsl;
pub mod interface;
mod names;
pub mod wgsl;

use std::collections::HashMap;
use std::fmt;

use texshade_vm::{Cmp, Input, Op, Program, Shift};

use crate::dag::{self, CoordSource, Node, NodeId};
pub use interface::{Interface, TextureFormat};

/// Why a program has no exact GPU form.
#[derive(Clone, Debug, PartialEq)]
pub struct GpuError(pub String);

impl fmt::Display for GpuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for GpuError {}

/// What the back ends need to know beyond the program: how textures are stored.
#[derive(Clone, Debug, Default)]
pub struct GpuOptions {
    /// The shader's name for the header comment (a file name).
    pub source_name: String,
    /// Textures stored biased in an unsigned (UNORM) texture: the shader computes `2x - 1`,
    /// which for texshade's signed bytes (`c / 127.5 - 1`) is the same f32.
    pub signed_textures: Vec<String>,
    /// Textures stored as one channel `s` (a stencil or R8 texture): the shader builds
    /// `(1, 1, 1, s)` from the red channel.
    pub stencil_textures: Vec<String>,
}

/// Where a lookup's coordinates come from.
#[derive(Clone, Debug, PartialEq)]
pub enum Coord {
    /// Interpolated coordinate set, index into [`Interface::coord_sets`].
    Set(usize),
    /// A value computed earlier in the shader (a `texgen` of an earlier stage).
    Var(String),
}

/// A raw input read by an access op, clamped on the way in.
#[derive(Clone, Debug, PartialEq)]
pub enum Raw {
    /// Index into [`Interface::coord_sets`].
    Set(usize),
    /// Index into [`Interface::uniforms`].
    Uniform(usize),
    Color,
}

/// The right-hand side of one statement.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// An access op on a raw input: `ts_in(input)`.
    Input(Raw),
    /// A colour texture lookup (index into [`Interface::textures`]), through `ts_in`.
    Sample {
        tex: usize,
        coord: Coord,
    },
    /// A constant (already clamped by the access op).
    Const([f32; 4]),
    /// A computing op on earlier vec4 values, bottom operand first.
    Op {
        op: Op,
        shift: Shift,
        args: Vec<String>,
    },
    /// `depth K`: z/w of the coordinates, one unclamped float.
    Depth(Coord),
    /// A comparison of two depth floats; a splat vec4.
    DepthCmp {
        cmp: Cmp,
        a: String,
        b: String,
        shift: Shift,
    },
    /// A depth texture compared with a reference depth by its shadow sampler (the
    /// function is the texture's [`interface::TextureIface::compare`]); a splat vec4.
    Shadow {
        tex: usize,
        coord: Coord,
        reference: String,
        shift: Shift,
    },
    Swizzle {
        pattern: [u8; 4],
        arg: String,
    },
    /// Components whose bit is set from `b`, the rest from `a`.
    Mask {
        mask: u8,
        a: String,
        b: String,
    },
}

impl Expr {
    /// Whether the value is one float (a depth) rather than a vec4.
    pub fn is_float(&self) -> bool {
        matches!(self, Expr::Depth(_))
    }
}

/// `var = expr`.
#[derive(Clone, Debug, PartialEq)]
pub struct Stmt {
    pub var: String,
    pub expr: Expr,
}

/// One stage's statements, in dependency order.
#[derive(Clone, Debug, PartialEq)]
pub struct LoweredStage {
    pub name: String,
    pub stmts: Vec<Stmt>,
}

/// A program as GPU statements and its interface.
#[derive(Clone, Debug, PartialEq)]
pub struct Lowered {
    pub interface: Interface,
    pub stages: Vec<LoweredStage>,
    /// The variable holding the output stage's result.
    pub output: String,
    /// The program's (first) stage name and its source name, for the header.
    pub shader: String,
    pub source_name: String,
}

impl Lowered {
    /// The variable holding coordinate `c`: its input's name, or a computed coordinate.
    pub(crate) fn coord(&self, c: &Coord) -> String {
        match c {
            Coord::Set(i) => self.interface.coord_sets[*i].name.clone(),
            Coord::Var(v) => v.clone(),
        }
    }

    /// Whether an op multiplies and adds inside itself (mad, lerp, dot3, dot4), so a
    /// compiler could fuse it: GLSL then needs `precise` (version 400).
    pub fn needs_precise(&self) -> bool {
        self.stages.iter().flat_map(|s| &s.stmts).any(|s| {
            matches!(
                s.expr,
                Expr::Op {
                    op: Op::Mad | Op::Lerp | Op::Dot3 | Op::Dot4,
                    ..
                }
            )
        })
    }
}

/// How one operand of a depth comparison is delivered.
enum DepthOperand {
    /// A float computed in the shader (`depth K`).
    Value(String),
    /// A depth texture's texel at these coordinates.
    Texel { tex: usize, coord: Coord },
}

/// The comparison `r OP' D` that equals `D OP r` (a texel on the left).
fn flipped(cmp: Cmp) -> Cmp {
    match cmp {
        Cmp::Lt => Cmp::Gt,
        Cmp::Le => Cmp::Ge,
        Cmp::Gt => Cmp::Lt,
        Cmp::Ge => Cmp::Le,
        Cmp::Eq => Cmp::Eq,
        Cmp::Ne => Cmp::Ne,
    }
}

/// Lower a checked program to GPU statements and its interface.
pub fn lower(program: &Program, options: &GpuOptions) -> Result<Lowered, GpuError> {
    for (flag, list) in [
        ("signed", &options.signed_textures),
        ("stencil", &options.stencil_textures),
    ] {
        if let Some(n) = list.iter().find(|n| !program.textures.contains(n)) {
            return Err(GpuError(format!(
                "a {flag} texture `{n}` was named, but the shader samples no texture of that name"
            )));
        }
    }
    if let Some(n) = options
        .signed_textures
        .iter()
        .find(|n| options.stencil_textures.contains(n))
    {
        return Err(GpuError(format!(
            "texture `{n}` is named both signed and stencil"
        )));
    }
    let dag = dag::build(program).map_err(|e| GpuError(e.to_string()))?;
    let mut b = Builder {
        program,
        options,
        iface: Interface::default(),
        tex_index: HashMap::new(),
        set_index: HashMap::new(),
        uniform_index: HashMap::new(),
        results: HashMap::new(),
        names: names::Names::default(),
    };
    let mut stages = Vec::new();
    for (pos, stage) in dag.stages.iter().enumerate() {
        stages.push(b.stage(pos, stage)?);
    }
    let out = dag
        .stages
        .get(dag.output)
        .and_then(|s| s.results.first().copied().flatten())
        .ok_or_else(|| GpuError("the program has no output".into()))?;
    let output = var(dag.output, out);
    let shader = program
        .output_stage()
        .map(|s| program.stage(s).name.clone())
        .unwrap_or_default();
    let mut iface = b.iface;
    iface.finish(b.names);
    Ok(Lowered {
        interface: iface,
        stages,
        output,
        shader,
        source_name: options.source_name.clone(),
    })
}

/// The variable of node `id` of the stage at position `pos`.
fn var(pos: usize, id: NodeId) -> String {
    format!("v{pos}_{}", id.index())
}

struct Builder<'a> {
    program: &'a Program,
    options: &'a GpuOptions,
    iface: Interface,
    tex_index: HashMap<u16, usize>,
    set_index: HashMap<u32, usize>,
    uniform_index: HashMap<String, usize>,
    /// (stage id, result index) -> the variable holding it.
    results: HashMap<(u16, u32), String>,
    names: names::Names,
}

impl Builder<'_> {
    fn coord(&mut self, src: Option<CoordSource>, dependent: &mut bool) -> Result<Coord, GpuError> {
        match src {
            Some(CoordSource::Interpolated(set)) => Ok(Coord::Set(self.set(set))),
            Some(CoordSource::Stage { stage, index }) => {
                *dependent = true;
                self.results
                    .get(&(stage.0, index))
                    .cloned()
                    .map(Coord::Var)
                    .ok_or_else(|| {
                        GpuError(format!(
                            "texgen reads result {index} of stage {} before it is computed",
                            stage.0
                        ))
                    })
            }
            None => Err(GpuError("a lookup without coordinates".into())),
        }
    }

    fn set(&mut self, set: u32) -> usize {
        if let Some(&i) = self.set_index.get(&set) {
            return i;
        }
        let i = self.iface.add_coord_set(set);
        self.set_index.insert(set, i);
        i
    }

    fn uniform(&mut self, key: String, what: interface::UniformKind) -> usize {
        if let Some(&i) = self.uniform_index.get(&key) {
            return i;
        }
        let i = self.iface.add_uniform(what);
        self.uniform_index.insert(key, i);
        i
    }

    fn texture(&mut self, tex: u16, depth: bool, dependent: bool) -> usize {
        let i = match self.tex_index.get(&tex) {
            Some(&i) => i,
            None => {
                let name = self
                    .program
                    .textures
                    .get(tex as usize)
                    .cloned()
                    .unwrap_or_else(|| format!("texture{tex}"));
                let format = if depth {
                    TextureFormat::Depth
                } else if self.options.signed_textures.contains(&name) {
                    TextureFormat::Signed
                } else if self.options.stencil_textures.contains(&name) {
                    TextureFormat::Stencil
                } else {
                    TextureFormat::AsSampled
                };
                let i = self.iface.add_texture(&name, format);
                self.tex_index.insert(tex, i);
                i
            }
        };
        let t = &mut self.iface.textures[i];
        if dependent {
            t.dependent = true;
        } else {
            t.interpolated = true;
        }
        i
    }

    fn stage(&mut self, pos: usize, stage: &dag::DagStage) -> Result<LoweredStage, GpuError> {
        let live = stage.live();
        let mut stmts = Vec::new();
        for id in stage.ids() {
            if !live[id.index()] {
                continue;
            }
            let v = var(pos, id);
            let expr = match *stage.node(id) {
                Node::Input {
                    input,
                    coords,
                    depth,
                } => match input {
                    // A depth texel is read where it is compared (by the shadow sampler).
                    Input::Texture { .. } if depth => continue,
                    Input::Texture { tex, .. } => {
                        let mut dependent = false;
                        let coord = self.coord(coords, &mut dependent)?;
                        let tex = self.texture(tex.0, false, dependent);
                        Expr::Sample { tex, coord }
                    }
                    Input::TexCoord(_) => match self.coord(coords, &mut false)? {
                        Coord::Set(i) => Expr::Input(Raw::Set(i)),
                        // A texgen value: already clamped; the access op clamps again,
                        // which changes nothing (clamp is idempotent).
                        Coord::Var(name) => Expr::Swizzle {
                            pattern: [0, 1, 2, 3],
                            arg: name,
                        },
                    },
                    Input::Depth(_) => Expr::Depth(self.coord(coords, &mut false)?),
                    Input::Lighting(l) => Expr::Input(Raw::Uniform(
                        self.uniform(format!("E{l}"), interface::UniformKind::Light(l)),
                    )),
                    Input::Color => {
                        self.iface.color = true;
                        Expr::Input(Raw::Color)
                    }
                },
                Node::Const(bits) => Expr::Const(bits.map(f32::from_bits)),
                Node::Param(p) => {
                    let name = self
                        .program
                        .params
                        .get(p.0 as usize)
                        .cloned()
                        .unwrap_or_else(|| format!("param{}", p.0));
                    Expr::Input(Raw::Uniform(self.uniform(
                        format!("param {name}"),
                        interface::UniformKind::Param(name),
                    )))
                }
                Node::Op { op, shift, args } => {
                    let n = op.arity();
                    let depth_args = args[..n].iter().any(|a| stage.node(*a).is_depth());
                    match op {
                        Op::Cmp(cmp) if depth_args => {
                            self.depth_compare(pos, stage, cmp, shift, args[0], args[1])?
                        }
                        _ => Expr::Op {
                            op,
                            shift,
                            args: args[..n].iter().map(|a| var(pos, *a)).collect(),
                        },
                    }
                }
                Node::Swizzle { pattern, arg } => Expr::Swizzle {
                    pattern,
                    arg: var(pos, arg),
                },
                Node::Mask { mask, args } => Expr::Mask {
                    mask,
                    a: var(pos, args[0]),
                    b: var(pos, args[1]),
                },
            };
            stmts.push(Stmt { var: v, expr });
        }
        for (i, r) in stage.results.iter().enumerate() {
            if let Some(r) = r {
                if stage.node(*r).is_depth() {
                    return Err(GpuError(format!(
                        "stage `{}` leaves a depth value as a result",
                        stage.name
                    )));
                }
                self.results.insert((stage.id.0, i as u32), var(pos, *r));
            }
        }
        Ok(LoweredStage {
            name: stage.name.clone(),
            stmts,
        })
    }

    fn depth_operand(
        &mut self,
        pos: usize,
        stage: &dag::DagStage,
        id: NodeId,
    ) -> Result<DepthOperand, GpuError> {
        match *stage.node(id) {
            Node::Input {
                input: Input::Texture { tex, .. },
                coords,
                depth: true,
            } => {
                let mut dependent = false;
                let coord = self.coord(coords, &mut dependent)?;
                let tex = self.texture(tex.0, true, dependent);
                Ok(DepthOperand::Texel { tex, coord })
            }
            _ => Ok(DepthOperand::Value(var(pos, id))),
        }
    }

    fn depth_compare(
        &mut self,
        pos: usize,
        stage: &dag::DagStage,
        cmp: Cmp,
        shift: Shift,
        a: NodeId,
        b: NodeId,
    ) -> Result<Expr, GpuError> {
        let a = self.depth_operand(pos, stage, a)?;
        let b = self.depth_operand(pos, stage, b)?;
        let (tex, coord, reference, func) = match (a, b) {
            (DepthOperand::Value(a), DepthOperand::Value(b)) => {
                return Ok(Expr::DepthCmp { cmp, a, b, shift })
            }
            // `r OP D` is the shadow sampler's `D_ref OP D_t`.
            (DepthOperand::Value(r), DepthOperand::Texel { tex, coord }) => (tex, coord, r, cmp),
            (DepthOperand::Texel { tex, coord }, DepthOperand::Value(r)) => {
                (tex, coord, r, flipped(cmp))
            }
            (DepthOperand::Texel { tex: t1, .. }, DepthOperand::Texel { tex: t2, .. }) => {
                let n1 = &self.iface.textures[t1].name;
                let n2 = &self.iface.textures[t2].name;
                return Err(GpuError(format!(
                    "a comparison of two depth textures (`{n1}` and `{n2}`): a GPU shadow sampler compares a texel with a reference depth, not two texels"
                )));
            }
        };
        let t = &mut self.iface.textures[tex];
        match t.compare {
            Some(f) if f != func => {
                return Err(GpuError(format!(
                    "depth texture `{}` is compared with `{}` and with `{}`: the comparison function is the shadow sampler's state, one per texture",
                    t.name,
                    interface::cmp_name(f),
                    interface::cmp_name(func)
                )))
            }
            _ => t.compare = Some(func),
        }
        Ok(Expr::Shadow {
            tex,
            coord,
            reference,
            shift,
        })
    }
}

/// An f32 as a literal that reads back as the same f32 (Rust's shortest round-trip form,
/// with a `.0` where it would read as an integer).
pub(crate) fn literal(x: f32) -> String {
    let s = format!("{x:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

/// A constant 4-vector in the back end's constructor `ty` (`vec4`, `vec4<f32>`): one
/// literal when the four are the same bits, else all four.
pub(crate) fn vec4_literal(ty: &str, v: [f32; 4]) -> String {
    if v.iter().all(|x| x.to_bits() == v[0].to_bits()) {
        format!("{ty}({})", literal(v[0]))
    } else {
        let c: Vec<String> = v.iter().map(|&x| literal(x)).collect();
        format!("{ty}({})", c.join(", "))
    }
}

/// The exact factor `2^shift`, or `None` for shift 0.
pub(crate) fn factor(shift: Shift) -> Option<String> {
    (shift.get() != 0).then(|| literal(shift.factor()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn program(text: &str) -> Program {
        crate::front::parse(text, &crate::machine::Machine::default().limits())
            .expect("parses")
            .0
    }

    #[test]
    fn literals_read_back_exactly() {
        for x in [0.5f32, -0.5, 1.0, 0.1, 1e-7, 0.00390625, 256.0, -0.0] {
            let s = literal(x);
            assert_eq!(s.parse::<f32>().unwrap().to_bits(), x.to_bits(), "{s}");
            assert!(s.contains('.') || s.contains('e'), "{s}");
        }
        assert_eq!(factor(Shift::new(3).unwrap()).as_deref(), Some("8.0"));
        assert_eq!(
            factor(Shift::new(-8).unwrap()).as_deref(),
            Some("0.00390625")
        );
        assert_eq!(factor(Shift::ZERO), None);
    }

    #[test]
    fn two_depth_textures_compared_are_refused() {
        let p = program(
            "depth_texture m\ndepth_texture n\nshader s\n  texture m 0\n  texture n 0\n  lt\nend\n",
        );
        let e = lower(&p, &GpuOptions::default()).unwrap_err();
        assert!(e.0.contains("two depth textures"), "{e}");
    }

    #[test]
    fn one_depth_texture_under_two_functions_is_refused() {
        let p = program(
            "depth_texture m\nshader s\n  depth 1\n  texture m 0\n  le\n  depth 1\n  texture m 0\n  gt\n  add\nend\n",
        );
        let e = lower(&p, &GpuOptions::default()).unwrap_err();
        assert!(e.0.contains("compared with `le` and with `gt`"), "{e}");
    }

    #[test]
    fn a_texel_on_the_left_flips_the_sampler_function() {
        let p = program("depth_texture m\nshader s\n  texture m 0\n  depth 1\n  lt\nend\n");
        let l = lower(&p, &GpuOptions::default()).unwrap();
        assert_eq!(l.interface.textures[0].compare, Some(Cmp::Gt));
        let p = program("depth_texture m\nshader s\n  depth 1\n  texture m 0\n  le\nend\n");
        let l = lower(&p, &GpuOptions::default()).unwrap();
        assert_eq!(l.interface.textures[0].compare, Some(Cmp::Le));
    }

    #[test]
    fn texgen_makes_a_dependent_lookup_of_the_earlier_stage() {
        let p = program(
            "shader a\n  texcoord 0\n  texture m 0\n  add\nend\ntexgen a 2 1\nshader b\n  texture e 2\nend\n",
        );
        let l = lower(&p, &GpuOptions::default()).unwrap();
        assert_eq!(l.stages.len(), 2);
        let last = l.stages[1].stmts.last().unwrap();
        let Expr::Sample {
            tex,
            coord: Coord::Var(v),
        } = &last.expr
        else {
            panic!("{last:?}")
        };
        assert_eq!(l.interface.textures[*tex].name, "e");
        assert!(l.interface.textures[*tex].dependent);
        assert!(l.stages[0].stmts.iter().any(|s| &s.var == v));
    }

    #[test]
    fn named_formats_must_be_textures_of_the_shader() {
        let p = program("shader s\n  texture a 0\nend\n");
        let o = GpuOptions {
            signed_textures: vec!["b".into()],
            ..GpuOptions::default()
        };
        assert!(lower(&p, &o).unwrap_err().0.contains("`b`"));
    }
}
