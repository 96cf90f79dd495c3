//! The GLSL back end: an OpenGL fragment shader, `#version 330 core`, or `#version 400
//! core` when an op needs `precise` (see [`super`] for what each op becomes).
//!
//! The text has two parts. The *declarations* (version, samplers, inputs, uniforms, the
//! output and one small lookup function per sampler) are OpenGL's. The *body* (after the
//! line [`BODY_MARK`]) is the same in every dialect: [`Dialect::Validation`] writes the
//! declarations as naga's GLSL front end wants them (Vulkan GLSL 4.50: separate textures
//! and samplers, a std140 uniform block, explicit locations, and `precise` defined away,
//! since naga does not parse it) in front of the very same body, so that `cargo test` can
//! parse and validate every statement the GL runs without a GPU.

use std::fmt::Write;

use super::interface::TextureFormat;
use super::{factor, vec4_literal, Coord, Expr, Lowered, Raw};
use texshade_vm::{Cmp, Op, Shift};

/// The line that starts the dialect-independent body.
pub const BODY_MARK: &str = "// ---- texshade body: the same in every GLSL dialect ----";

/// Which declarations to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dialect {
    /// OpenGL 3.3 / 4.0 core: what `texshade compile --emit glsl` writes.
    OpenGl,
    /// Vulkan-style GLSL 4.50 for naga's validator (not for a driver: `precise` is
    /// defined away).
    Validation,
}

const XYZW: [char; 4] = ['x', 'y', 'z', 'w'];

/// The GLSL version the shader needs: 400 for `precise`, else 330.
pub fn version(l: &Lowered) -> u32 {
    if l.needs_precise() {
        400
    } else {
        330
    }
}

pub fn emit(l: &Lowered, dialect: Dialect) -> String {
    let mut s = String::new();
    let version = version(l);
    let _ = writeln!(
        s,
        "// texshade: shader `{}`{} as an OpenGL fragment shader (GLSL {}.{:02} core).",
        l.shader,
        if l.source_name.is_empty() {
            String::new()
        } else {
            format!(" ({})", l.source_name)
        },
        version / 100,
        version % 100
    );
    for line in SEMANTICS {
        let _ = writeln!(s, "// {line}");
    }
    if version == 400 {
        let _ = writeln!(
            s,
            "// Version 4.00 for `precise`: mad, lerp, dot3 and dot4 round each step (no fused multiply-add)."
        );
    }
    let _ = writeln!(s, "// Interface:");
    for line in l.interface.describe() {
        let _ = writeln!(s, "//   {line}");
    }
    match dialect {
        Dialect::OpenGl => declarations_gl(&mut s, l, version),
        Dialect::Validation => declarations_validation(&mut s, l),
    }
    s.push_str(BODY_MARK);
    s.push('\n');
    body(&mut s, l);
    s
}

/// The semantics, for every header.
pub(super) const SEMANTICS: &[&str] = &[
    "Semantics (texshade SPEC section 1, docs/gpu.md): every op's f32 result times 2^shift,",
    "clamped to [-1, 1]; inputs NaN -> 0, then clamped; min/max/select/compares per",
    "component as x86; dot3, dot4, lerp and mad in SPEC's order; the output max(x, 0).",
];

fn declarations_gl(s: &mut String, l: &Lowered, version: u32) {
    let i = &l.interface;
    let _ = writeln!(s, "#version {version} core");
    for t in &i.textures {
        let _ = writeln!(s, "uniform {} {};", t.glsl_type, t.sampler);
    }
    let mut sets: Vec<_> = i.coord_sets.iter().collect();
    sets.sort_by_key(|c| c.set);
    for c in sets {
        let _ = writeln!(s, "in vec4 {};", c.name);
    }
    if i.color {
        let _ = writeln!(s, "in vec4 color;");
    }
    for u in &i.uniforms {
        let _ = writeln!(s, "uniform vec4 {};", u.name);
    }
    let _ = writeln!(s, "layout(location = 0) out vec4 {};", i.output);
    lookups(s, l, |t| t.sampler.clone());
}

fn declarations_validation(s: &mut String, l: &Lowered) {
    let i = &l.interface;
    let _ = writeln!(s, "#version 450");
    let _ = writeln!(s, "#define precise");
    if !i.uniforms.is_empty() {
        let members: Vec<String> = i
            .uniforms
            .iter()
            .map(|u| format!("vec4 {};", u.name))
            .collect();
        let _ = writeln!(
            s,
            "layout(set = 0, binding = 0, std140) uniform TsUniforms {{ {} }};",
            members.join(" ")
        );
    }
    for t in &i.textures {
        let sampler = if t.format == TextureFormat::Depth {
            "samplerShadow"
        } else {
            "sampler"
        };
        let _ = writeln!(
            s,
            "layout(set = 0, binding = {}) uniform texture2D {};",
            t.wgsl_binding[0], t.sampler
        );
        let _ = writeln!(
            s,
            "layout(set = 0, binding = {}) uniform {sampler} {};",
            t.wgsl_binding[1], t.wgsl_sampler
        );
    }
    let mut sets: Vec<_> = i.coord_sets.iter().collect();
    sets.sort_by_key(|c| c.set);
    for c in sets {
        let _ = writeln!(s, "layout(location = {}) in vec4 {};", c.location, c.name);
    }
    if let Some(loc) = i.color_location {
        let _ = writeln!(s, "layout(location = {loc}) in vec4 color;");
    }
    let _ = writeln!(s, "layout(location = 0) out vec4 {};", i.output);
    lookups(s, l, |t| {
        let ty = if t.format == TextureFormat::Depth {
            "sampler2DShadow"
        } else {
            "sampler2D"
        };
        format!("{ty}({}, {})", t.sampler, t.wgsl_sampler)
    });
}

/// One lookup function per sampler and kind of lookup: `ts_tex_NAME(st)` (implicit LOD),
/// `ts_tex0_NAME(st)` (level 0, for dependent lookups), `ts_cmp_NAME(st, ref)`; their
/// parameters are `ts_`-prefixed so that no texture name can be shadowed by one.
fn lookups(
    s: &mut String,
    l: &Lowered,
    sampler: impl Fn(&super::interface::TextureIface) -> String,
) {
    for t in &l.interface.textures {
        let smp = sampler(t);
        if t.format == TextureFormat::Depth {
            let _ = writeln!(
                s,
                "float ts_cmp_{}(vec2 ts_st, float ts_ref) {{ return texture({smp}, vec3(ts_st, ts_ref)); }}",
                t.sampler
            );
            continue;
        }
        if t.interpolated {
            let _ = writeln!(
                s,
                "vec4 ts_tex_{}(vec2 ts_st) {{ return texture({smp}, ts_st); }}",
                t.sampler
            );
        }
        if t.dependent {
            let _ = writeln!(
                s,
                "vec4 ts_tex0_{}(vec2 ts_st) {{ return textureLod({smp}, ts_st, 0.0); }}",
                t.sampler
            );
        }
    }
}

/// What the body's helpers need.
#[derive(Default)]
struct Uses {
    input: bool,
    uv: bool,
    min: bool,
    max: bool,
    select: bool,
}

fn uses(l: &Lowered) -> Uses {
    let mut u = Uses::default();
    for st in l.stages.iter().flat_map(|s| &s.stmts) {
        match &st.expr {
            Expr::Input(_) => u.input = true,
            Expr::Sample { .. } => {
                u.input = true;
                u.uv = true;
            }
            Expr::Shadow { .. } => u.uv = true,
            Expr::Op { op, .. } => match op {
                Op::Min | Op::And => u.min = true,
                Op::Max | Op::Or => u.max = true,
                Op::Select => u.select = true,
                _ => {}
            },
            _ => {}
        }
    }
    u
}

fn body(s: &mut String, l: &Lowered) {
    let u = uses(l);
    if u.input {
        s.push_str(
            "// An access op's value: NaN -> 0 and +-inf -> +-1 by the bits, then clamped to [-1, 1].\n\
             vec4 ts_in(vec4 x) {\n\
             \x20 uvec4 bits = floatBitsToUint(x);\n\
             \x20 uvec4 mag = bits & uvec4(0x7fffffffu);\n\
             \x20 vec4 inf = mix(vec4(1.0), vec4(-1.0), greaterThanEqual(bits, uvec4(0x80000000u)));\n\
             \x20 vec4 odd = mix(inf, vec4(0.0), greaterThan(mag, uvec4(0x7f800000u)));\n\
             \x20 return mix(clamp(x, -1.0, 1.0), odd, greaterThanEqual(mag, uvec4(0x7f800000u)));\n\
             }\n",
        );
    }
    if u.uv {
        s.push_str(
            "// texshade's sampler coordinates: (s/q, t/q) when q is finite and not 0 or 1, else (s, t);\n\
             // a non-finite result reads as 0.\n\
             vec2 ts_uv(vec4 c) {\n\
             \x20 bool divide = (floatBitsToUint(c.w) & 0x7fffffffu) < 0x7f800000u && c.w != 0.0 && c.w != 1.0;\n\
             \x20 vec2 uv = divide ? c.xy / c.w : c.xy;\n\
             \x20 return mix(vec2(0.0), uv, lessThan(floatBitsToUint(uv) & uvec2(0x7fffffffu), uvec2(0x7f800000u)));\n\
             }\n",
        );
    }
    if u.min {
        s.push_str("vec4 ts_min(vec4 a, vec4 b) { return mix(b, a, lessThan(a, b)); }\n");
    }
    if u.max {
        s.push_str("vec4 ts_max(vec4 a, vec4 b) { return mix(b, a, greaterThan(a, b)); }\n");
    }
    if u.select {
        s.push_str(
            "vec4 ts_select(vec4 a, vec4 b, vec4 m) { return mix(b, a, greaterThan(m, vec4(0.0))); }\n",
        );
    }
    s.push_str(
        "// The fragment colour: x where x > 0, else +0 (by the bits: a compiler may turn a\n\
         // select against 0 into max(x, 0), which can keep -0).\n\
         vec4 ts_out(vec4 x) {\n\
         \x20 uvec4 keep = uvec4(greaterThan(x, vec4(0.0))) * 0xffffffffu;\n\
         \x20 return uintBitsToFloat(floatBitsToUint(x) & keep);\n\
         }\n",
    );
    s.push_str("void main() {\n");
    for stage in &l.stages {
        let _ = writeln!(s, "  // stage `{}`", stage.name);
        for st in &stage.stmts {
            let (ty, rhs) = statement(l, &st.expr);
            let _ = writeln!(s, "  {ty} {} = {rhs};", st.var);
        }
    }
    let _ = writeln!(s, "  {} = ts_out({});", l.interface.output, l.output);
    s.push_str("}\n");
}

/// `clamp(raw * 2^shift, -1, 1)`.
fn finish(raw: &str, shift: Shift) -> String {
    match factor(shift) {
        None => format!("clamp({raw}, -1.0, 1.0)"),
        Some(f) => format!("clamp(({raw}) * {f}, -1.0, 1.0)"),
    }
}

fn cmp_fn(c: Cmp) -> &'static str {
    match c {
        Cmp::Lt => "lessThan",
        Cmp::Le => "lessThanEqual",
        Cmp::Gt => "greaterThan",
        Cmp::Ge => "greaterThanEqual",
        Cmp::Eq => "equal",
        Cmp::Ne => "notEqual",
    }
}

pub(super) fn cmp_op(c: Cmp) -> &'static str {
    match c {
        Cmp::Lt => "<",
        Cmp::Le => "<=",
        Cmp::Gt => ">",
        Cmp::Ge => ">=",
        Cmp::Eq => "==",
        Cmp::Ne => "!=",
    }
}

/// The type (with `precise` where a compiler could fuse) and the right-hand side.
fn statement(l: &Lowered, e: &Expr) -> (&'static str, String) {
    match e {
        Expr::Input(r) => {
            let name = match r {
                Raw::Set(i) => l.interface.coord_sets[*i].name.clone(),
                Raw::Uniform(i) => l.interface.uniforms[*i].name.clone(),
                Raw::Color => "color".to_string(),
            };
            ("vec4", format!("ts_in({name})"))
        }
        Expr::Sample { tex, coord: c } => {
            let t = &l.interface.textures[*tex];
            let f = if matches!(c, Coord::Var(_)) {
                "ts_tex0_"
            } else {
                "ts_tex_"
            };
            let look = format!("{f}{}(ts_uv({}))", t.sampler, l.coord(c));
            let v = match t.format {
                TextureFormat::Signed => format!("2.0 * {look} - 1.0"),
                TextureFormat::Stencil => format!("vec4(1.0, 1.0, 1.0, {look}.r)"),
                _ => look,
            };
            ("vec4", format!("ts_in({v})"))
        }
        Expr::Const(v) => ("vec4", vec4_literal("vec4", *v)),
        Expr::Depth(c) => {
            let c = l.coord(c);
            ("float", format!("{c}.z / {c}.w"))
        }
        Expr::DepthCmp { cmp, a, b, shift } => (
            "vec4",
            format!(
                "vec4({})",
                finish(&format!("float({a} {} {b})", cmp_op(*cmp)), *shift)
            ),
        ),
        Expr::Shadow {
            tex,
            coord: c,
            reference,
            shift,
        } => {
            let t = &l.interface.textures[*tex];
            let look = format!("ts_cmp_{}(ts_uv({}), {reference})", t.sampler, l.coord(c));
            ("vec4", format!("vec4({})", finish(&look, *shift)))
        }
        Expr::Swizzle { pattern, arg } => {
            if *pattern == [0, 1, 2, 3] {
                ("vec4", arg.clone())
            } else {
                let p: String = pattern.iter().map(|&i| XYZW[i as usize & 3]).collect();
                ("vec4", format!("{arg}.{p}"))
            }
        }
        Expr::Mask { mask, a, b } => {
            let c: Vec<String> = (0..4)
                .map(|i| {
                    let from = if mask & (1 << i) != 0 { b } else { a };
                    format!("{from}.{}", XYZW[i])
                })
                .collect();
            ("vec4", format!("vec4({})", c.join(", ")))
        }
        Expr::Op { op, shift, args } => {
            let a = |i: usize| args.get(i).map_or("vec4(0.0)", |s| s.as_str());
            let raw = match op {
                Op::Add => format!("{} + {}", a(0), a(1)),
                Op::Sub => format!("{} - {}", a(0), a(1)),
                Op::Modulate => format!("{} * {}", a(0), a(1)),
                Op::Mad => format!("{} * {} + {}", a(0), a(1), a(2)),
                Op::Lerp => format!("{} * (1.0 - {}) + {} * {}", a(0), a(2), a(1), a(2)),
                Op::Negate => format!("-{}", a(0)),
                Op::Complement | Op::Not => format!("1.0 - {}", a(0)),
                Op::Min | Op::And => format!("ts_min({}, {})", a(0), a(1)),
                Op::Max | Op::Or => format!("ts_max({}, {})", a(0), a(1)),
                Op::Abs => format!("abs({})", a(0)),
                Op::Cmp(c) => format!("vec4({}({}, {}))", cmp_fn(*c), a(0), a(1)),
                Op::Select => format!("ts_select({}, {}, {})", a(0), a(1), a(2)),
                Op::Dot3 | Op::Dot4 => {
                    let (x, y) = (a(0), a(1));
                    let d3 = format!("({x}.x * {y}.x + {x}.y * {y}.y) + {x}.z * {y}.z");
                    let d = if *op == Op::Dot4 {
                        format!("({d3}) + {x}.w * {y}.w")
                    } else {
                        d3
                    };
                    return ("precise vec4", format!("vec4({})", finish(&d, *shift)));
                }
            };
            let ty = if matches!(op, Op::Mad | Op::Lerp) {
                "precise vec4"
            } else {
                "vec4"
            };
            (ty, finish(&raw, *shift))
        }
    }
}
