//! The lowp (Q2.13 fixed point) engine against the highp VM: on random programs and on
//! the corpus, every component of every fragment is within the bound the compiler's
//! eligibility check computed; programs with decisions are refused, and a test shows why.
//! The speed comparison on Figure 2 is an `#[ignore]` test to run by hand:
//! `cargo test --release --test lowp -- --ignored --nocapture`.

mod support;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use support::{corpus, inputs, one_stage, steps, two_stages, ProcInputs};
use texshade::compiler::lowp::{eligible, Ineligible};
use texshade::compiler::machine::Machine;
use texshade::compiler::{compile, CompileError, Compiled};
use texshade::vm::exec::lowp::LowpVm;
use texshade::vm::exec::{BatchInputs, Vm};
use texshade::vm::{ConstantInputs, Program};

const N: usize = 200;

/// The largest |lowp - highp| over fragments `start..start + N`, per component.
fn worst_diff(c: &Compiled, inputs: &dyn BatchInputs, start: usize) -> f64 {
    let (hi, lo) = (Vm::new(&c.bytecode), LowpVm::new(&c.bytecode));
    let mut want = vec![[0.0f32; 4]; N];
    let mut got = vec![[0.0f32; 4]; N];
    hi.run(inputs, start..start + N, &mut want).unwrap();
    lo.run(inputs, start..start + N, &mut got).unwrap();
    want.iter()
        .zip(&got)
        .flat_map(|(w, g)| (0..4).map(move |k| (w[k] as f64 - g[k] as f64).abs()))
        .fold(0.0, f64::max)
}

static CHECKED: AtomicUsize = AtomicUsize::new(0);
static REFUSED: AtomicUsize = AtomicUsize::new(0);

fn check(program: &Program, inputs: &ProcInputs) -> Result<(), TestCaseError> {
    let c = match compile(program, &Machine::default()) {
        Ok(c) => c,
        Err(CompileError::Schedule { .. }) => return Ok(()),
        Err(e) => return Err(TestCaseError::fail(format!("{e}\n{program}"))),
    };
    let bound = match eligible(&c.scalar) {
        Ok(b) => b,
        Err(_) => {
            REFUSED.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
    };
    CHECKED.fetch_add(1, Ordering::Relaxed);
    for start in [0, 37] {
        let d = worst_diff(&c, inputs, start);
        prop_assert!(
            d <= bound.max_abs_error as f64,
            "diff {} > bound {}\n{}",
            d,
            bound.max_abs_error,
            program
        );
    }
    Ok(())
}

#[test]
fn lowp_is_within_its_bound_on_random_programs() {
    // No comparisons, selects or depths (they are refused); two-stage programs pass
    // coordinates through texgen (eligible via texcoord) or sample at them (refused).
    let program = prop_oneof![
        3 => steps(false, 30).prop_map(|s| one_stage(&s)),
        1 => (steps(false, 12), steps(false, 12), 0u32..3)
            .prop_map(|(a, b, set)| two_stages(&a, &b, set)),
    ];
    let mut runner = TestRunner::new(Config::with_cases(256));
    if let Err(e) = runner.run(&(program, inputs()), |(p, i)| check(&p, &i)) {
        panic!("{e}");
    }
    let (ok, refused) = (
        CHECKED.load(Ordering::Relaxed),
        REFUSED.load(Ordering::Relaxed),
    );
    eprintln!("checked {ok}, ineligible {refused}");
    assert!(
        ok > 3 * refused,
        "most continuous programs are eligible: {ok} vs {refused}"
    );
}

/// Deterministic inputs for the corpus (xorshift), with fragments varying as in the
/// property tests.
fn corpus_inputs(seed: u64) -> ProcInputs {
    let mut s = seed;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        ((s >> 40) as f32 / (1u64 << 24) as f32) * 3.0 - 1.5
    };
    let mut v4 = || [next(), next(), next(), next()];
    ProcInputs {
        textures: (0..8).map(|_| v4()).collect(),
        coord_sets: (0..8).map(|_| v4()).collect(),
        lights: (0..8).map(|_| v4()).collect(),
        color: v4(),
        params: (0..4).map(|_| v4()).collect(),
    }
}

#[test]
fn lowp_is_within_its_bound_on_the_corpus() {
    let mut eligible_count = 0;
    for (name, program) in corpus() {
        let Ok(c) = compile(&program, &Machine::default()) else {
            continue;
        };
        match eligible(&c.scalar) {
            Ok(bound) => {
                eligible_count += 1;
                let mut worst = 0.0f64;
                for seed in 1..=16u64 {
                    let inputs = corpus_inputs(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
                    worst = worst.max(worst_diff(&c, &inputs, seed as usize * 3));
                }
                eprintln!(
                    "{name}: bound {:.6} ({:.1} ulp of 2^-13), worst seen {worst:.6}",
                    bound.max_abs_error,
                    bound.max_abs_error as f64 * 8192.0
                );
                assert!(worst <= bound.max_abs_error as f64, "{name}");
            }
            Err(why) => eprintln!("{name}: not lowp: {why}"),
        }
    }
    assert!(eligible_count >= 5, "Figure 2 and the BRDFs are eligible");
}

/// Why comparisons are refused: one rounding flips `lt` from 1 to 0.
#[test]
fn a_comparison_flips_under_rounding_and_is_refused() {
    let src = "shader s\n texture a 0\n constant1 0.3\n lt\nend\n";
    let (program, _) =
        texshade::compiler::front::parse(src, &texshade::vm::Limits::default()).expect("parses");
    let c = compile(&program, &Machine::default()).expect("compiles");
    assert!(matches!(
        eligible(&c.scalar),
        Err(Ineligible::Decision { .. })
    ));
    let inputs = ConstantInputs {
        textures: vec![[0.29999; 4]],
        ..ConstantInputs::default()
    };
    let mut hi = [[0.0f32; 4]; 1];
    let mut lo = [[0.0f32; 4]; 1];
    Vm::new(&c.bytecode).run(&inputs, 0..1, &mut hi).unwrap();
    LowpVm::new(&c.bytecode)
        .run(&inputs, 0..1, &mut lo)
        .unwrap();
    assert_eq!(hi[0], [1.0; 4]);
    assert_eq!(
        lo[0], [0.0; 4],
        "0.29999 and 0.3 round to the same Q2.13 value"
    );
}

/// Nanoseconds per fragment of `hi` and of `lo`, each the best of many interleaved
/// runs over 2^16 fragments (2^20 in all per engine): the machine is shared, and the
/// minimum is the least disturbed.
fn time_both(hi: impl Fn(&mut [[f32; 4]]), lo: impl Fn(&mut [[f32; 4]])) -> (f64, f64) {
    const FRAGS: usize = 1 << 16;
    let mut out = vec![[0.0f32; 4]; FRAGS];
    let mut best = [f64::INFINITY; 2];
    for _ in 0..16 {
        for (k, f) in [&hi as &dyn Fn(&mut [[f32; 4]]), &lo]
            .into_iter()
            .enumerate()
        {
            let t = Instant::now();
            f(&mut out);
            best[k] = best[k].min(t.elapsed().as_secs_f64() * 1e9 / FRAGS as f64);
            std::hint::black_box(&out);
        }
    }
    (best[0], best[1])
}

#[test]
#[ignore = "a timing to run by hand in release"]
fn lowp_speed_on_figure_2() {
    let (_, program) = corpus()
        .into_iter()
        .find(|(n, _)| n == "fig2.tsh")
        .expect("fig2 is in the corpus");
    let c = compile(&program, &Machine::default()).expect("fig2 compiles");
    let (hi, lo) = (Vm::new(&c.bytecode), LowpVm::new(&c.bytecode));
    let constant = ConstantInputs {
        textures: vec![[0.3, 0.6, 0.9, 1.0]; 4],
        lights: vec![[0.2, 0.4, 0.6, 1.0]],
        ..ConstantInputs::default()
    };
    let procedural = corpus_inputs(7);
    let cases: [(&str, &dyn BatchInputs); 2] =
        [("constant", &constant), ("procedural", &procedural)];
    for (what, inputs) in cases {
        let (h, l) = time_both(
            |out| hi.run(inputs, 0..out.len(), out).unwrap(),
            |out| lo.run(inputs, 0..out.len(), out).unwrap(),
        );
        eprintln!(
            "fig2, {what} inputs, 1 thread: highp {h:.2} ns/fragment, lowp {l:.2} ns/fragment ({:.2}x)",
            h / l
        );
    }
}
