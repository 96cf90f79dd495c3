//! The multipass fallback against the naive interpreter (paper sections 6.4 and 2.2).
//!
//! Float multipass equals highp bit for bit on every shader here: each combiner stage is
//! one vm op, a shift beyond one stage's scale is split exactly, `mad` splits exactly, and
//! f32 buffers store exactly. The 8-bit target's error comes from storing intermediate
//! results in 8-bit buffers: each write rounds to the nearest of 255 steps (1/510 at most),
//! a signed value stored biased has steps of 2/255 (error up to 1/255: the bit biasing
//! costs), and later ops (the final x4 / x8 scales) amplify what was lost.

use texshade_compiler::front;
use texshade_compiler::multipass::plan::Expr;
use texshade_compiler::multipass::{self, exec, Assumptions, Plan, Target};
use texshade_vm::{ConstantInputs, Limits, Program};

fn load(name: &str) -> Program {
    let path = format!("{}/../tests/shaders/{name}.tsh", env!("CARGO_MANIFEST_DIR"));
    let src = std::fs::read_to_string(&path).expect("shader file");
    front::parse(&src, &Limits::default()).expect("parses").0
}

fn signed_for(name: &str) -> Vec<String> {
    // The brdf and eq7 terms after the first are signed textures (see their comments);
    // Figure 2's c and d are unsigned textures the shader itself unbiases.
    if name.starts_with("brdf") || name == "eq7" {
        (1..5)
            .flat_map(|i| [format!("g{i}"), format!("h{i}")])
            .collect()
    } else {
        Vec::new()
    }
}

/// A small deterministic generator (xorshift), so failures replay.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 40) as f32) / ((1u64 << 24) as f32)
    }
    /// An 8-bit texel: k/255, or 2k/255 - 1 for a signed texture (both engines see it).
    fn texel(&mut self, signed: bool) -> f32 {
        let k = (self.next() * 256.0).floor().min(255.0);
        if signed {
            2.0 * k / 255.0 - 1.0
        } else {
            k / 255.0
        }
    }
}

fn inputs(program: &Program, signed: &[String], rng: &mut Rng) -> ConstantInputs {
    let mut texel4 = |s: bool| [rng.texel(s), rng.texel(s), rng.texel(s), rng.texel(s)];
    ConstantInputs {
        textures: program
            .textures
            .iter()
            .map(|t| texel4(signed.contains(t)))
            .collect(),
        coord_sets: Vec::new(),
        lights: (0..4).map(|_| texel4(false)).collect(),
        color: texel4(false),
        params: Vec::new(),
    }
}

/// Max |multipass - highp| over `n` random fragments.
fn max_error(program: &Program, plan: &Plan, signed: &[String], n: usize) -> f32 {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut worst = 0.0f32;
    for _ in 0..n {
        let inp = inputs(program, signed, &mut rng);
        let want = texshade_vm::run(program, &inp).expect("runs");
        let got = exec::run(plan, &inp);
        for c in 0..4 {
            worst = worst.max((want.0[c] - got.0[c]).abs());
        }
    }
    worst
}

fn plan_for(name: &str, target: &Target) -> (Program, Plan, Vec<String>) {
    let program = load(name);
    let signed = signed_for(name);
    let assume = Assumptions {
        signed_textures: signed.clone(),
    };
    let plan = multipass::plan_program(&program, target, &assume).expect("plans");
    (program, plan, signed)
}

const SHADERS: [&str; 7] = ["fig2", "brdf1", "brdf2", "brdf3", "brdf4", "brdf5", "eq7"];

#[test]
fn float_multipass_is_bit_exact_with_highp() {
    let target = Target::multitexture_float();
    for name in SHADERS {
        let (program, plan, signed) = plan_for(name, &target);
        let mut rng = Rng(7);
        for _ in 0..2000 {
            let inp = inputs(&program, &signed, &mut rng);
            let want = texshade_vm::run(&program, &inp).expect("runs");
            let got = exec::run(&plan, &inp);
            assert_eq!(want.to_bits(), got.to_bits(), "{name}: {inp:?}");
        }
    }
}

#[test]
fn table_of_passes_memory_and_error() {
    let t8 = Target::multitexture_1999();
    let tf = Target::multitexture_float();
    println!(
        "{:<6} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "shader", "passes", "geometry", "bytes/px", "err 8-bit", "err float"
    );
    println!(
        "{:<6} {:>10} {:>10} {:>10}",
        "", "8b / f32", "8b / f32", "8b / f32"
    );
    for name in SHADERS {
        let (program, p8, signed) = plan_for(name, &t8);
        let (_, pf, _) = plan_for(name, &tf);
        let (s8, sf) = (p8.stats(), pf.stats());
        let e8 = max_error(&program, &p8, &signed, 4000);
        let ef = max_error(&program, &pf, &signed, 4000);
        println!(
            "{name:<6} {:>10} {:>10} {:>10} {e8:>10.6} {ef:>10.6}",
            format!("{} / {}", s8.passes, sf.passes),
            format!("{} / {}", s8.geometry_passes, sf.geometry_passes),
            format!(
                "{} / {}",
                s8.buffer_bytes_per_pixel, sf.buffer_bytes_per_pixel
            ),
        );
        assert_eq!(ef, 0.0, "{name}: float multipass is exact");
        let bound = error_bound(&p8);
        println!("{:<6} 8-bit bound {bound:.6}", "");
        assert!(
            e8 <= bound,
            "{name}: 8-bit error {e8} above the bound {bound}"
        );
    }
}

fn positive_shift(e: &Expr) -> u32 {
    match e {
        Expr::Leaf(_) => 0,
        Expr::Stage { shift, args, .. } => {
            shift.get().max(0) as u32 + args.iter().map(|(_, a)| positive_shift(a)).sum::<u32>()
        }
    }
}

/// An upper bound on the 8-bit plan's error: the framebuffer's own rounding (1/510) plus,
/// for every intermediate write, half its step (1/510 direct, 1/255 for a biased signed
/// value, whose step is 2/255: the bit biasing costs), amplified by every positive scale of
/// the passes after it (modulate by a value in [-1, 1] and lerp weights never amplify;
/// clamping only shrinks an error).
fn error_bound(plan: &Plan) -> f32 {
    let n = plan.passes.len();
    let mut bound = 1.0 / 510.0;
    for (i, p) in plan.passes.iter().enumerate() {
        if p.dest == plan.output {
            continue;
        }
        let gain: u32 = plan.passes[i + 1..n]
            .iter()
            .map(|q| positive_shift(&q.expr))
            .sum();
        let step = if p.biased { 1.0 / 255.0 } else { 1.0 / 510.0 };
        bound += step * (1u32 << gain.min(16)) as f32;
    }
    bound
}

#[test]
fn print_plans() {
    for name in SHADERS {
        let (program, plan, _) = plan_for(name, &Target::multitexture_1999());
        println!(
            "== {name}\n{}",
            plan.text(&program.textures, &program.params)
        );
    }
}

/// Paper section 2.2: `k` lights, each with an `n`-term separable BRDF (eq. 6) and a
/// shadow term. Combiners cannot do the depth comparison, so the shadow term is a
/// precomputed shadow-mask texture `s_l` (unsigned) on the multipass side; the product
/// structure is the paper's: each light's n-term lighting is repeated per light.
fn lights_times_brdf(n: usize, k: usize) -> String {
    let mut s = String::from("shader combo\n");
    for l in 0..k {
        for i in 0..n {
            s += &format!(
                "  texture g{l}_{i} {}\n  texture h{l}_{i} {}\n  modulate\n",
                2 * l,
                2 * l + 1
            );
            if i > 0 {
                s += "  add\n";
            }
        }
        s += &format!(
            "  texture s{l} {}\n  modulate\n  lighting {l}\n  modulate\n",
            8 + l
        );
        if l > 0 {
            s += "  add\n";
        }
    }
    s += "  constant1 0.5\n  shift 2\n  modulate\nend\n";
    s
}

#[test]
fn passes_multiply_lighting_by_shadow_terms() {
    let t8 = Target::multitexture_1999();
    let tf = Target::multitexture_float();
    let machine = texshade_compiler::machine::Machine::default();
    println!("passes: 8-bit multipass / float multipass / single-pass VLIW (n-term BRDF x k lights with shadows)");
    print!("{:<8}", "");
    for k in 1..=4 {
        print!("{:>16}", format!("k = {k}"));
    }
    println!();
    for n in 1..=5 {
        print!("{:<8}", format!("brdf{n}"));
        for k in 1..=4 {
            let src = lights_times_brdf(n, k);
            let program = front::parse(&src, &Limits::default()).expect("parses").0;
            let assume = Assumptions {
                signed_textures: (0..k)
                    .flat_map(|l| {
                        (1..n).flat_map(move |i| [format!("g{l}_{i}"), format!("h{l}_{i}")])
                    })
                    .collect(),
            };
            let p8 = multipass::plan_program(&program, &t8, &assume).expect("8-bit plan");
            let pf = multipass::plan_program(&program, &tf, &assume).expect("float plan");
            let single: u32 = texshade_compiler::compile(&program, &machine)
                .map(|c| c.schedules.iter().map(|s| s.passes).sum())
                .unwrap_or(0);
            let (a, b) = (p8.stats().passes, pf.stats().passes);
            print!("{:>16}", format!("{a} / {b} / {single}"));
            // Each light needs its n terms (n geometry passes at least) again: about n x k.
            assert!(pf.stats().geometry_passes as usize >= n * k, "n={n} k={k}");
            assert!(a >= b);
            // The float plan must still be exact.
            let err = max_error(&program, &pf, &assume.signed_textures, 200);
            assert_eq!(err, 0.0, "n={n} k={k}");
        }
        println!();
    }
}

fn plan_src(src: &str, target: &Target) -> Result<Plan, String> {
    let program = front::parse(src, &Limits::default())
        .map_err(|_| "parse".to_string())?
        .0;
    multipass::plan_program(&program, target, &Assumptions::default()).map_err(|e| e.reason)
}

#[test]
fn ops_the_combiners_lack_are_refused_by_name() {
    let t = Target::multitexture_1999();
    for (op, body) in [
        ("min", "texture a 0\n texture b 1\n min"),
        ("max", "texture a 0\n texture b 1\n max"),
        ("dot3", "texture a 0\n texture b 1\n dot3"),
        ("lt", "texture a 0\n texture b 1\n lt"),
        ("select", "texture a 0\n texture b 1\n texture c 2\n select"),
        ("abs", "texture a 0\n abs"),
        ("swizzle", "texture a 0\n swizzle aaaa"),
    ] {
        let err = plan_src(&format!("shader s\n {body}\nend\n"), &t).unwrap_err();
        assert!(err.contains(&format!("`{op}`")), "{op}: {err}");
    }
    let shadow = std::fs::read_to_string(format!(
        "{}/../tests/shaders/shadow1.tsh",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("shader file");
    let err = plan_src(&shadow, &t).unwrap_err();
    assert!(err.contains("depth comparison `le`"), "{err}");
}

#[test]
fn every_pass_fits_and_reads_only_written_buffers() {
    for target in [Target::multitexture_1999(), Target::multitexture_float()] {
        for name in SHADERS {
            let (_, plan, _) = plan_for(name, &target);
            let mut written = vec![false; plan.buffers as usize];
            for p in &plan.passes {
                assert!(p.expr.fits(&target), "{name}: {p:?}");
                for b in p.expr.buffers() {
                    assert!(written[b as usize], "{name}: buf{b} read before written");
                }
                if p.blend.is_some() {
                    assert!(
                        written[p.dest as usize],
                        "{name}: blend into an empty buffer"
                    );
                }
                written[p.dest as usize] = true;
            }
            assert!(written[plan.output as usize]);
        }
    }
}

#[test]
fn targets_without_expand_plan_within_the_error_bound_or_refuse() {
    for (narrow, name) in [
        (
            "combiner_stages = 1\nexpand_mapping = false",
            "one stage, no expand",
        ),
        ("expand_mapping = false", "no expand"),
    ]
    .map(|(t, n)| (Target::from_toml(t).unwrap(), n))
    .iter()
    .flat_map(|(t, n)| SHADERS.map(|s| (t.clone(), (*n, s))))
    {
        let (label, name) = name;
        let program = load(name);
        let assume = Assumptions {
            signed_textures: signed_for(name),
        };
        // Never a panic: a plan that fits, or a reason.
        match multipass::plan_program(&program, &narrow, &assume) {
            Ok(plan) => {
                assert!(plan.passes.iter().all(|p| p.expr.fits(&narrow)));
                let err = max_error(&program, &plan, &assume.signed_textures, 500);
                println!(
                    "{label}: {name}: {} passes, 8-bit error {err:.6}",
                    plan.passes.len()
                );
                assert!(err <= error_bound(&plan), "{name}: {err}");
            }
            Err(e) => {
                println!("{label}: {name}: refused: {}", e.reason);
                assert!(!e.reason.is_empty())
            }
        }
    }
}

/// A random stack program from a list of choices, always keeping the stack valid.
fn random_program(choices: &[(u8, u8)]) -> String {
    let mut s = String::from("shader r\n");
    let mut depth = 0usize;
    for &(c, arg) in choices {
        let leaf = match arg % 6 {
            0 => format!("texture t{} {}", arg % 4, arg % 3),
            1 => format!("lighting {}", arg % 2),
            2 => format!("constant1 {}", (arg as f32 / 255.0 * 2.0 - 1.0)),
            3 => "color".to_string(),
            4 => format!("texture t{} 0", arg % 5),
            _ => format!("texture t{} 1", arg % 3),
        };
        let op = match c % 9 {
            0 | 1 => None,
            2 => Some(("add", 2)),
            3 => Some(("sub", 2)),
            4 => Some(("modulate", 2)),
            5 => Some(("mad", 3)),
            6 => Some(("lerp", 3)),
            7 => Some(("negate", 1)),
            _ => Some(("complement", 1)),
        };
        match op {
            Some((name, n)) if depth >= n => {
                s += &format!("  shift {}\n  {name}\n", (arg % 5) as i32 - 1);
                depth -= n - 1;
            }
            _ if depth < 6 => {
                s += &format!("  {leaf}\n");
                depth += 1;
            }
            _ => {}
        }
    }
    if depth == 0 {
        s += "  color\n";
        depth = 1;
    }
    for _ in 1..depth {
        s += "  shift 0\n  add\n";
    }
    s + "end\n"
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
    /// Whatever random combiner-only program plans on the float target runs bit for bit
    /// as the naive interpreter; the 8-bit plan never panics and stays in [0, 1].
    #[test]
    fn random_plans_match_highp(
        choices in proptest::collection::vec((0u8..255, 0u8..255), 1..24),
        seed in 1u64..u64::MAX,
    ) {
        let src = random_program(&choices);
        let program = front::parse(&src, &Limits::default()).expect("generated program parses").0;
        let assume = Assumptions { signed_textures: vec!["t1".into(), "t3".into()] };
        let mut rng = Rng(seed);
        if let Ok(plan) = multipass::plan_program(&program, &Target::multitexture_float(), &assume) {
            for _ in 0..16 {
                let inp = inputs(&program, &assume.signed_textures, &mut rng);
                let want = texshade_vm::run(&program, &inp).expect("runs");
                proptest::prop_assert_eq!(want.to_bits(), exec::run(&plan, &inp).to_bits(), "{}", src);
            }
        }
        if let Ok(plan) = multipass::plan_program(&program, &Target::multitexture_1999(), &assume) {
            let inp = inputs(&program, &assume.signed_textures, &mut rng);
            let got = exec::run(&plan, &inp);
            proptest::prop_assert!(got.0.iter().all(|c| (0.0..=1.0).contains(c)));
        }
    }
}

#[test]
fn long_chains_plan_without_overflowing_a_test_thread() {
    let mut src = String::from("shader s\n texture a 0\n");
    for i in 0..1200 {
        src += if i % 2 == 0 {
            " texture b 1\n add\n"
        } else {
            " color\n modulate\n"
        };
    }
    src += "end\n";
    for target in [Target::multitexture_1999(), Target::multitexture_float()] {
        match plan_src(&src, &target) {
            Ok(plan) => assert!(plan.passes.len() >= 600),
            Err(e) => assert!(e.contains("DAG nodes"), "{e}"),
        }
    }
}

/// A term scaled by 2^-6 (as the generated BRDF shaders scale small terms): the op
/// carries one step of the shift and screen-aligned passes of `replace` stages the rest,
/// exact on float.
#[test]
fn shifts_longer_than_a_pass_split_into_screen_passes() {
    let src = "shader s\n  texture g 0\n  texture h 1\n  shift -6\n  modulate\n  \
               texture g2 0\n  texture h2 1\n  shift 3\n  modulate\n  shift 0\n  add\n  \
               lighting 0\n  modulate\nend\n";
    let program = front::parse(src, &Limits::default()).expect("parses").0;
    for target in [Target::multitexture_float(), Target::multitexture_1999()] {
        let plan =
            multipass::plan_program(&program, &target, &Assumptions::default()).expect("plans");
        let st = plan.stats();
        // -6 = -1 (with the modulate) -1 (same pass) then -2 and -2 in two quads.
        assert!(st.passes > st.geometry_passes, "{st:?}");
        if target.buffer_format == texshade_compiler::multipass::target::BufferFormat::Float32 {
            assert_eq!(max_error(&program, &plan, &[], 2000), 0.0);
        }
    }
}
