//! The multipass fallback against the naive interpreter (paper sections 6.4 and 2.2).
//!
//! Float multipass equals highp bit for bit on every shader here: each combiner stage is
//! one vm op, a shift beyond one stage's scale is split exactly, `mad` splits exactly, and
//! f32 buffers store exactly. The 8-bit target's error comes from storing intermediate
//! results in 8-bit buffers: each write rounds to the nearest of 255 steps (1/510 at most),
//! a signed value stored biased has steps of 2/255 (error up to 1/255: the bit biasing
//! costs), and later ops (the final x4 / x8 scales) amplify what was lost.

use texshade_compiler::front;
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
    println!("{:<6} {:>10} {:>10} {:>10}", "", "8b / f32", "8b / f32", "8b / f32");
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
            format!("{} / {}", s8.buffer_bytes_per_pixel, sf.buffer_bytes_per_pixel),
        );
        assert_eq!(ef, 0.0, "{name}: float multipass is exact");
        assert!(e8 <= 0.25, "{name}: 8-bit error {e8}");
    }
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
