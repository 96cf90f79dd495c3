//! The WGSL back end: one `@fragment` entry point, `ts_main` (see [`super`] for what each
//! op becomes). WGSL has no `precise`: the products inside `mad`, `lerp`, `dot3` and
//! `dot4` go through `ts_unfused` (a clamp to [-1, 1]; [-2, 2] for `a*(1-t)`), which
//! cannot change them, since no product of values in [-1, 1] (or of one in [0, 2]) leaves
//! those bounds, but which stands between the multiply and the add so that no compiler can
//! fuse them into one rounding.

use std::fmt::Write;

use super::interface::TextureFormat;
use super::{factor, glsl, vec4_literal, Coord, Expr, Lowered, Raw};
use texshade_vm::{Op, Shift};

const XYZW: [char; 4] = ['x', 'y', 'z', 'w'];

pub fn emit(l: &Lowered) -> String {
    let mut s = String::new();
    let i = &l.interface;
    let _ = writeln!(
        s,
        "// texshade: shader `{}`{} as a WGSL fragment shader (entry point `ts_main`).",
        l.shader,
        if l.source_name.is_empty() {
            String::new()
        } else {
            format!(" ({})", l.source_name)
        },
    );
    for line in glsl::SEMANTICS {
        let _ = writeln!(s, "// {line}");
    }
    let _ = writeln!(
        s,
        "// No `precise` in WGSL: the products inside mad, lerp, dot3 and dot4 pass through ts_unfused,"
    );
    let _ = writeln!(
        s,
        "// an exact clamp to bounds they cannot exceed, so that no multiply-add can be fused."
    );
    let _ = writeln!(s, "// Interface (GLSL names; WGSL's are the same):");
    for line in i.describe() {
        let _ = writeln!(s, "//   {line}");
    }
    if !i.uniforms.is_empty() {
        let members: Vec<String> = i
            .uniforms
            .iter()
            .map(|u| format!("  {}: vec4<f32>,", u.name))
            .collect();
        let _ = writeln!(s, "struct TsUniforms {{\n{}\n}}", members.join("\n"));
        let _ = writeln!(s, "@group(0) @binding(0) var<uniform> ts_u: TsUniforms;");
    }
    for t in &i.textures {
        let (tex, smp) = if t.format == TextureFormat::Depth {
            ("texture_depth_2d", "sampler_comparison")
        } else {
            ("texture_2d<f32>", "sampler")
        };
        let _ = writeln!(
            s,
            "@group(0) @binding({}) var {}: {tex};",
            t.wgsl_binding[0], t.sampler
        );
        let _ = writeln!(
            s,
            "@group(0) @binding({}) var {}: {smp};",
            t.wgsl_binding[1], t.wgsl_sampler
        );
    }
    helpers(&mut s, l);
    let mut params: Vec<(u32, String)> = i
        .coord_sets
        .iter()
        .map(|c| {
            (
                c.location,
                format!("@location({}) {}: vec4<f32>", c.location, c.name),
            )
        })
        .collect();
    if let Some(loc) = i.color_location {
        params.push((loc, format!("@location({loc}) color: vec4<f32>")));
    }
    params.sort();
    let params: Vec<String> = params.into_iter().map(|p| p.1).collect();
    let _ = writeln!(
        s,
        "@fragment\nfn ts_main({}) -> @location(0) vec4<f32> {{",
        params.join(", ")
    );
    for stage in &l.stages {
        let _ = writeln!(s, "  // stage `{}`", stage.name);
        for st in &stage.stmts {
            let _ = writeln!(s, "  let {} = {};", st.var, rhs(l, &st.expr));
        }
    }
    let _ = writeln!(s, "  return ts_out({});", l.output);
    s.push_str("}\n");
    s
}

fn helpers(s: &mut String, l: &Lowered) {
    let stmts = || l.stages.iter().flat_map(|s| &s.stmts);
    let any = |f: &dyn Fn(&Expr) -> bool| stmts().any(|st| f(&st.expr));
    if any(&|e| matches!(e, Expr::Input(_) | Expr::Sample { .. })) {
        s.push_str(
            "// An access op's value: NaN -> 0 and +-inf -> +-1 by the bits, then clamped to [-1, 1].\n\
             fn ts_in(x: vec4<f32>) -> vec4<f32> {\n\
             \x20 let bits = bitcast<vec4<u32>>(x);\n\
             \x20 let mag = bits & vec4<u32>(0x7fffffffu);\n\
             \x20 let inf = select(vec4<f32>(1.0), vec4<f32>(-1.0), bits >= vec4<u32>(0x80000000u));\n\
             \x20 let odd = select(inf, vec4<f32>(0.0), mag > vec4<u32>(0x7f800000u));\n\
             \x20 return select(clamp(x, vec4<f32>(-1.0), vec4<f32>(1.0)), odd, mag >= vec4<u32>(0x7f800000u));\n\
             }\n",
        );
    }
    if any(&|e| matches!(e, Expr::Sample { .. } | Expr::Shadow { .. })) {
        s.push_str(
            "// texshade's sampler coordinates: (s/q, t/q) when q is finite and not 0 or 1, else (s, t);\n\
             // a non-finite result reads as 0.\n\
             fn ts_uv(c: vec4<f32>) -> vec2<f32> {\n\
             \x20 let divide = (bitcast<u32>(c.w) & 0x7fffffffu) < 0x7f800000u && c.w != 0.0 && c.w != 1.0;\n\
             \x20 let uv = select(c.xy, c.xy / c.w, divide);\n\
             \x20 return select(vec2<f32>(0.0), uv, (bitcast<vec2<u32>>(uv) & vec2<u32>(0x7fffffffu)) < vec2<u32>(0x7f800000u));\n\
             }\n",
        );
    }
    s.push_str(
        "fn ts_c(x: vec4<f32>) -> vec4<f32> { return clamp(x, vec4<f32>(-1.0), vec4<f32>(1.0)); }\n",
    );
    if any(&|e| {
        matches!(
            e,
            Expr::Op {
                op: Op::Mad | Op::Lerp | Op::Dot3 | Op::Dot4,
                ..
            }
        )
    }) {
        s.push_str(
            "// The identity on products of values in [-1, 1]: keeps a multiply apart from the add after it.\n\
             fn ts_unfused(x: vec4<f32>) -> vec4<f32> { return clamp(x, vec4<f32>(-1.0), vec4<f32>(1.0)); }\n",
        );
    }
    if any(&|e| matches!(e, Expr::Op { op: Op::Dot3, .. })) {
        s.push_str(
            "// dot3 of the products p = a*b: (a.r*b.r + a.g*b.g) + a.b*b.b.\n\
             fn ts_dot3(p: vec4<f32>) -> f32 { return (p.x + p.y) + p.z; }\n",
        );
    }
    if any(&|e| matches!(e, Expr::Op { op: Op::Dot4, .. })) {
        s.push_str(
            "// dot4 of the products p = a*b: ((a.r*b.r + a.g*b.g) + a.b*b.b) + a.a*b.a.\n\
             fn ts_dot4(p: vec4<f32>) -> f32 { return ((p.x + p.y) + p.z) + p.w; }\n",
        );
    }
    if any(&|e| matches!(e, Expr::Op { op: Op::Lerp, .. })) {
        s.push_str(
            "// The same for a*(1-t), with a in [-1, 1] and 1-t in [0, 2].\n\
             fn ts_unfused2(x: vec4<f32>) -> vec4<f32> { return clamp(x, vec4<f32>(-2.0), vec4<f32>(2.0)); }\n",
        );
    }
    s.push_str(
        "// The fragment colour: x where x > 0, else +0 (by the bits: a compiler may turn a\n\
         // select against 0 into max(x, 0), which can keep -0).\n\
         fn ts_out(x: vec4<f32>) -> vec4<f32> {\n\
         \x20 let keep = select(vec4<u32>(0u), vec4<u32>(0xffffffffu), x > vec4<f32>(0.0));\n\
         \x20 return bitcast<vec4<f32>>(bitcast<vec4<u32>>(x) & keep);\n\
         }\n",
    );
}

/// `ts_c(raw * 2^shift)`.
fn finish(raw: &str, shift: Shift) -> String {
    match factor(shift) {
        None => format!("ts_c({raw})"),
        Some(f) => format!("ts_c(({raw}) * {f})"),
    }
}

/// The scalar form of [`finish`], splatted.
fn finish_splat(raw: &str, shift: Shift) -> String {
    match factor(shift) {
        None => format!("vec4<f32>(clamp({raw}, -1.0, 1.0))"),
        Some(f) => format!("vec4<f32>(clamp(({raw}) * {f}, -1.0, 1.0))"),
    }
}

fn rhs(l: &Lowered, e: &Expr) -> String {
    match e {
        Expr::Input(r) => {
            let name = match r {
                Raw::Set(i) => l.interface.coord_sets[*i].name.clone(),
                Raw::Uniform(i) => format!("ts_u.{}", l.interface.uniforms[*i].name),
                Raw::Color => "color".to_string(),
            };
            format!("ts_in({name})")
        }
        Expr::Sample { tex, coord: c } => {
            let t = &l.interface.textures[*tex];
            let look = match c {
                Coord::Var(_) => format!(
                    "textureSampleLevel({}, {}, ts_uv({}), 0.0)",
                    t.sampler,
                    t.wgsl_sampler,
                    l.coord(c)
                ),
                Coord::Set(_) => format!(
                    "textureSample({}, {}, ts_uv({}))",
                    t.sampler,
                    t.wgsl_sampler,
                    l.coord(c)
                ),
            };
            let v = match t.format {
                TextureFormat::Signed => format!("2.0 * {look} - 1.0"),
                TextureFormat::Stencil => format!("vec4<f32>(1.0, 1.0, 1.0, {look}.r)"),
                _ => look,
            };
            format!("ts_in({v})")
        }
        Expr::Const(v) => vec4_literal("vec4<f32>", *v),
        Expr::Depth(c) => {
            let c = l.coord(c);
            format!("{c}.z / {c}.w")
        }
        Expr::DepthCmp { cmp, a, b, shift } => finish_splat(
            &format!("select(0.0, 1.0, {a} {} {b})", glsl::cmp_op(*cmp)),
            *shift,
        ),
        Expr::Shadow {
            tex,
            coord: c,
            reference,
            shift,
        } => {
            let t = &l.interface.textures[*tex];
            let look = format!(
                "textureSampleCompareLevel({}, {}, ts_uv({}), {reference})",
                t.sampler,
                t.wgsl_sampler,
                l.coord(c)
            );
            finish_splat(&look, *shift)
        }
        Expr::Swizzle { pattern, arg } => {
            if *pattern == [0, 1, 2, 3] {
                arg.clone()
            } else {
                let p: String = pattern.iter().map(|&i| XYZW[i as usize & 3]).collect();
                format!("{arg}.{p}")
            }
        }
        Expr::Mask { mask, a, b } => {
            let c: Vec<String> = (0..4)
                .map(|i| {
                    let from = if mask & (1 << i) != 0 { b } else { a };
                    format!("{from}.{}", XYZW[i])
                })
                .collect();
            format!("vec4<f32>({})", c.join(", "))
        }
        Expr::Op { op, shift, args } => {
            let a = |i: usize| args.get(i).map_or("vec4<f32>(0.0)", |s| s.as_str());
            let raw = match op {
                Op::Add => format!("{} + {}", a(0), a(1)),
                Op::Sub => format!("{} - {}", a(0), a(1)),
                Op::Modulate => format!("{} * {}", a(0), a(1)),
                Op::Mad => format!("ts_unfused({} * {}) + {}", a(0), a(1), a(2)),
                Op::Lerp => format!(
                    "ts_unfused2({} * (1.0 - {})) + ts_unfused({} * {})",
                    a(0),
                    a(2),
                    a(1),
                    a(2)
                ),
                Op::Negate => format!("-{}", a(0)),
                Op::Complement | Op::Not => format!("1.0 - {}", a(0)),
                Op::Min | Op::And => format!("select({1}, {0}, {0} < {1})", a(0), a(1)),
                Op::Max | Op::Or => format!("select({1}, {0}, {0} > {1})", a(0), a(1)),
                Op::Abs => format!("abs({})", a(0)),
                Op::Cmp(c) => format!(
                    "select(vec4<f32>(0.0), vec4<f32>(1.0), {} {} {})",
                    a(0),
                    glsl::cmp_op(*c),
                    a(1)
                ),
                Op::Select => format!("select({}, {}, {} > vec4<f32>(0.0))", a(1), a(0), a(2)),
                Op::Dot3 | Op::Dot4 => {
                    let p = format!("ts_unfused({} * {})", a(0), a(1));
                    let d = if *op == Op::Dot4 {
                        format!("ts_dot4({p})")
                    } else {
                        format!("ts_dot3({p})")
                    };
                    return finish_splat(&d, *shift);
                }
            };
            finish(&raw, *shift)
        }
    }
}
