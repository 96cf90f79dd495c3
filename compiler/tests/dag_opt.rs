//! DAG construction, optimisation and scalarisation, checked against the naive
//! interpreter bit for bit, plus golden DAG text (re-bless with `BLESS=1`).

use std::path::PathBuf;

use proptest::prelude::*;
use texshade_compiler::dag::{self, CoordSource};
use texshade_compiler::front::builder::{ProgramBuilder, ShaderBuilder};
use texshade_compiler::opt;
use texshade_compiler::scalar::ScalarProgram;
use texshade_compiler::scalarise::{lower, scalarise};
use texshade_vm::{clamp, run, FragmentInputs, Input, Op, ParamId, Program, TexId, Value};

// ---------------------------------------------------------------- inputs and evaluation

/// Inputs with procedural textures, so that a dependent lookup really depends on its
/// coordinates.
#[derive(Clone, Debug)]
struct TestInputs {
    textures: Vec<[f32; 4]>,
    coord_sets: Vec<[f32; 4]>,
    lights: Vec<[f32; 4]>,
    color: [f32; 4],
    params: Vec<[f32; 4]>,
}

fn pick(v: &[[f32; 4]], i: usize) -> [f32; 4] {
    if v.is_empty() {
        [0.0; 4]
    } else {
        v[i % v.len()]
    }
}

impl FragmentInputs for TestInputs {
    fn sample(&self, tex: TexId, c: [f32; 4]) -> [f32; 4] {
        let b = pick(&self.textures, tex.0 as usize);
        // At all-zero coordinates the sample is the base itself, so that rule tests can
        // feed exact values such as -0.
        if c.iter().all(|x| x.to_bits() == 0) {
            return b;
        }
        [b[0] + c[0], b[1] * c[1], b[2] - c[2], b[3] + c[3] * 0.5]
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        pick(&self.coord_sets, set as usize)
    }
    fn light(&self, light: u32) -> [f32; 4] {
        pick(&self.lights, light as usize)
    }
    fn color(&self) -> [f32; 4] {
        self.color
    }
    fn param(&self, param: ParamId) -> [f32; 4] {
        pick(&self.params, param.0 as usize)
    }
}

/// Evaluate a scalar program the way the machine would: stages in order, each input
/// delivered as the interpreter's access op sees it (colours clamped, depths raw), and
/// `texgen` coordinates taken from the earlier stage's results.
fn eval_scalar(sp: &ScalarProgram, inputs: &TestInputs) -> [f32; 4] {
    // The output bus's rule, the one the interpreter applies.
    eval_scalar_raw(sp, inputs).map(texshade_vm::value::fragment_component)
}

/// The output stage's result before the output bus's [0, 1] clamp.
fn eval_scalar_raw(sp: &ScalarProgram, inputs: &TestInputs) -> [f32; 4] {
    let mut results: Vec<(Option<texshade_vm::StageId>, Vec<[f32; 4]>)> = Vec::new();
    for stage in &sp.stages {
        let coords = |src: Option<CoordSource>| match src {
            Some(CoordSource::Interpolated(set)) => inputs.coord_set(set),
            Some(CoordSource::Stage { stage: s, index }) => results
                .iter()
                .find(|(id, _)| *id == Some(s))
                .and_then(|(_, r)| r.get(index as usize).copied())
                .expect("texgen source stage ran before"),
            None => [0.0; 4],
        };
        let vals: Vec<[f32; 4]> = stage
            .inputs
            .iter()
            .map(|si| {
                let c = coords(si.coords);
                match si.input {
                    Input::Texture { tex, .. } if si.is_depth => {
                        [inputs.sample_depth(tex, c), 0.0, 0.0, 0.0]
                    }
                    Input::Texture { tex, .. } => inputs.sample(tex, c).map(clamp),
                    Input::TexCoord(_) => c.map(clamp),
                    Input::Depth(_) => [c[2] / c[3], 0.0, 0.0, 0.0],
                    Input::Lighting(l) => inputs.light(l).map(clamp),
                    Input::Color => inputs.color().map(clamp),
                }
            })
            .collect();
        let r = stage.eval(&vals, &|p| inputs.param(p));
        results.push((stage.id, r));
    }
    results[sp.output].1[0]
}

fn check_equal(program: &Program, inputs: &TestInputs) -> Result<(), TestCaseError> {
    let want = run(program, inputs).expect("checked programs run");
    let (sp, _) = lower(program).expect("checked programs lower");
    let got = Value(eval_scalar(&sp, inputs));
    // The output clamp hides -0 against +0, so compare the unclamped top as well.
    let stacks = texshade_vm::interp::run_stages(program, inputs).expect("runs");
    let out = program.output_stage().expect("has stages").0 as usize;
    let top = match stacks[out].as_ref().and_then(|s| s.last()) {
        Some(texshade_vm::Entry::Color(v)) => *v,
        other => panic!("output is not a colour: {other:?}"),
    };
    let raw = Value(eval_scalar_raw(&sp, inputs));
    prop_assert_eq!(
        raw.to_bits(),
        top.to_bits(),
        "raw scalar {:?} vs interpreter {:?}\n{}",
        raw,
        top,
        program
    );
    prop_assert_eq!(
        got.to_bits(),
        want.to_bits(),
        "scalar {:?} vs interpreter {:?}\n{}\n{}",
        got,
        want,
        program,
        dag::build(program)
            .map(|d| opt::optimise(&d).0.to_text())
            .unwrap_or_default()
    );
    Ok(())
}

// ---------------------------------------------------------------- random programs

#[derive(Clone, Debug)]
enum Step {
    Texture(u8, u8),
    TexCoord(u8),
    Lighting(u8),
    Color,
    Param(u8),
    Constant([f32; 4], u8),
    Dup,
    Pop,
    Swap,
    Pick(u8),
    Roll(u8),
    Op(usize),
    Shift(i32),
    Swizzle([u8; 4]),
    Mask(u8),
    /// Push two depths (from `depth K` or the depth texture) and compare them.
    DepthCmp(usize, Option<u8>, Option<u8>),
}

fn special() -> impl Strategy<Value = f32> + Clone {
    prop_oneof![
        3 => -2.0f32..2.0,
        1 => Just(0.0f32),
        1 => Just(-0.0f32),
        1 => Just(1.0f32),
        1 => Just(-1.0f32),
        1 => Just(0.5f32),
        1 => Just(-0.5f32),
        1 => Just(3.0f32),
        1 => Just(1e-30f32),
    ]
}

fn input_value() -> impl Strategy<Value = f32> + Clone {
    prop_oneof![
        6 => -1.5f32..1.5,
        1 => Just(0.0f32),
        1 => Just(-0.0f32),
        1 => Just(1.0f32),
        1 => Just(-1.0f32),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(f32::NAN),
        1 => Just(1e30f32),
    ]
}

fn vec4(s: impl Strategy<Value = f32> + Clone) -> impl Strategy<Value = [f32; 4]> {
    [s.clone(), s.clone(), s.clone(), s]
}

fn step() -> impl Strategy<Value = Step> {
    let cmp = 12usize..18;
    prop_oneof![
        3 => (0u8..3, 0u8..3).prop_map(|(t, k)| Step::Texture(t, k)),
        1 => (0u8..3).prop_map(Step::TexCoord),
        1 => (0u8..2).prop_map(Step::Lighting),
        1 => Just(Step::Color),
        1 => (0u8..2).prop_map(Step::Param),
        2 => (vec4(special()), prop_oneof![Just(1u8), Just(3u8), Just(4u8)])
            .prop_map(|(v, a)| Step::Constant(v, a)),
        1 => Just(Step::Dup),
        1 => Just(Step::Pop),
        1 => Just(Step::Swap),
        1 => (0u8..4).prop_map(Step::Pick),
        1 => (0u8..4).prop_map(Step::Roll),
        8 => (0usize..Op::ALL.len()).prop_map(Step::Op),
        2 => prop_oneof![Just(0), Just(0), -8i32..=8].prop_map(Step::Shift),
        1 => [0u8..4, 0u8..4, 0u8..4, 0u8..4].prop_map(Step::Swizzle),
        1 => (1u8..16).prop_map(Step::Mask),
        1 => (cmp, proptest::option::of(0u8..3), proptest::option::of(0u8..3))
            .prop_map(|(c, a, b)| Step::DepthCmp(c, a, b)),
    ]
}

const LETTERS: [char; 4] = ['r', 'g', 'b', 'a'];

/// Emit `steps` into `s`, skipping the ones the current stack depth does not allow, and
/// make sure the stage leaves a result.
fn emit(s: &mut ShaderBuilder<'_>, steps: &[Step]) {
    let mut depth = 0usize;
    const MAX: usize = 16;
    for st in steps {
        let (needs, pushes) = match st {
            Step::Dup => (1, 2),
            Step::Pop => (1, 0),
            Step::Swap => (2, 2),
            Step::Pick(n) => (*n as usize + 1, *n as usize + 2),
            Step::Roll(n) => (*n as usize + 1, *n as usize + 1),
            Step::Op(i) => (Op::ALL[*i].arity(), 1),
            Step::Shift(_) => (0, 0),
            Step::Swizzle(_) => (1, 1),
            Step::Mask(_) => (2, 1),
            Step::DepthCmp(..) => (0, 2),
            _ => (0, 1),
        };
        if depth < needs || depth - needs + pushes > MAX {
            continue;
        }
        match st {
            Step::Texture(t, k) => {
                s.texture(["a", "b", "c"][*t as usize], *k as u32);
            }
            Step::TexCoord(k) => {
                s.texcoord(*k as u32);
            }
            Step::Lighting(l) => {
                s.lighting(*l as u32);
            }
            Step::Color => {
                s.color();
            }
            Step::Param(p) => {
                s.param(["p", "q"][*p as usize]);
            }
            Step::Constant(v, a) => {
                match a {
                    1 => s.constant1(v[0]),
                    3 => s.constant3(v[0], v[1], v[2]),
                    _ => s.constant4(v[0], v[1], v[2], v[3]),
                };
            }
            Step::Dup => {
                s.dup();
            }
            Step::Pop => {
                s.pop();
            }
            Step::Swap => {
                s.swap();
            }
            Step::Pick(n) => {
                s.pick(*n);
            }
            Step::Roll(n) => {
                s.roll(*n);
            }
            Step::Op(i) => {
                s.push(texshade_vm::Instr::Op(Op::ALL[*i]));
            }
            Step::Shift(n) => {
                s.shift(*n);
            }
            Step::Swizzle(p) => {
                let p: String = p.iter().map(|&i| LETTERS[i as usize]).collect();
                s.swizzle(&p);
            }
            Step::Mask(m) => {
                let p: String = (0..4)
                    .filter(|i| m & (1 << i) != 0)
                    .map(|i| LETTERS[i])
                    .collect();
                s.mask(&p);
            }
            Step::DepthCmp(c, a, b) => {
                for d in [a, b] {
                    match d {
                        Some(k) => s.depth(*k as u32),
                        None => s.texture("z", 1),
                    };
                }
                s.push(texshade_vm::Instr::Op(Op::ALL[*c]));
                depth += 1;
                continue;
            }
        }
        depth = depth - needs + pushes;
    }
    if depth == 0 {
        s.texture("a", 0);
    }
}

fn inputs() -> impl Strategy<Value = TestInputs> {
    (
        proptest::collection::vec(vec4(input_value()), 4),
        proptest::collection::vec(vec4(input_value()), 3),
        proptest::collection::vec(vec4(input_value()), 2),
        vec4(input_value()),
        proptest::collection::vec(vec4(input_value()), 2),
    )
        .prop_map(|(textures, coord_sets, lights, color, params)| TestInputs {
            textures,
            coord_sets,
            lights,
            color,
            params,
        })
}

fn one_stage(steps: &[Step]) -> Program {
    let mut b = ProgramBuilder::new();
    b.depth_texture("z");
    {
        let mut s = b.shader("random");
        emit(&mut s, steps);
    }
    b.finish().expect("generated programs are valid")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn scalar_ir_matches_the_interpreter(
        steps in proptest::collection::vec(step(), 1..40),
        inputs in inputs(),
    ) {
        check_equal(&one_stage(&steps), &inputs)?;
    }

    #[test]
    fn texgen_programs_match_the_interpreter(
        a in proptest::collection::vec(step(), 1..20),
        b in proptest::collection::vec(step(), 1..20),
        inputs in inputs(),
    ) {
        let mut pb = ProgramBuilder::new();
        pb.depth_texture("z");
        {
            let mut s = pb.shader("A");
            emit(&mut s, &a);
        }
        pb.texgen("A", 0, 1);
        {
            let mut s = pb.shader("B");
            emit(&mut s, &b);
        }
        let program = pb.finish().expect("generated programs are valid");
        check_equal(&program, &inputs)?;
    }
}

// ---------------------------------------------------------------- simplification rules

type Rule = (&'static str, fn(&mut ShaderBuilder<'_>));

/// One small program per rule of `opt::simplify`; x = texture a, y = texture b.
const RULES: &[Rule] = &[
    ("x*1", |s| {
        s.texture("a", 0).constant1(1.0).modulate();
    }),
    ("1*x", |s| {
        s.constant1(1.0).texture("a", 0).modulate();
    }),
    ("x+-0", |s| {
        s.texture("a", 0).constant1(-0.0).add();
    }),
    ("x-+0", |s| {
        s.texture("a", 0).constant1(0.0).sub();
    }),
    ("x-x", |s| {
        s.texture("a", 0).dup().shift(2).sub();
    }),
    ("mad(1,y,x)", |s| {
        s.constant1(1.0)
            .texture("b", 0)
            .texture("a", 0)
            .shift(1)
            .mad();
    }),
    ("mad(x,1,y)", |s| {
        s.texture("a", 0)
            .constant1(1.0)
            .texture("b", 0)
            .shift(-1)
            .mad();
    }),
    ("mad(x,y,-0)", |s| {
        s.texture("a", 0)
            .texture("b", 0)
            .constant1(-0.0)
            .shift(3)
            .mad();
    }),
    ("min(x,x)", |s| {
        s.texture("a", 0).dup().min();
    }),
    ("or(x,x)", |s| {
        s.texture("a", 0).dup().or();
    }),
    ("select(x,x,y)", |s| {
        s.texture("a", 0).dup().texture("b", 0).select();
    }),
    ("min(x,1)", |s| {
        s.texture("a", 0).constant1(1.0).min();
    }),
    ("and(1,x)", |s| {
        s.constant1(1.0).texture("a", 0).and();
    }),
    ("max(x,-1)", |s| {
        s.texture("a", 0).constant1(-1.0).max();
    }),
    ("or(-1,x)", |s| {
        s.constant1(-1.0).texture("a", 0).or();
    }),
    ("min(x,-1)", |s| {
        s.texture("a", 0).constant1(-1.0).shift(3).min();
    }),
    ("max(1,x)", |s| {
        s.constant1(1.0).texture("a", 0).shift(-2).max();
    }),
    ("le(x,x)", |s| {
        s.texture("a", 0).dup().shift(-1).le();
    }),
    ("ne(x,x)", |s| {
        s.texture("a", 0).dup().ne();
    }),
    ("abs(abs(x))", |s| {
        s.texture("a", 0).shift(1).abs().shift(0).abs();
    }),
    ("neg(neg(x))", |s| {
        s.texture("a", 0).negate().negate();
    }),
    ("select(x,y,const)", |s| {
        s.texture("a", 0)
            .texture("b", 0)
            .constant4(1.0, -1.0, 0.0, 0.5)
            .select();
    }),
    ("swizzle(swizzle(x))", |s| {
        s.texture("a", 0).swizzle("abgr").swizzle("gbar");
    }),
    ("swizzle(x,rgba)", |s| {
        s.texture("a", 0).swizzle("rgba");
    }),
    ("swizzle(dot3)", |s| {
        s.texture("a", 0).texture("b", 0).dot3().swizzle("argb");
    }),
    ("mask(x,y,rgba)", |s| {
        s.texture("a", 0).texture("b", 0).mask("rgba");
    }),
    ("mask(x,x)", |s| {
        s.texture("a", 0).dup().mask("rg");
    }),
];

fn rule_program(f: fn(&mut ShaderBuilder<'_>)) -> Program {
    let mut b = ProgramBuilder::new();
    {
        let mut s = b.shader("rule");
        f(&mut s);
    }
    b.finish().expect("rule programs are valid")
}

fn simplified(p: &Program) -> usize {
    let dag = dag::build(p).unwrap();
    let (_, stats) = opt::optimise(&dag);
    stats
        .iter()
        .filter(|s| s.pass == "simplify")
        .map(|s| s.removed)
        .sum()
}

#[test]
fn every_rule_fires() {
    for (name, f) in RULES {
        assert!(
            simplified(&rule_program(*f)) > 0,
            "rule {name} did not fire"
        );
    }
}

#[test]
fn inexact_identities_are_left_alone() {
    // x + 0 (-0 + 0 = +0), x * 0 (sign), x*1 at shift 1, lerp(x, y, 0), 0 - x.
    let cases: &[fn(&mut ShaderBuilder<'_>)] = &[
        |s| {
            s.texture("a", 0).constant1(0.0).add();
        },
        |s| {
            s.texture("a", 0).constant1(1.0).shift(1).modulate();
        },
        |s| {
            s.constant1(0.0).texture("a", 0).sub();
        },
        |s| {
            s.texture("a", 0).constant1(-0.0).sub();
        },
    ];
    for f in cases {
        assert_eq!(simplified(&rule_program(*f)), 0);
    }
}

fn exact_value() -> impl Strategy<Value = f32> + Clone {
    prop_oneof![
        2 => -1.0f32..=1.0,
        1 => Just(0.0f32),
        1 => Just(-0.0f32),
        1 => Just(1.0f32),
        1 => Just(-1.0f32),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn every_rule_is_exact(a in vec4(exact_value()), b in vec4(exact_value())) {
        let inputs = TestInputs {
            textures: vec![a, b],
            coord_sets: vec![[0.0; 4]],
            lights: vec![],
            color: [0.0; 4],
            params: vec![],
        };
        for (_, f) in RULES {
            check_equal(&rule_program(*f), &inputs)?;
        }
    }
}

// ---------------------------------------------------------------- golden DAG text

/// The DAG text of a program built in this file against `tests/golden/dag/NAME.txt`.
fn golden(name: &str, text: &str) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden/dag")
        .join(format!("{name}.txt"));
    texshade_golden::assert_text(&path, text);
}

/// The built DAG, the optimised DAG and the pass statistics, as one golden text.
fn golden_text(p: &Program) -> String {
    let dag = dag::build(p).unwrap();
    let (opt, stats) = opt::optimise(&dag);
    let sp = scalarise(&opt).unwrap();
    let mut out = format!(
        "# built\n{}\n# optimised\n{}\n# stats\n",
        dag.to_text(),
        opt.to_text()
    );
    for s in &stats {
        out += &format!("{} removed {} lanes {}\n", s.pass, s.removed, s.lanes);
    }
    for st in &sp.stages {
        out += &format!("scalar ops {}: {}\n", st.name, st.op_count());
    }
    out
}

fn signed(s: &mut ShaderBuilder<'_>) {
    s.constant1(-0.5).shift(1).add().shift(0);
}

fn fig2() -> Program {
    let mut b = ProgramBuilder::new();
    {
        let mut s = b.shader("fig2");
        s.texture("a", 0).texture("b", 1).modulate();
        s.texture("c", 0);
        signed(&mut s);
        s.texture("d", 1);
        signed(&mut s);
        s.modulate().add();
        s.lighting(0).shift(3).modulate();
    }
    b.finish().unwrap()
}

/// Stage A computes coordinates; `texgen A 0 2`; stage B samples at set 0 (rebound), at
/// set 2 (not rebound), reads set 1's depth and compares it with a shadow map; stage C
/// is never read and disappears.
fn texgen_program() -> Program {
    let mut b = ProgramBuilder::new();
    b.depth_texture("shadow");
    {
        let mut s = b.shader("A");
        s.texcoord(0).texture("n", 0).add();
        s.texcoord(1).swizzle("yxwz");
    }
    b.texgen("A", 0, 2);
    {
        let mut s = b.shader("C");
        s.texture("n", 0);
    }
    {
        let mut s = b.shader("B");
        s.texture("env", 0).texture("env", 2).modulate();
        s.depth(1).texture("shadow", 2).le();
        s.modulate();
        s.texcoord(1).mask("a");
    }
    b.finish().unwrap()
}

fn rgb_only() -> Program {
    let mut b = ProgramBuilder::new();
    {
        let mut s = b.shader("rgb");
        s.texture("a", 0).texture("b", 0).modulate();
        s.constant1(1.0).mask("a");
    }
    b.finish().unwrap()
}

fn bump() -> Program {
    let mut b = ProgramBuilder::new();
    {
        let mut s = b.shader("bump");
        s.texture("normal", 0);
        signed(&mut s);
        s.lighting(0).dot3();
        s.texture("albedo", 1).modulate();
        s.dup().pop();
    }
    b.finish().unwrap()
}

#[test]
fn golden_dags() {
    golden("fig2", &golden_text(&fig2()));
    golden("texgen", &golden_text(&texgen_program()));
    golden("rgb_only", &golden_text(&rgb_only()));
    golden("bump", &golden_text(&bump()));
}

#[test]
fn fig2_is_few_scalar_ops() {
    let (sp, _) = lower(&fig2()).unwrap();
    let n = sp.stages[0].op_count();
    // 4 lanes x (a*b, C', D', C'*D', sum, *E0) = 24.
    assert_eq!(n, 24, "fig2 scalar ops");
    assert_eq!(sp.stages[0].inputs.len(), 5);
}

#[test]
fn an_rgb_only_result_costs_three_lanes() {
    let (sp, stats) = lower(&rgb_only()).unwrap();
    assert_eq!(sp.stages[0].op_count(), 3);
    let lanes = stats
        .iter()
        .find(|s| s.pass == "dead-components")
        .unwrap()
        .lanes;
    assert_eq!(lanes, 1);
}

#[test]
fn a_texgen_program_keeps_its_stages_and_edges() {
    let (sp, _) = lower(&texgen_program()).unwrap();
    let names: Vec<_> = sp.stages.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["A", "B"]);
    let b = &sp.stages[1];
    let a_id = sp.stages[0].id.unwrap();
    let coords: Vec<_> = b.inputs.iter().map(|i| i.coords).collect();
    assert!(coords.contains(&Some(CoordSource::Stage {
        stage: a_id,
        index: 0
    })));
    assert!(coords.contains(&Some(CoordSource::Stage {
        stage: a_id,
        index: 1
    })));
    assert!(coords.contains(&Some(CoordSource::Interpolated(2))));
    let dot = dag::build(&texgen_program()).unwrap().to_dot();
    assert!(dot.contains("texgen 0") && dot.contains("texgen 1"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn the_texgen_program_matches_the_interpreter(inputs in inputs()) {
        check_equal(&texgen_program(), &inputs)?;
        check_equal(&fig2(), &inputs)?;
        check_equal(&bump(), &inputs)?;
        check_equal(&rgb_only(), &inputs)?;
    }
}
