//! The two text front ends: Figure 2 in both forms, one hand-computed case per
//! instruction family, the `Display` round trip, every parse error kind, and property
//! tests (no panic on any input; random valid programs round-trip).

use proptest::prelude::*;
use texshade_compiler::front::{self, concise, paper, Diagnostic};
use texshade_vm::{check, run, ConstantInputs, Instr, Item, Limits, Program, Span};

fn repo_file(path: &str) -> String {
    let full = format!("{}/../{path}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&full).unwrap_or_else(|e| panic!("{full}: {e}"))
}

/// The program with every span zeroed: equality "modulo spans".
fn unspanned(p: &Program) -> Program {
    let mut p = p.clone();
    for s in &mut p.stages {
        s.span = Span::default();
        s.spans.iter_mut().for_each(|x| *x = Span::default());
    }
    for item in &mut p.items {
        if let Item::TexGen(tg) = item {
            tg.span = Span::default();
        }
    }
    p
}

fn concise_ok(src: &str) -> Program {
    match concise::parse(src) {
        Ok(p) => p,
        Err(d) => panic!("{}", front::render(&d, "test.tsh", src)),
    }
}

fn paper_ok(src: &str) -> Program {
    match paper::parse(src) {
        Ok(p) => p,
        Err(d) => panic!("{}", front::render(&d, "test.paper", src)),
    }
}

fn concise_errs(src: &str) -> Vec<Diagnostic> {
    match concise::parse(src) {
        Ok(p) => panic!("expected an error, parsed:\n{p}"),
        Err(d) => d,
    }
}

fn paper_errs(src: &str) -> Vec<Diagnostic> {
    match paper::parse(src) {
        Ok(p) => panic!("expected an error, parsed:\n{p}"),
        Err(d) => d,
    }
}

/// Run one stage program with constant inputs.
fn eval(p: &Program, inputs: &ConstantInputs) -> [f32; 4] {
    check(p, &Limits::default()).expect("program checks");
    run(p, inputs).expect("program runs").0
}

fn inputs(textures: &[[f32; 4]], lights: &[[f32; 4]]) -> ConstantInputs {
    ConstantInputs {
        textures: textures.to_vec(),
        lights: lights.to_vec(),
        coord_sets: vec![[0.25, -0.5, 0.75, 1.0], [0.5, 0.5, -0.25, 0.5]],
        color: [0.1, 0.2, 0.3, 0.4],
        params: vec![[0.3, -0.3, 0.6, 0.9]],
    }
}

// ---------------------------------------------------------------- Figure 2

#[test]
fn figure2_paper_and_concise_forms_agree() {
    let concise_src = repo_file("tests/shaders/fig2.tsh");
    let paper_src = repo_file("tests/shaders/fig2.paper");
    assert_eq!(front::detect_form(&paper_src), front::Form::Paper);
    let c = concise_ok(&concise_src);
    let p = paper_ok(&paper_src);
    // The paper writes the default bases explicitly and names the stage by number.
    assert_eq!(p.stages[0].name, "1");
    assert_eq!(
        &p.stages[0].instrs[..2],
        &[Instr::BaseLight(0), Instr::BaseParam(0)]
    );
    let mut p_norm = unspanned(&p);
    p_norm.stages[0].instrs.drain(..2);
    p_norm.stages[0].spans.drain(..2);
    p_norm.stages[0].name = "fig2".into();
    assert_eq!(p_norm, unspanned(&c));

    let cases = [
        inputs(&[[0.5; 4], [0.5; 4], [0.75; 4], [0.25; 4]], &[[0.5; 4]]),
        inputs(
            &[
                [0.9, 0.1, 0.4, 1.0],
                [0.8, 0.3, 0.2, 1.0],
                [1.0, 0.0, 0.6, 1.0],
                [0.7, 0.2, 0.9, 1.0],
            ],
            &[[0.25, 0.5, 0.125, 1.0]],
        ),
        inputs(&[[1.0; 4], [1.0; 4], [1.0; 4], [1.0; 4]], &[[1.0; 4]]),
        inputs(&[[0.0; 4], [0.3; 4], [0.0; 4], [0.0; 4]], &[[0.05; 4]]),
    ];
    for inp in &cases {
        let a = eval(&c, inp);
        let b = eval(&p, inp);
        assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
    }
    // Hand-computed: a*b = 0.25, C = 0.5, D = -0.5, C*D = -0.25 -> 0 * E0 -> 0.
    assert_eq!(eval(&c, &cases[0]), [0.0; 4]);
    // All ones: a*b = 1, C = D = 1, 1 + 1 clamps to 1, * E0 = 1, << 3 clamps to 1.
    assert_eq!(eval(&c, &cases[2]), [1.0; 4]);
    // a*b = 0; C = D = -1, C*D = 1; 0 + 1 = 1; * 0.05 = 0.05; * 8 = 0.4.
    let r = eval(&c, &cases[3]);
    assert_eq!(r, [0.05f32 * 8.0; 4]);
}

#[test]
fn every_repo_shader_parses() {
    let dir = format!("{}/../tests/shaders", env!("CARGO_MANIFEST_DIR"));
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let ext = path.extension().and_then(|x| x.to_str()).unwrap_or("");
        if ext != "tsh" && ext != "paper" {
            continue;
        }
        let src = std::fs::read_to_string(&path).unwrap();
        if let Err(d) = front::parse_unchecked(&src) {
            panic!("{}", front::render(&d, &path.display().to_string(), &src));
        }
    }
}

// ---------------------------------------------------------------- one case per family

fn one_stage(body: &str) -> Program {
    concise_ok(&format!("shader t\n{body}\nend\n"))
}

#[test]
fn access_instructions() {
    let inp = inputs(
        &[[0.5, 2.0, -3.0, 0.25]],
        &[[0.1, 0.2, 0.3, 0.4], [0.9, 0.8, 0.7, 0.6]],
    );
    assert_eq!(eval(&one_stage("texture a 0"), &inp), [0.5, 1.0, 0.0, 0.25]);
    assert_eq!(eval(&one_stage("texcoord 0"), &inp), [0.25, 0.0, 0.75, 1.0]);
    assert_eq!(
        eval(&one_stage("base_param 1\ntexcoord 0"), &inp),
        [0.5, 0.5, 0.0, 0.5]
    );
    assert_eq!(eval(&one_stage("lighting 1"), &inp), [0.9, 0.8, 0.7, 0.6]);
    assert_eq!(
        eval(&one_stage("base_light 1\nlighting 0"), &inp),
        [0.9, 0.8, 0.7, 0.6]
    );
    assert_eq!(eval(&one_stage("color"), &inp), [0.1, 0.2, 0.3, 0.4]);
    assert_eq!(eval(&one_stage("param p"), &inp), [0.3, 0.0, 0.6, 0.9]);
    assert_eq!(eval(&one_stage("constant1 0.5"), &inp), [0.5; 4]);
    assert_eq!(
        eval(&one_stage("constant3 0.5 2 -1"), &inp),
        [0.5, 1.0, 0.0, 1.0]
    );
    assert_eq!(
        eval(&one_stage("constant4 0.5 0.25 1 0"), &inp),
        [0.5, 0.25, 1.0, 0.0]
    );
    // depth 0: z/w = 0.75 vs depth 1: -0.25/0.5 = -0.5; 0.75 > -0.5.
    assert_eq!(eval(&one_stage("depth 0\ndepth 1\ngt"), &inp), [1.0; 4]);
    let p = concise_ok("depth_texture s\nshader t\n  texture s 0\n  depth 0\n  le\nend");
    assert_eq!(
        p.texture_kind(texshade_vm::TexId(0)),
        texshade_vm::TextureKind::Depth
    );
    // stored depth 0.5 <= z/w 0.75.
    assert_eq!(eval(&p, &inp), [1.0; 4]);
}

#[test]
fn stack_instructions() {
    let inp = inputs(&[], &[]);
    let c = "constant1 0.1\nconstant1 0.2\nconstant1 0.3\n";
    assert_eq!(eval(&one_stage(&format!("{c}pop")), &inp), [0.2; 4]);
    assert_eq!(eval(&one_stage(&format!("{c}swap")), &inp), [0.2; 4]);
    assert_eq!(eval(&one_stage(&format!("{c}dup")), &inp), [0.3; 4]);
    assert_eq!(eval(&one_stage(&format!("{c}pick 2")), &inp), [0.1; 4]);
    assert_eq!(eval(&one_stage(&format!("{c}roll 1\npop")), &inp), [0.3; 4]);
}

#[test]
fn arithmetic_and_blending() {
    let inp = inputs(&[], &[]);
    let ab = "constant1 0.5\nconstant1 0.25\n";
    assert_eq!(eval(&one_stage(&format!("{ab}add")), &inp), [0.75; 4]);
    assert_eq!(eval(&one_stage(&format!("{ab}sub")), &inp), [0.25; 4]);
    assert_eq!(eval(&one_stage(&format!("{ab}modulate")), &inp), [0.125; 4]);
    assert_eq!(eval(&one_stage(&format!("{ab}min")), &inp), [0.25; 4]);
    assert_eq!(eval(&one_stage(&format!("{ab}max")), &inp), [0.5; 4]);
    assert_eq!(
        eval(&one_stage(&format!("{ab}constant1 0.5\nmad")), &inp),
        [0.625; 4]
    );
    // lerp 0.5 0.25 t=0.5: 0.25 + 0.125.
    assert_eq!(
        eval(&one_stage(&format!("{ab}constant1 0.5\nlerp")), &inp),
        [0.375; 4]
    );
    // Final colour clamps to [0, 1], so look at negate through complement.
    assert_eq!(
        eval(&one_stage("constant1 0.25\nnegate\ncomplement"), &inp),
        [1.0; 4]
    );
    assert_eq!(eval(&one_stage("constant1 -0.25\nabs"), &inp), [0.25; 4]);
    let dot = "constant4 0.5 0.5 0.5 0.5\nconstant4 0.5 0.25 0.25 1\n";
    assert_eq!(eval(&one_stage(&format!("{dot}dot3")), &inp), [0.5; 4]);
    assert_eq!(eval(&one_stage(&format!("{dot}dot4")), &inp), [1.0; 4]);
}

#[test]
fn shift_comparison_logic_and_shuffling() {
    let inp = inputs(&[], &[]);
    assert_eq!(
        eval(&one_stage("constant1 0.125\ndup\nshift 2\nadd"), &inp),
        [1.0; 4]
    );
    assert_eq!(
        eval(&one_stage("constant1 0.5\ndup\nshift -2\nadd"), &inp),
        [0.25; 4]
    );
    let ab = "constant3 0.1 0.5 0.9\nconstant3 0.5 0.5 0.5\n";
    for (op, want) in [
        ("lt", [1.0, 0.0, 0.0, 0.0]),
        ("le", [1.0, 1.0, 0.0, 1.0]),
        ("gt", [0.0, 0.0, 1.0, 0.0]),
        ("ge", [0.0, 1.0, 1.0, 1.0]),
        ("eq", [0.0, 1.0, 0.0, 1.0]),
        ("ne", [1.0, 0.0, 1.0, 0.0]),
        ("and", [0.1, 0.5, 0.5, 1.0]),
        ("or", [0.5, 0.5, 0.9, 1.0]),
    ] {
        assert_eq!(eval(&one_stage(&format!("{ab}{op}")), &inp), want, "{op}");
    }
    assert_eq!(eval(&one_stage("constant1 0.25\nnot"), &inp), [0.75; 4]);
    let sel = "constant1 0.2\nconstant1 0.7\nconstant4 1 0 -1 1\nselect";
    assert_eq!(eval(&one_stage(sel), &inp), [0.2, 0.7, 0.7, 0.2]);
    let v = "constant4 0.1 0.2 0.3 0.4\n";
    assert_eq!(
        eval(&one_stage(&format!("{v}swizzle abgr")), &inp),
        [0.4, 0.3, 0.2, 0.1]
    );
    assert_eq!(
        eval(&one_stage(&format!("{v}swizzle wzyx")), &inp),
        [0.4, 0.3, 0.2, 0.1]
    );
    let m = format!("{v}constant1 0.9\nmask ga");
    assert_eq!(eval(&one_stage(&m), &inp), [0.1, 0.9, 0.3, 0.9]);
    let m = format!("{v}constant1 0.9\nmask xz");
    assert_eq!(eval(&one_stage(&m), &inp), [0.9, 0.2, 0.9, 0.4]);
}

#[test]
fn texgen_and_output() {
    let src = "shader first\n  constant4 0.5 0.5 0 1\nend\ntexgen first 3 1\n\
               shader second\n  texcoord 3\nend\nshader third\n  constant1 0.1\nend\noutput second\n";
    let p = concise_ok(src);
    assert_eq!(p.output, Some(texshade_vm::StageId(1)));
    assert_eq!(eval(&p, &inputs(&[], &[])), [0.5, 0.5, 0.0, 1.0]);
    let pp = paper_ok(
        "BeginShader(1); ShaderConstant4(0.5f, 0.5, 0, 1); EndShader();\n\
         ShaderTexGen(1, GL_TEXTURE3, 1);\n\
         BeginShader(2); ShaderTexCoord(TEXTURE3); EndShader();\n\
         BeginShader(3); ShaderConstant1(0.1); EndShader(); ShaderOutput(2);",
    );
    assert_eq!(eval(&pp, &inputs(&[], &[])), [0.5, 0.5, 0.0, 1.0]);
    // A stage defined later is not a parse error; the check reports the cycle.
    let later = concise_ok("texgen s 0 1\nshader s\n  color\nend\n");
    let errs = check(&later, &Limits::default()).unwrap_err();
    assert!(matches!(
        errs[0].kind,
        texshade_vm::CheckErrorKind::TexGenCycle { .. }
    ));
}

#[test]
fn paper_spellings() {
    let p = paper_ok(
        "BeginShader(01);\n ShaderSwizzle(bgra); ShaderSwizzle(\"aaaa\");\n\
         ShaderMask(rgb); ShaderMask(\"a\"); ShaderPick(3); ShaderRoll(0); ShaderParam(k);\n\
         ShaderBaseParam(GL_TEXTURE2); ShaderLighting(LIGHT1); ShaderDepth(0);\n\
         ShaderDot3(); ShaderSelect(); ShaderLt(); ShaderNe(); ShaderNot();\n\
         ShaderConstant3(1.f, .5F, -2e-1);\nEndShader();",
    );
    let i = &p.stages[0].instrs;
    assert_eq!(p.stages[0].name, "1");
    assert_eq!(i[0], Instr::Swizzle([2, 1, 0, 3]));
    assert_eq!(i[1], Instr::Swizzle([3; 4]));
    assert_eq!(i[2], Instr::Mask(0b0111));
    assert_eq!(i[3], Instr::Mask(0b1000));
    assert_eq!(i[4], Instr::Pick(3));
    assert_eq!(i[7], Instr::BaseParam(2));
    assert_eq!(i[8], Instr::Lighting(1));
    assert_eq!(*i.last().unwrap(), Instr::constant3(1.0, 0.5, -0.2));
}

#[test]
fn spans_point_at_instructions_and_stages() {
    let src = "shader s # c\n  texture  a 0   # x\nend";
    let p = concise_ok(src);
    assert_eq!(&src[p.stages[0].span.range()], "shader s");
    assert_eq!(&src[p.stages[0].spans[0].range()], "texture  a 0");
    let src = "BeginShader(1);\n  ShaderTexture( a , 0 ) ;\nEndShader();";
    let p = paper_ok(src);
    assert_eq!(&src[p.stages[0].span.range()], "BeginShader(1)");
    assert_eq!(&src[p.stages[0].spans[0].range()], "ShaderTexture( a , 0 )");
}

#[test]
fn expr_compiles_inline() {
    // `#` inside the string is not a comment; the surrounding shift state is kept.
    // The infix language refuses `#`, and says where: inside the string.
    let d = concise_errs("shader t\n  expr \"a(0) * E0 # x\"\nend");
    assert_eq!(d[0].span.start, 27, "{d:?}");
    let p = one_stage("shift 2\nexpr \"a(0) * E0\"\nconstant1 0.125\ndup\nadd");
    // a*E0 = 0.25 at shift 0; 0.125 + 0.125 at shift 2 = 1.
    let inp = inputs(&[[0.5; 4]], &[[0.5; 4]]);
    assert_eq!(eval(&p, &inp), [1.0; 4]);
    let p = one_stage("expr \"a(0) * E0\"");
    assert_eq!(eval(&p, &inp), [0.25; 4]);
    let pp = paper_ok("BeginShader(1); ShaderShift(1); ShaderExpr(\"a(0) * E0\"); EndShader();");
    assert_eq!(eval(&pp, &inp), [0.25; 4]);
}

#[test]
fn expr_is_wired_to_the_infix_compiler() {
    // Whatever the infix compiler answers today, its text reaches it with a span inside the quotes.
    let src = "shader s\n  expr \"a(0) * E0\"\nend";
    match concise::parse(src) {
        Ok(p) => assert!(!p.stages[0].instrs.is_empty()),
        Err(d) => {
            let r = d[0].span.range();
            assert!(r.start >= src.find('"').unwrap(), "{d:?}");
        }
    }
    let src = "BeginShader(1); ShaderExpr(\"a(0) * E0\"); EndShader();";
    if let Err(d) = paper::parse(src) {
        assert!(d[0].span.start as usize >= src.find('"').unwrap(), "{d:?}");
    }
}

// ---------------------------------------------------------------- round trip

#[test]
fn display_round_trips() {
    let src = "depth_texture sm\nshader one\n  base_light 2\n  base_param 1\n  texture a 0\n  \
               texcoord 3\n  depth 1\n  texture sm 1\n  le\n  lighting 0\n  color\n  param p\n  \
               constant1 -0.1\n  constant3 0.3 1e-7 -1\n  constant4 0.1 0.2 0.3 0.4\n  dup\n  pop\n  \
               swap\n  pick 2\n  roll 1\n  shift -3\n  add\n  swizzle xyzw\n  mask gb\nend\n\
               texgen one 0 2\nshader 2\n  texcoord 0\nend\noutput one\n";
    let p = concise_ok(src);
    let text = p.to_string();
    let again = concise_ok(&text);
    assert_eq!(unspanned(&again), unspanned(&p));
    assert_eq!(again.to_string(), text);
    let paper = paper_ok(&repo_file("tests/shaders/fig2.paper"));
    assert_eq!(
        unspanned(&concise_ok(&paper.to_string())),
        unspanned(&paper)
    );
}

// ---------------------------------------------------------------- parse errors

fn one_error(d: &[Diagnostic]) -> &Diagnostic {
    assert_eq!(d.len(), 1, "{d:#?}");
    &d[0]
}

#[test]
fn unknown_instruction_suggests_a_close_name() {
    let src = "shader s\n  modulat\nend";
    let d = concise_errs(src);
    let e = one_error(&d);
    assert_eq!(e.message, "unknown instruction `modulat`");
    assert_eq!(e.label, "did you mean `modulate`?");
    assert_eq!(&src[e.span.range()], "modulat");
    let d = concise_errs("shader s\n  frobnicate\nend");
    assert_eq!(one_error(&d).label, "not an instruction");
    let d = paper_errs("BeginShader(1); ShaderModulat(); EndShader();");
    assert_eq!(one_error(&d).label, "did you mean `ShaderModulate`?");
}

#[test]
fn wrong_argument_counts() {
    let src = "shader s\n  texture a\n  add 1\nend";
    let d = concise_errs(src);
    assert_eq!(d.len(), 2);
    assert!(
        d[0].message
            .contains("too few arguments: `texture` takes 2"),
        "{}",
        d[0].message
    );
    assert_eq!(&src[d[0].span.range()], "texture a");
    assert!(d[1]
        .message
        .contains("too many arguments: `add` takes no arguments"));
    assert_eq!(&src[d[1].span.range()], "1");
    let d = paper_errs("BeginShader(1); ShaderTexture(a); EndShader();");
    assert!(one_error(&d).message.contains("`ShaderTexture` takes 2"));
}

#[test]
fn bad_arguments_say_what_was_expected() {
    for (line, arg, expect) in [
        ("shift 9", "9", "a shift in -8..=8"),
        ("pick 256", "256", "0..=255"),
        ("roll -1", "-1", "0..=255"),
        ("constant1 nan", "nan", "a finite number"),
        ("constant1 inf", "inf", "a finite number"),
        ("constant3 1 2 1e99", "1e99", "a finite number"),
        ("texcoord 99999999999", "99999999999", "unsigned 32-bit"),
        ("lighting -1", "-1", "a light"),
        ("swizzle rgb", "rgb", "four letters"),
        ("swizzle rgzw", "rgzw", "four letters"),
        ("mask rr", "rr", "distinct letters"),
        ("texture a-b 0", "a-b", "a texture name"),
        ("param \"p\"", "\"p\"", "a param name"),
        ("expr abc", "abc", "a quoted expression"),
    ] {
        let src = format!("shader s\n  {line}\nend");
        let d = concise_errs(&src);
        let e = one_error(&d);
        assert!(
            e.message.starts_with("bad argument"),
            "{line}: {}",
            e.message
        );
        assert!(e.message.contains(expect), "{line}: {}", e.message);
        assert_eq!(&src[e.span.range()], arg, "{line}");
    }
    let d = paper_errs("BeginShader(1); ShaderShift(12); EndShader();");
    assert!(one_error(&d).message.contains("a shift in -8..=8"));
    let d = paper_errs("BeginShader(1); ShaderLighting(TEXTURE0); EndShader();");
    assert!(one_error(&d).message.contains("LIGHTn"));
    let d = paper_errs("BeginShader(0); ShaderColor(); EndShader();");
    assert!(one_error(&d).message.contains("reserved"));
}

#[test]
fn structure_errors() {
    let d = concise_errs("add\nshader s\n  color\nend");
    assert_eq!(one_error(&d).message, "`add` outside a shader");
    let src = "shader s\n  color\nshader t\n  color\nend";
    let d = concise_errs(src);
    assert!(one_error(&d).message.contains("`shader` inside shader `s`"));
    assert_eq!(&src[d[0].span.range()], "shader t");
    let src = "shader s\n  color\nshader t\n  color\n";
    let d = concise_errs(src);
    assert_eq!(d.len(), 2);
    assert!(d[1].message.contains("missing `end`: shader `t`"));
    assert_eq!(&src[d[1].span.range()], "shader t");
    let d = concise_errs("end\n");
    assert_eq!(one_error(&d).message, "`end` outside a shader");
    let src = "shader s\n  color\nend\nshader s\n  color\nend";
    let d = concise_errs(src);
    assert!(one_error(&d).message.contains("duplicate stage name `s`"));
    assert_eq!(d[0].span.start, 21);
    let d = concise_errs("shader s\n  texgen s 0 1\n  color\nend");
    assert!(one_error(&d).message.contains("`texgen` inside shader `s`"));
    let d = concise_errs("shader s\n  color\nend\ntexgen nowhere 0 1\n");
    assert_eq!(one_error(&d).message, "texgen of a missing stage `nowhere`");
    let d = concise_errs("shader s\n  color\nend\noutput nowhere\n");
    assert!(one_error(&d).message.contains("missing stage `nowhere`"));
    let src = "shader s\n  expr \"a(0) + \n  color\nend";
    let d = concise_errs(src);
    assert!(one_error(&d).message.starts_with("unterminated string"));
    assert_eq!(&src[d[0].span.range()], "\"a(0) +");
    // Paper structure.
    let d = paper_errs("BeginShader(1); ShaderColor();");
    assert!(one_error(&d).message.contains("missing `EndShader`"));
    let d = paper_errs("ShaderColor(); BeginShader(1); ShaderColor(); EndShader();");
    assert_eq!(one_error(&d).message, "`ShaderColor` outside a shader");
    let d = paper_errs("BeginShader(1); ShaderColor() EndShader();");
    assert!(one_error(&d).message.contains("expected `;`"));
    let d = paper_errs("BeginShader(1); ShaderColor(; EndShader();");
    assert!(one_error(&d).message.contains("expected `)`"));
    let d = paper_errs("BeginShader(1); /* ShaderColor(); EndShader();");
    assert!(d.iter().any(|e| e.message.contains("unterminated comment")));
    let d = paper_errs("BeginShader(1); ShaderExpr(\"a(0)\n); EndShader();");
    assert!(d.iter().any(|e| e.message.contains("unterminated string")));
}

#[test]
fn errors_are_collected_across_lines() {
    let d = concise_errs("shader s\n  modulat\n  shift 99\n  pick\nend\nadd\n");
    assert_eq!(d.len(), 4, "{d:#?}");
    let lines: Vec<usize> = d.iter().map(|e| e.span.start as usize).collect();
    assert!(lines.windows(2).all(|w| w[0] < w[1]));
}

// ---------------------------------------------------------------- properties

/// One instruction line with its net stack effect (pops, pushes).
fn instr_line() -> impl Strategy<Value = (String, usize, usize)> {
    let name = prop::sample::select(vec!["a", "b", "tex_1", "7"]);
    let small = 0u32..4;
    let float = prop_oneof![Just(0.5f32), Just(-1.0), Just(1e-7), -2.0f32..2.0];
    let op = prop::sample::select(texshade_vm::Op::ALL.to_vec());
    prop_oneof![
        (name.clone(), small.clone()).prop_map(|(n, k)| (format!("texture {n} {k}"), 0, 1)),
        small.clone().prop_map(|k| (format!("texcoord {k}"), 0, 1)),
        small.clone().prop_map(|k| (format!("lighting {k}"), 0, 1)),
        small
            .clone()
            .prop_map(|k| (format!("base_param {k}"), 0, 0)),
        small.prop_map(|k| (format!("base_light {k}"), 0, 0)),
        Just(("color".to_string(), 0, 1)),
        name.prop_map(|n| (format!("param {n}"), 0, 1)),
        float.clone().prop_map(|c| (format!("constant1 {c}"), 0, 1)),
        (float.clone(), float.clone(), float.clone()).prop_map(|(r, g, b)| (
            format!("constant3 {r} {g} {b}"),
            0,
            1
        )),
        (float.clone(), float.clone(), float.clone(), float).prop_map(|(r, g, b, a)| (
            format!("constant4 {r} {g} {b} {a}"),
            0,
            1
        )),
        Just(("dup".to_string(), 1, 2)),
        Just(("pop".to_string(), 1, 0)),
        Just(("swap".to_string(), 2, 2)),
        (0usize..3).prop_map(|n| (format!("pick {n}"), n + 1, n + 2)),
        (0usize..3).prop_map(|n| (format!("roll {n}"), n + 1, n + 1)),
        (-8i32..=8).prop_map(|n| (format!("shift {n}"), 0, 0)),
        op.prop_map(|op| (op.name().to_string(), op.arity(), 1)),
        prop::sample::select(vec!["bgra", "aaaa", "xyzw", "wzyx"]).prop_map(|p| (
            format!("swizzle {p}"),
            1,
            1
        )),
        prop::sample::select(vec!["r", "ga", "xyz", "rgba"]).prop_map(|p| (
            format!("mask {p}"),
            2,
            1
        )),
    ]
}

/// A valid stage body: instructions kept only while the tracked stack allows them.
fn valid_body() -> impl Strategy<Value = String> {
    prop::collection::vec(instr_line(), 1..40).prop_map(|lines| {
        let mut depth = 0usize;
        let mut out = String::new();
        for (text, pops, pushes) in lines {
            if depth < pops || depth - pops + pushes > 16 {
                continue;
            }
            depth = depth - pops + pushes;
            out.push_str("  ");
            out.push_str(&text);
            out.push('\n');
        }
        if depth == 0 {
            out.push_str("  color\n");
        }
        out
    })
}

fn valid_program() -> impl Strategy<Value = String> {
    (
        prop::collection::vec(valid_body(), 1..4),
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(bodies, depth_tex, output_first)| {
            let mut src = String::new();
            if depth_tex {
                src.push_str("depth_texture unused_depth\n");
            }
            for (i, body) in bodies.iter().enumerate() {
                src.push_str(&format!("shader s{i}\n{body}end\n"));
                if i + 1 < bodies.len() {
                    src.push_str(&format!("texgen s{i} 5 1\n"));
                }
            }
            if output_first {
                src.push_str("output s0\n");
            }
            src
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_strings_never_panic(s in "\\PC*") {
        let _ = concise::parse(&s);
        let _ = paper::parse(&s);
        let _ = front::parse(&s, &Limits::default());
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let s = String::from_utf8_lossy(&bytes);
        let _ = concise::parse(&s);
        let _ = paper::parse(&s);
        if let Ok((p, _)) = front::parse(&s, &Limits::default()) {
            let _ = run(&p, &ConstantInputs::default());
        }
    }

    #[test]
    fn near_miss_programs_never_panic(
        src in valid_program(),
        cut in any::<prop::sample::Index>(),
        junk in "[ a-z0-9\"#();,./*\\n-]{0,6}",
    ) {
        let at = cut.index(src.len() + 1);
        let at = (0..=at).rev().find(|&i| src.is_char_boundary(i)).unwrap_or(0);
        let mutated = format!("{}{}{}", &src[..at], junk, &src[at..]);
        let _ = concise::parse(&mutated);
        let paperish = mutated.replace("shader", "BeginShader(").replace('\n', ");\n");
        let _ = paper::parse(&paperish);
        let _ = front::parse(&mutated, &Limits::default());
    }

    #[test]
    fn valid_programs_check_and_round_trip(src in valid_program()) {
        let p = concise_ok(&src);
        prop_assert!(check(&p, &Limits::default()).is_ok(), "{}", src);
        let text = p.to_string();
        let again = concise_ok(&text);
        prop_assert_eq!(unspanned(&again), unspanned(&p));
        prop_assert_eq!(again.to_string(), text);
    }
}
