//! The infix language of `expr "..."`: hand-computed values, Figure 2 against its stack
//! form, the shift rules, random expression trees against hand-written stack programs,
//! and one test per diagnostic.

use proptest::prelude::*;
use texshade_compiler::front::builder::{ProgramBuilder, ShaderBuilder};
use texshade_compiler::front::expr::{compile, MAX_NESTING};
use texshade_compiler::front::{self, Diagnostic};
use texshade_vm::interp::run_stages;
use texshade_vm::{
    Entry, FragmentInputs, Instr, Limits, Op, ParamId, Program, Shift, Span, TexId, Value,
};

// ---------------------------------------------------------------------------------------
// Helpers

/// Compile `src` on its own, as if it started at byte `offset` of a file.
fn compile_at(
    src: &str,
    offset: usize,
    shift: i32,
) -> Result<(Vec<Instr>, Vec<Span>, Program), Vec<Diagnostic>> {
    let mut program = Program::new();
    let mut out = Vec::new();
    let mut spans = Vec::new();
    let shift = Shift::new(shift).expect("test shift in range");
    compile(src, offset, shift, &mut program, &mut out, &mut spans)?;
    Ok((out, spans, program))
}

fn instrs(src: &str) -> Vec<Instr> {
    match compile_at(src, 0, 0) {
        Ok((out, _, _)) => out,
        Err(e) => panic!("`{src}` should compile: {e:?}"),
    }
}

/// The single error `src` gives (compiled at offset 100, to check spans are offset).
fn error(src: &str) -> Diagnostic {
    match compile_at(src, 100, 0) {
        Ok((out, _, _)) => panic!("`{src}` should not compile, gave {out:?}"),
        Err(mut e) => {
            assert_eq!(e.len(), 1, "`{src}` should give exactly one error: {e:?}");
            e.remove(0)
        }
    }
}

fn span(start: usize, end: usize) -> Span {
    Span::new(start, end)
}

/// Inputs for tests: every light, coordinate set and the colour as given, and texture
/// samples that depend on the texture's *name* and the coordinates, so that two programs
/// interning names in different orders read the same values.
#[derive(Clone, Debug)]
struct Inputs {
    names: Vec<String>,
    seed: u64,
    coords: Vec<[f32; 4]>,
    lights: Vec<[f32; 4]>,
    color: [f32; 4],
}

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

impl Inputs {
    fn for_program(mut self, program: &Program) -> Inputs {
        self.names = program.textures.clone();
        self
    }
}

impl FragmentInputs for Inputs {
    fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
        let name = self.names.get(tex.0 as usize).map_or("", |s| s.as_str());
        let mut h = self.seed;
        for b in name
            .bytes()
            .chain(coord.iter().flat_map(|c| c.to_bits().to_le_bytes()))
        {
            h = splitmix(h ^ u64::from(b));
        }
        // Values in [-1.5, 1.5]: the engine's clamp has work to do.
        std::array::from_fn(|i| {
            let bits = (splitmix(h.wrapping_add(i as u64)) >> 40) as u32;
            bits as f32 / (1u32 << 24) as f32 * 3.0 - 1.5
        })
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        self.coords.get(set as usize).copied().unwrap_or([0.0; 4])
    }
    fn light(&self, light: u32) -> [f32; 4] {
        self.lights.get(light as usize).copied().unwrap_or([0.0; 4])
    }
    fn color(&self) -> [f32; 4] {
        self.color
    }
    fn param(&self, _: ParamId) -> [f32; 4] {
        [0.0; 4]
    }
}

fn plain_inputs() -> Inputs {
    Inputs {
        names: Vec::new(),
        seed: 0,
        coords: vec![[0.5, 0.25, -0.75, 1.0], [0.125, -0.5, 0.75, 0.25]],
        lights: vec![[0.5, 0.5, 0.25, 1.0], [1.0, 0.0, -0.5, 0.5]],
        color: [0.25, 0.5, 0.75, 1.0],
    }
}

fn limits() -> Limits {
    Limits {
        stack_depth: 64,
        ..Limits::default()
    }
}

/// Build a one-stage program with `f`.
fn program(f: impl FnOnce(&mut ShaderBuilder<'_>)) -> Program {
    let mut b = ProgramBuilder::new();
    {
        let mut s = b.shader("s");
        f(&mut s);
    }
    match b.finish_with(&limits()) {
        Ok((p, _)) => p,
        Err(e) => panic!("program should build: {e:?}"),
    }
}

/// The final stack of the only stage (bottom first), raw (not clamped to [0, 1]).
fn final_stack(program: &Program, inputs: &Inputs) -> Vec<Value> {
    let inputs = inputs.clone().for_program(program);
    let finals = run_stages(program, &inputs).expect("checked program runs");
    finals[0]
        .as_ref()
        .expect("stage ran")
        .iter()
        .map(|e| match e {
            Entry::Color(v) => *v,
            Entry::Depth(_) => panic!("depth left on the stack"),
        })
        .collect()
}

fn eval(src: &str) -> Value {
    let p = program(|s| {
        s.expr(src);
    });
    *final_stack(&p, &plain_inputs()).last().expect("one value")
}

fn bits(stack: &[Value]) -> Vec<[u32; 4]> {
    stack.iter().map(|v| v.to_bits()).collect()
}

// ---------------------------------------------------------------------------------------
// Hand-computed values

#[test]
fn constants_and_arithmetic() {
    assert_eq!(eval("0.5 + 0.25").0, [0.75; 4]);
    assert_eq!(eval("0.5 - 0.25 - 0.125").0, [0.125; 4]); // left-associative
    assert_eq!(eval("0.5 - (0.25 - 0.125)").0, [0.375; 4]);
    assert_eq!(eval("0.5 + 0.25 * 0.5").0, [0.625; 4]); // * binds tighter
    assert_eq!(eval("(0.5 + 0.25) * 0.5").0, [0.375; 4]);
    assert_eq!(eval("-0.5 * 0.5").0, [-0.25; 4]);
    assert_eq!(eval("2e-1").0, [0.2; 4]);
    assert_eq!(eval(".5").0, [0.5; 4]);
}

#[test]
fn every_operation_clamps() {
    assert_eq!(eval("0.75 + 0.75").0, [1.0; 4]);
    assert_eq!(eval("-0.75 - 0.75").0, [-1.0; 4]);
    // A literal outside [-1, 1] is clamped like any constant.
    assert_eq!(eval("2").0, [1.0; 4]);
    assert_eq!(eval("-3 * 0.5").0, [-0.5; 4]);
    // The largest finite literals too (`1e39` is infinite in f32, refused as by
    // `constant1`: see front's unit tests).
    assert_eq!(eval("1e38").0, [1.0; 4]);
}

#[test]
fn leaves_read_their_inputs() {
    let i = plain_inputs();
    assert_eq!(eval("t0").0, i.coords[0]);
    assert_eq!(eval("t1").0, i.coords[1]);
    assert_eq!(eval("E0").0, i.lights[0]);
    assert_eq!(eval("E1").0, i.lights[1]);
    assert_eq!(eval("color").0, i.color);
    // A texture lookup is `texture NAME K`.
    assert_eq!(
        instrs("a(0) * b(3)"),
        vec![
            Instr::Texture {
                tex: TexId(0),
                set: 0
            },
            Instr::Texture {
                tex: TexId(1),
                set: 3
            },
            Instr::Op(Op::Modulate),
        ]
    );
}

#[test]
fn swizzles_and_broadcasts() {
    // t0 = (0.5, 0.25, -0.75, 1)
    assert_eq!(eval("t0.abgr").0, [1.0, -0.75, 0.25, 0.5]);
    assert_eq!(eval("t0.wzyx").0, [1.0, -0.75, 0.25, 0.5]);
    assert_eq!(eval("t0.b").0, [-0.75; 4]);
    assert_eq!(eval("t0.y").0, [0.25; 4]);
    assert_eq!(eval("(t0 + t1).r").0, [0.625; 4]);
    assert_eq!(
        instrs("t0.a"),
        vec![Instr::TexCoord(0), Instr::Swizzle([3; 4])]
    );
}

#[test]
fn functions() {
    // t0 = (0.5, 0.25, -0.75, 1), t1 = (0.125, -0.5, 0.75, 0.25)
    let dot3 = (0.5f32 * 0.125 + 0.25 * -0.5) + -0.75 * 0.75;
    assert_eq!(eval("dot3(t0, t1)").0, [dot3; 4]);
    assert_eq!(eval("dot4(t0, t1)").0, [dot3 + 0.25; 4]);
    assert_eq!(eval("min(t0, t1)").0, [0.125, -0.5, -0.75, 0.25]);
    assert_eq!(eval("max(t0, t1)").0, [0.5, 0.25, 0.75, 1.0]);
    assert_eq!(eval("abs(t0)").0, [0.5, 0.25, 0.75, 1.0]);
    assert_eq!(eval("lerp(0, 1, t0)").0, [0.5, 0.25, -0.75, 1.0]);
    assert_eq!(eval("select(1, -1, t0)").0, [1.0, 1.0, -1.0, 1.0]);
    assert_eq!(eval("-t0").0, [-0.5, -0.25, 0.75, -1.0]);
    assert_eq!(
        instrs("-t0"),
        vec![Instr::TexCoord(0), Instr::Op(Op::Negate)]
    );
}

#[test]
fn minus_a_literal_is_the_negative_constant() {
    assert_eq!(instrs("-0.5"), vec![Instr::constant1(-0.5)]);
    assert_eq!(instrs("-(0.5)"), vec![Instr::constant1(-0.5)]);
    assert_eq!(instrs("- -0.5"), vec![Instr::constant1(0.5)]);
    assert_eq!(
        instrs("t0 - 0.5"),
        vec![
            Instr::TexCoord(0),
            Instr::constant1(0.5),
            Instr::Op(Op::Sub)
        ]
    );
}

#[test]
fn shifts_scale_the_operation_they_wrap() {
    assert_eq!(eval("(0.25 + 0.125) << 1").0, [0.75; 4]);
    // << binds looser than +.
    assert_eq!(eval("0.25 + 0.125 << 1").0, [0.75; 4]);
    assert_eq!(eval("(0.5 + 0.5) >> 2").0, [0.25; 4]);
    assert_eq!(eval("0.5 * 0.5 << 1 << 1").0, [1.0; 4]);
    // Only the wrapped operation is shifted: the inner add is not.
    assert_eq!(eval("(0.75 + 0.75) * 0.5 << 1").0, [1.0; 4]);
    assert_eq!(eval("((0.75 + 0.75) * 0.25) << 1").0, [0.5; 4]);
    // Through a swizzle, to the operation under it.
    assert_eq!(eval("(t0 + t1).r << 1").0, [1.0; 4]);
    assert_eq!(eval("(t0 * t1).r << 2").0, [0.25; 4]);
    // Nested shifts add up; the clamp comes once, after the total scale.
    assert_eq!(
        instrs("((t0 + t1) << 1) << 2"),
        vec![
            Instr::TexCoord(0),
            Instr::TexCoord(1),
            Instr::Shift(Shift::new(3).unwrap()),
            Instr::Op(Op::Add),
            Instr::Shift(Shift::ZERO),
        ]
    );
    assert_eq!(
        instrs("((t0 + t1) << 4) >> 4"),
        vec![Instr::TexCoord(0), Instr::TexCoord(1), Instr::Op(Op::Add)]
    );
    assert_eq!(
        eval("dot3(t0, t0) >> 1").0,
        [(0.25f32 + 0.0625 + 0.5625) / 2.0; 4]
    );
}

#[test]
fn a_long_chain_does_not_recurse() {
    let src = vec!["t0"; 5000].join(" + ");
    let out = instrs(&src);
    assert_eq!(out.len(), 5000 + 4999);
}

#[test]
fn spans_cover_the_subexpression_each_instruction_computes() {
    let src = "t0 + (t1 * 0.5) << 1";
    let (out, spans, _) = compile_at(src, 10, 0).unwrap();
    let whole = span(10, 10 + src.len());
    assert_eq!(
        out,
        vec![
            Instr::TexCoord(0),
            Instr::TexCoord(1),
            Instr::constant1(0.5),
            Instr::Op(Op::Modulate),
            Instr::Shift(Shift::new(1).unwrap()),
            Instr::Op(Op::Add),
            Instr::Shift(Shift::ZERO),
        ]
    );
    assert_eq!(
        spans,
        vec![
            span(10, 12),
            span(16, 18),
            span(21, 24),
            span(15, 25), // the parenthesised product
            whole,        // the shift needed by the add
            whole,        // the add computes the shifted sum
            whole,        // restoring the surrounding state
        ]
    );
}

// ---------------------------------------------------------------------------------------
// The shift rules inside a stage

#[test]
fn expr_runs_unwrapped_ops_at_shift_0_and_restores_the_state() {
    let p = program(|s| {
        s.shift(3)
            .expr("t0 * 0.25 + t1")
            .constant1(0.0625)
            .constant1(0.0)
            .add();
    });
    let instrs = &p.stages[0].instrs;
    let s3 = Instr::Shift(Shift::new(3).unwrap());
    assert_eq!(
        instrs,
        &vec![
            s3,
            Instr::TexCoord(0),
            Instr::constant1(0.25),
            Instr::Shift(Shift::ZERO),
            Instr::Op(Op::Modulate),
            Instr::TexCoord(1),
            Instr::Op(Op::Add),
            s3,
            Instr::constant1(0.0625),
            Instr::constant1(0.0),
            Instr::Op(Op::Add),
        ]
    );
    let stack = final_stack(&p, &plain_inputs());
    // t0 * 0.25 + t1 at shift 0; 0.0625 + 0 at shift 3.
    let t0 = plain_inputs().coords[0];
    let t1 = plain_inputs().coords[1];
    let expected: [f32; 4] = std::array::from_fn(|i| t0[i] * 0.25 + t1[i]);
    assert_eq!(stack[0].0, expected);
    assert_eq!(stack[1].0, [0.5; 4]);
}

#[test]
fn no_shift_is_emitted_when_the_state_already_fits() {
    let s1 = Instr::Shift(Shift::new(1).unwrap());
    let (out, _, _) = compile_at("(t0 + t1) << 1", 0, 1).unwrap();
    assert_eq!(
        out,
        vec![Instr::TexCoord(0), Instr::TexCoord(1), Instr::Op(Op::Add)]
    );
    // Leaves alone never need a shift, whatever the state.
    let (out, _, _) = compile_at("t0.a", 0, -4).unwrap();
    assert_eq!(out, vec![Instr::TexCoord(0), Instr::Swizzle([3; 4])]);
    // A surrounding state of 1 around an unwrapped op: out to 0 and back.
    let (out, _, _) = compile_at("t0 + t1", 0, 1).unwrap();
    assert_eq!(
        out,
        vec![
            Instr::TexCoord(0),
            Instr::TexCoord(1),
            Instr::Shift(Shift::ZERO),
            Instr::Op(Op::Add),
            s1,
        ]
    );
}

// ---------------------------------------------------------------------------------------
// Figure 2

const FIG2_INFIX: &str = "(E0 * (a(0)*b(1) + ((c(0) - 0.5) << 1) * ((d(1) - 0.5) << 1))) << 3";

/// The stack form of SPEC section 2.
fn fig2_stack(s: &mut ShaderBuilder<'_>) {
    s.texture("a", 0).texture("b", 1).modulate();
    s.texture("c", 0).constant1(-0.5).shift(1).add().shift(0);
    s.texture("d", 1).constant1(-0.5).shift(1).add().shift(0);
    s.modulate().add();
    s.lighting(0).shift(3).modulate();
}

#[test]
fn figure_2_infix_emits_the_expected_program() {
    let tex = |t, set| Instr::Texture { tex: TexId(t), set };
    let sh = |n| Instr::Shift(Shift::new(n).unwrap());
    assert_eq!(
        instrs(FIG2_INFIX),
        vec![
            Instr::Lighting(0),
            tex(0, 0),
            tex(1, 1),
            Instr::Op(Op::Modulate),
            tex(2, 0),
            Instr::constant1(0.5),
            sh(1),
            Instr::Op(Op::Sub),
            tex(3, 1),
            Instr::constant1(0.5),
            Instr::Op(Op::Sub),
            sh(0),
            Instr::Op(Op::Modulate),
            Instr::Op(Op::Add),
            sh(3),
            Instr::Op(Op::Modulate),
            sh(0),
        ]
    );
}

/// A canonical term for the value a stage computes: operands of commutative ops sorted,
/// `sub x c` written as `add x (-c)` for a constant c (exact in IEEE arithmetic).
fn canonical(program: &Program) -> String {
    let mut stack: Vec<String> = Vec::new();
    let mut shift = Shift::ZERO;
    for instr in &program.stages[0].instrs {
        let term = match *instr {
            Instr::Shift(s) => {
                shift = s;
                continue;
            }
            Instr::Texture { tex, set } => {
                format!("tex({},{set})", program.textures[tex.0 as usize])
            }
            Instr::Lighting(l) => format!("E{l}"),
            Instr::TexCoord(k) => format!("t{k}"),
            Instr::Constant { value, .. } => format!("{:?}", value),
            Instr::Op(op) => {
                let n = op.arity();
                let mut args = stack.split_off(stack.len() - n);
                let mut name = op.name();
                if op == Op::Sub {
                    if let Some(c) = args[1].strip_prefix('[') {
                        let neg: Vec<String> = c
                            .trim_end_matches(']')
                            .split(", ")
                            .map(|x| format!("{:?}", -x.parse::<f32>().unwrap()))
                            .collect();
                        args[1] = format!("[{}]", neg.join(", "));
                        name = "add";
                    }
                }
                if matches!(name, "add" | "modulate") {
                    args.sort();
                }
                format!("{name}@{shift}({})", args.join(","))
            }
            other => panic!("unexpected {other:?} in figure 2"),
        };
        stack.push(term);
    }
    assert_eq!(stack.len(), 1);
    stack.remove(0)
}

#[test]
fn figure_2_infix_is_the_stack_form_up_to_exact_rewrites() {
    let stack = program(fig2_stack);
    let infix = program(|s| {
        s.expr(FIG2_INFIX);
    });
    assert_eq!(canonical(&infix), canonical(&stack));
}

/// One f32 for a test input: mostly in [-2, 2], sometimes an edge.
fn component() -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => -2.0f32..2.0,
        1 => prop::sample::select(vec![
            0.0f32,
            -0.0,
            1.0,
            -1.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e-30,
        ]),
    ]
}

fn vec4() -> impl Strategy<Value = [f32; 4]> {
    prop::array::uniform4(component())
}

fn inputs() -> impl Strategy<Value = Inputs> {
    (
        any::<u64>(),
        prop::collection::vec(vec4(), 3),
        prop::collection::vec(vec4(), 3),
        vec4(),
    )
        .prop_map(|(seed, coords, lights, color)| Inputs {
            names: Vec::new(),
            seed,
            coords,
            lights,
            color,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn figure_2_infix_matches_the_stack_form_bit_for_bit(i in inputs()) {
        let stack = program(fig2_stack);
        let infix = program(|s| { s.expr(FIG2_INFIX); });
        prop_assert_eq!(bits(&final_stack(&infix, &i)), bits(&final_stack(&stack, &i)));
    }
}

/// The `expr "..."` string of a concise-form file.
fn quoted_expr(src: &str) -> &str {
    let start = src.find("expr \"").expect("an expr line") + "expr \"".len();
    let len = src[start..].find('"').expect("closing quote");
    &src[start..start + len]
}

#[test]
fn figure_2_shader_file() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/shaders/fig2-expr.tsh"
    );
    let src = std::fs::read_to_string(path).expect("tests/shaders/fig2-expr.tsh");
    let expr = quoted_expr(&src);
    assert_eq!(expr, FIG2_INFIX);

    let stack = program(fig2_stack);
    let mut samples = Vec::new();
    for seed in 0..64u64 {
        let v = |k: u64| {
            std::array::from_fn(|c| {
                (splitmix(seed * 16 + k * 4 + c as u64) >> 40) as f32 / (1u32 << 24) as f32 * 2.0
                    - 0.5
            })
        };
        samples.push(Inputs {
            names: Vec::new(),
            seed,
            coords: vec![v(0), v(1)],
            lights: vec![v(2)],
            color: v(3),
        });
    }
    // The concise parser belongs to another front end; only use it once it parses the
    // file, so that this test does not depend on it.
    match front::parse(&src, &Limits::default()) {
        Ok((parsed, _)) => {
            for i in &samples {
                assert_eq!(
                    bits(&final_stack(&parsed, i)),
                    bits(&final_stack(&stack, i))
                );
            }
        }
        Err(e) => eprintln!("note: the concise parser does not read the file yet: {e:?}"),
    }
}

// ---------------------------------------------------------------------------------------
// Random expression trees against hand-written stack programs

const TEXTURES: [&str; 3] = ["a", "b", "c"];

#[derive(Clone, Debug)]
enum Tree {
    Texture(usize, u32),
    Light(u32),
    Coord(u32),
    Color,
    Const(f32),
    Add(Box<Tree>, Box<Tree>),
    Sub(Box<Tree>, Box<Tree>),
    Mul(Box<Tree>, Box<Tree>),
    Neg(Box<Tree>),
    Call(Op, Vec<Tree>),
    Swizzle(Box<Tree>, String),
    Shifted(Box<Tree>, i32),
}

/// Precedence levels of the rendered text, loosest first.
const SHIFT: u8 = 1;
const SUM: u8 = 2;
const PRODUCT: u8 = 3;
const UNARY: u8 = 4;
const POSTFIX: u8 = 5;
const ATOM: u8 = 6;

impl Tree {
    /// The constant the compiler folds this to (minus a literal is a literal).
    fn as_const(&self) -> Option<f32> {
        match self {
            Tree::Const(c) => Some(*c),
            Tree::Neg(x) => x.as_const().map(|c| -c),
            _ => None,
        }
    }

    /// The total shift so far of the operation this ends with; `None` for a leaf.
    fn wrapped_shift(&self) -> Option<i32> {
        match self {
            Tree::Shifted(x, k) => x.wrapped_shift().map(|t| t + k),
            Tree::Swizzle(x, _) => x.wrapped_shift(),
            Tree::Neg(x) if x.as_const().is_some() => None,
            Tree::Add(..) | Tree::Sub(..) | Tree::Mul(..) | Tree::Neg(_) | Tree::Call(..) => {
                Some(0)
            }
            _ => None,
        }
    }

    fn precedence(&self) -> u8 {
        match self {
            Tree::Const(c) if c.is_sign_negative() => UNARY,
            Tree::Add(..) | Tree::Sub(..) => SUM,
            Tree::Mul(..) => PRODUCT,
            Tree::Neg(_) => UNARY,
            Tree::Swizzle(..) => POSTFIX,
            Tree::Shifted(..) => SHIFT,
            _ => ATOM,
        }
    }

    /// Infix text with only the parentheses precedence needs.
    fn infix(&self, min: u8) -> String {
        let text = match self {
            Tree::Texture(t, k) => format!("{}({k})", TEXTURES[*t]),
            Tree::Light(l) => format!("E{l}"),
            Tree::Coord(k) => format!("t{k}"),
            Tree::Color => "color".into(),
            Tree::Const(c) => format!("{c:?}"),
            Tree::Add(a, b) => format!("{} + {}", a.infix(SUM), b.infix(PRODUCT)),
            Tree::Sub(a, b) => format!("{} - {}", a.infix(SUM), b.infix(PRODUCT)),
            Tree::Mul(a, b) => format!("{}*{}", a.infix(PRODUCT), b.infix(UNARY)),
            Tree::Neg(x) => format!("- {}", x.infix(UNARY)),
            Tree::Call(op, args) => {
                let args: Vec<String> = args.iter().map(|a| a.infix(SHIFT)).collect();
                format!("{}({})", op.name(), args.join(", "))
            }
            Tree::Swizzle(x, p) => format!("{}.{p}", x.infix(POSTFIX)),
            Tree::Shifted(x, k) if *k >= 0 => format!("{} << {k}", x.infix(SHIFT)),
            Tree::Shifted(x, k) => format!("{} >> {}", x.infix(SHIFT), -k),
        };
        if self.precedence() < min {
            format!("({text})")
        } else {
            text
        }
    }

    /// The equivalent stack program, written by hand: every operation preceded by its
    /// own `shift`, `pending` being the shifts wrapped around this subtree.
    fn stack(&self, s: &mut ShaderBuilder<'_>, pending: i32) {
        if let Some(c) = self.as_const() {
            s.constant1(c);
            return;
        }
        let op = |s: &mut ShaderBuilder<'_>, op: Op| {
            s.shift(pending).push(Instr::Op(op));
        };
        match self {
            Tree::Texture(t, k) => {
                s.texture(TEXTURES[*t], *k);
            }
            Tree::Light(l) => {
                s.lighting(*l);
            }
            Tree::Coord(k) => {
                s.texcoord(*k);
            }
            Tree::Color => {
                s.color();
            }
            Tree::Const(_) => unreachable!("folded above"),
            Tree::Add(a, b) | Tree::Sub(a, b) | Tree::Mul(a, b) => {
                a.stack(s, 0);
                b.stack(s, 0);
                op(
                    s,
                    match self {
                        Tree::Add(..) => Op::Add,
                        Tree::Sub(..) => Op::Sub,
                        _ => Op::Modulate,
                    },
                );
            }
            Tree::Neg(x) => {
                x.stack(s, 0);
                op(s, Op::Negate);
            }
            Tree::Call(f, args) => {
                for a in args {
                    a.stack(s, 0);
                }
                op(s, *f);
            }
            Tree::Swizzle(x, p) => {
                x.stack(s, pending);
                let p = if p.len() == 1 { p.repeat(4) } else { p.clone() };
                s.swizzle(&p);
            }
            Tree::Shifted(x, k) => x.stack(s, pending + k),
        }
    }
}

fn leaf() -> impl Strategy<Value = Tree> {
    prop_oneof![
        3 => (0..3usize, 0..3u32).prop_map(|(t, k)| Tree::Texture(t, k)),
        1 => (0..3u32).prop_map(Tree::Light),
        1 => (0..2u32).prop_map(Tree::Coord),
        1 => Just(Tree::Color),
        2 => (-2.0f32..2.0).prop_map(Tree::Const),
    ]
}

fn swizzle_letters() -> impl Strategy<Value = String> {
    let sets = ["rgba", "xyzw"];
    (
        0..2usize,
        prop::collection::vec(0..4usize, 4),
        any::<bool>(),
    )
        .prop_map(move |(set, picks, single)| {
            let letters: Vec<char> = sets[set].chars().collect();
            let n = if single { 1 } else { 4 };
            picks[..n].iter().map(|&i| letters[i]).collect()
        })
}

fn tree() -> impl Strategy<Value = Tree> {
    let functions = vec![
        Op::Dot3,
        Op::Dot4,
        Op::Lerp,
        Op::Min,
        Op::Max,
        Op::Abs,
        Op::Select,
    ];
    leaf().prop_recursive(5, 48, 3, move |inner| {
        let b = |x: Tree| Box::new(x);
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Tree::Add(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Tree::Sub(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Tree::Mul(b(x), b(y))),
            inner.clone().prop_map(move |x| Tree::Neg(b(x))),
            (
                prop::sample::select(functions.clone()),
                prop::collection::vec(inner.clone(), 3)
            )
                .prop_map(|(f, mut args)| {
                    args.truncate(f.arity());
                    Tree::Call(f, args)
                }),
            (inner.clone(), swizzle_letters()).prop_map(move |(x, p)| Tree::Swizzle(b(x), p)),
            (inner.clone(), -3i32..=3).prop_map(move |(x, k)| match x.wrapped_shift() {
                Some(t) if (t + k).abs() <= 8 => Tree::Shifted(b(x), k),
                _ => x,
            }),
        ]
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_trees_match_hand_written_stack_programs(
        t in tree(),
        surrounding in -8i32..=8,
        i in inputs(),
    ) {
        let text = t.infix(SHIFT);
        // After the expression, an op that must run under the surrounding state again.
        let infix = program(|s| {
            s.shift(surrounding).expr(&text).constant1(0.1).constant1(0.05).add();
        });
        let stack = program(|s| {
            s.shift(surrounding);
            t.stack(s, 0);
            s.shift(surrounding).constant1(0.1).constant1(0.05).add();
        });
        prop_assert_eq!(
            bits(&final_stack(&infix, &i)),
            bits(&final_stack(&stack, &i)),
            "infix `{}`", text
        );
    }

    #[test]
    fn arbitrary_text_never_panics(src in "\\PC{0,40}") {
        check_no_panic(&src);
    }

    #[test]
    fn token_soup_never_panics(
        parts in prop::collection::vec(prop::sample::select(vec![
            "t0", "E1", "a", "(", ")", "0", "1.5", "-", "+", "*", "<<", ">>", ".", "rgba", "x",
            ",", "dot3", "lerp", "abs", "9", "color", " ",
        ]), 0..24)
    ) {
        check_no_panic(&parts.concat());
    }
}

fn check_no_panic(src: &str) {
    match compile_at(src, 7, 2) {
        Ok((out, spans, _)) => {
            assert_eq!(out.len(), spans.len());
            for s in spans {
                assert!(s.start >= 7 && s.end as usize <= 7 + src.len() && s.start <= s.end);
            }
        }
        Err(errors) => {
            assert!(!errors.is_empty());
            for e in errors {
                assert!(e.span.start >= 7 && e.span.end as usize <= 7 + src.len());
                assert!(!e.message.is_empty());
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Diagnostics: one error each, with its message and span (offset 100)

#[test]
fn error_unexpected_character() {
    let e = error("t0 $ t1");
    assert_eq!(e.message, "unexpected character `$`");
    assert_eq!(e.span, span(103, 104));
}

#[test]
fn error_single_angle_bracket() {
    let e = error("t0 < 1");
    assert_eq!(e.message, "unexpected character `<`");
    assert_eq!(e.label, "did you mean `<<`?");
}

#[test]
fn error_malformed_number() {
    let e = error("2x + t0");
    assert_eq!(e.message, "malformed number `2x`");
    assert_eq!(e.span, span(100, 102));
}

#[test]
fn error_unexpected_end() {
    let e = error("t0 + ");
    assert_eq!(
        e.message,
        "unexpected end of expression: expected an operand"
    );
    assert_eq!(e.span, span(104, 104));
}

#[test]
fn error_unclosed_parenthesis() {
    let e = error("(t0 + t1");
    assert_eq!(
        e.message,
        "unbalanced parenthesis: this `(` is never closed"
    );
    assert_eq!(e.span, span(100, 101));
}

#[test]
fn error_unopened_parenthesis() {
    let e = error("t0 + t1)");
    assert_eq!(
        e.message,
        "unbalanced parenthesis: `)` without a matching `(`"
    );
    assert_eq!(e.span, span(107, 108));
}

#[test]
fn error_empty_parentheses() {
    let e = error("t0 + ()");
    assert_eq!(e.message, "unexpected `)`: expected an operand");
    assert_eq!(e.span, span(106, 107));
}

#[test]
fn error_unknown_function() {
    let e = error("foo(t0, t1)");
    assert_eq!(e.message, "unknown function `foo`");
    assert_eq!(e.span, span(100, 103));
    assert!(e.label.contains("`foo(0)`"), "{}", e.label);
}

#[test]
fn error_texture_index_not_an_integer() {
    let e = error("a(0.5)");
    assert_eq!(
        e.message,
        "coordinate-set index `0.5` of texture `a` is not an integer"
    );
    assert_eq!(e.span, span(102, 105));
}

#[test]
fn error_unknown_name() {
    let e = error("t0 * foo");
    assert_eq!(e.message, "unknown name `foo`");
    assert_eq!(e.span, span(105, 108));
}

#[test]
fn error_function_without_arguments() {
    let e = error("dot3 + t0");
    assert_eq!(
        e.message,
        "function `dot3` needs its arguments in parentheses"
    );
    assert_eq!(e.span, span(100, 104));
}

#[test]
fn error_wrong_number_of_arguments() {
    let e = error("t0 + lerp(t0, t1)");
    assert_eq!(e.message, "`lerp` takes 3 arguments (a, b, t), found 2");
    assert_eq!(e.span, span(105, 117));
    let e = error("abs()");
    assert_eq!(e.message, "`abs` takes 1 argument (a), found 0");
}

#[test]
fn error_bad_swizzle() {
    let e = error("t0.rgb");
    assert!(e.message.starts_with("bad swizzle `.rgb`"), "{}", e.message);
    assert_eq!(e.span, span(102, 106));
    let e = error("t0.rgzw");
    assert!(
        e.message.starts_with("bad swizzle `.rgzw`"),
        "{}",
        e.message
    );
}

#[test]
fn error_shift_amount_not_an_integer() {
    let e = error("(t0 + t1) << 1.5");
    assert_eq!(e.message, "shift amount `1.5` is not an integer");
    assert_eq!(e.span, span(113, 116));
}

#[test]
fn error_shift_amount_out_of_range() {
    let e = error("(t0 + t1) >> 9");
    assert_eq!(e.message, "shift amount 9 is out of range (at most 8)");
    assert_eq!(e.span, span(113, 114));
    let e = error("(t0 + t1) << 99999999999999");
    assert!(e.message.contains("out of range"), "{}", e.message);
}

#[test]
fn error_total_shift_out_of_range() {
    let e = error("((t0 + t1) << 8) << 1");
    assert_eq!(
        e.message,
        "total shift 9 of this operation is outside -8..=8"
    );
    assert_eq!(e.span, span(100, 121));
}

#[test]
fn error_shift_amount_missing() {
    let e = error("(t0 + t1) << t0");
    assert_eq!(
        e.message,
        "unexpected `t0`: expected an integer shift amount"
    );
    assert_eq!(e.span, span(113, 115));
}

#[test]
fn error_shift_amount_followed_by_an_operator() {
    let e = error("t0 + t1 << 1 + t0");
    assert_eq!(
        e.message,
        "`+` after a shift amount: the amount must be a lone integer"
    );
    assert_eq!(e.span, span(113, 114));
}

#[test]
fn error_shift_of_a_leaf() {
    let e = error("t0 << 1");
    assert_eq!(
        e.message,
        "shift of a leaf: `t0` is a texture coordinate, not an operation, so `<<` has nothing to scale"
    );
    assert_eq!(e.span, span(100, 107));
    let e = error("-0.5 >> 1");
    assert!(e
        .message
        .starts_with("shift of a leaf: `-0.5` is a constant"));
    let e = error("a(0).a << 1");
    assert!(e
        .message
        .starts_with("shift of a leaf: `a(0)` is a texture lookup"));
}

#[test]
fn error_trailing_input() {
    let e = error("t0 t1");
    assert_eq!(e.message, "unexpected `t1` after the end of the expression");
    assert_eq!(e.span, span(103, 105));
}

#[test]
fn error_empty_expression() {
    let e = error("");
    assert_eq!(e.message, "empty expression");
    assert_eq!(e.span, span(100, 100));
    let e = error("   ");
    assert_eq!(e.message, "empty expression");
    assert_eq!(e.span, span(100, 103));
}

#[test]
fn error_index_too_large() {
    let e = error("E4294967296");
    assert_eq!(
        e.message,
        "light index 4294967296 is too large (at most 4294967295)"
    );
    assert_eq!(e.span, span(100, 111));
    let e = error("t4294967296");
    assert!(e
        .message
        .starts_with("coordinate set index 4294967296 is too large"));
    let e = error("a(4294967296)");
    assert!(e
        .message
        .starts_with("coordinate set index 4294967296 is too large"));
    assert_eq!(e.span, span(102, 112));
    // The largest index is fine here; the static checks judge it against the machine.
    assert_eq!(instrs("E4294967295"), vec![Instr::Lighting(u32::MAX)]);
}

#[test]
fn error_nesting_too_deep() {
    let deep = format!("{}t0{}", "(".repeat(300), ")".repeat(300));
    let e = error(&deep);
    assert_eq!(
        e.message,
        format!("expression nested too deeply (more than {MAX_NESTING} levels)")
    );
    assert_eq!(e.span, span(100 + MAX_NESTING, 101 + MAX_NESTING));
    let minus = format!("{}t0", "-".repeat(10_000));
    assert!(error(&minus)
        .message
        .starts_with("expression nested too deeply"));
    let calls = format!("{}t0{}", "abs(".repeat(1000), ")".repeat(1000));
    assert!(error(&calls)
        .message
        .starts_with("expression nested too deeply"));
    // Just inside the limit is fine.
    let ok = format!("{}t0{}", "(".repeat(MAX_NESTING), ")".repeat(MAX_NESTING));
    assert_eq!(instrs(&ok), vec![Instr::TexCoord(0)]);
}

#[test]
fn several_errors_are_collected() {
    let errors = compile_at("t0.rgb + E99999999999 * foo", 0, 0).unwrap_err();
    let messages: Vec<&str> = errors.iter().map(|e| e.message.as_str()).collect();
    assert_eq!(messages.len(), 3, "{messages:?}");
    assert!(messages[0].starts_with("bad swizzle"));
    assert!(messages[1].starts_with("light index"));
    assert!(messages[2].starts_with("unknown name"));
    let errors = compile_at("t0 $ t1 @", 0, 0).unwrap_err();
    assert_eq!(errors.len(), 2);
}

#[test]
fn errors_leave_the_program_unchanged() {
    let mut program = Program::new();
    let mut out = Vec::new();
    let mut spans = Vec::new();
    let r = compile(
        "a(0) + b(1) +",
        0,
        Shift::ZERO,
        &mut program,
        &mut out,
        &mut spans,
    );
    assert!(r.is_err());
    assert!(program.textures.is_empty() && out.is_empty() && spans.is_empty());
}

#[test]
fn builder_reports_expr_errors() {
    let mut b = ProgramBuilder::new();
    b.shader("s").expr("t0 <<");
    let errors = b.finish().unwrap_err();
    assert!(errors[0]
        .message
        .contains("expected a shift amount after `<<`"));
}
