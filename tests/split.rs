//! Automatic splitting into passes (compiler/src/split.rs): a program that does not fit is
//! compiled as several stages joined by `texgen`, and computes bit for bit what the
//! original computes: naive(original) == naive(split) == vm(split), on the corpus's
//! stress shaders, Figure 2 and random programs (proptest, 256 cases, about 20 split).

mod support;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use support::{constant_inputs, corpus, inputs, one_stage, steps, two_stages, ProcInputs, Rng};
use texshade::compiler::compile;
use texshade::compiler::machine::Machine;
use texshade::vm::exec::Vm;
use texshade::vm::{check, run, Program};

fn shader(name: &str) -> Program {
    corpus()
        .into_iter()
        .find(|(n, _)| n.starts_with(name))
        .map(|(_, p)| p)
        .unwrap_or_else(|| panic!("{name} in the corpus"))
}

/// Compile, expect a split into at least `min_passes` passes, and compare the three ways
/// of running it on random inputs.
fn split_is_exact(name: &str, machine: &Machine, min_passes: usize) {
    let program = shader(name);
    let compiled = compile(&program, machine).unwrap_or_else(|e| panic!("{name}: {e}"));
    let split = compiled.split.as_ref().expect("the program was split");
    assert!(
        compiled.schedules.len() >= min_passes,
        "{name}: {} passes",
        compiled.schedules.len()
    );
    assert_eq!(
        split.carried.len() + program.stages.len(),
        split.program.stages.len()
    );
    check(&split.program, &machine.limits()).expect("the split program is a valid program");
    let vm = Vm::new(&compiled.bytecode);
    let mut rng = Rng(0x5EED_0F5A_1170_u64);
    for _ in 0..64 {
        let inputs = constant_inputs(&program, &mut rng);
        let want = run(&program, &inputs).unwrap().to_bits();
        let naive_split = run(&split.program, &inputs).unwrap().to_bits();
        assert_eq!(naive_split, want, "{name}: naive split vs naive original");
        let mut out = [[0.0f32; 4]; 3];
        vm.run(&inputs, 0..3, &mut out).unwrap();
        for px in out {
            assert_eq!(
                px.map(f32::to_bits),
                want,
                "{name}: vm split vs naive original"
            );
        }
    }
}

#[test]
fn too_many_live_values_split_exactly() {
    split_is_exact("stress-twice", &Machine::default(), 2);
}

#[test]
fn too_many_inputs_for_few_texture_units_split_exactly() {
    let m8 = Machine::from_toml("max_inputs_per_pass = 8").unwrap();
    split_is_exact("stress-inputs", &m8, 3);
    // Figure 2 across passes: the second cut falls inside a `shift 1` region, restored.
    // (With 2 inputs per pass it is refused: a cut carries the whole stack, and after the
    // second pass two carried entries plus the next sample are already 3 inputs.)
    let m3 = Machine::from_toml("max_inputs_per_pass = 3").unwrap();
    split_is_exact("fig2.tsh", &m3, 3);
}

#[test]
fn programs_that_fit_are_not_split() {
    let m8 = Machine::from_toml("max_inputs_per_pass = 8").unwrap();
    let c = compile(&shader("fig2.tsh"), &m8).unwrap();
    assert!(c.split.is_none());
    assert_eq!(c.schedules.len(), 1);
}

#[test]
fn a_program_no_split_can_fit_is_refused_with_the_reason() {
    let m1 = Machine::from_toml("max_inputs_per_pass = 1").unwrap();
    let e = compile(&shader("fig2.tsh"), &m1).unwrap_err().to_string();
    assert!(e.contains("at most 1 per pass"), "{e}");
    assert!(e.contains("split"), "{e}");
}

#[test]
fn the_verifier_enforces_the_input_limit() {
    use texshade::compiler::scalarise::lower;
    use texshade::compiler::sched::schedule;
    use texshade::compiler::verify::verify;
    let (scalar, _) = lower(&shader("stress-inputs")).unwrap();
    let stage = &scalar.stages[scalar.output];
    let s = schedule(stage, &Machine::default()).unwrap();
    let m8 = Machine::from_toml("max_inputs_per_pass = 8").unwrap();
    let e = verify(stage, &m8, &s).unwrap_err().to_string();
    assert!(e.contains("at most 8"), "{e}");
}

/// Random programs (every op, stack shuffles, shifts, depths, two stages joined by
/// `texgen`) on machines with 3 to 6 inputs per pass, which split most of them: whatever
/// compiles computes, on the naive interpreter and on the VM, what the original does.
#[test]
fn random_programs_split_exactly() {
    let program = prop_oneof![
        // Random code around a run of distinct samples, so most need several passes.
        2 => (steps(true, 20), steps(true, 20), 1u8..4).prop_map(|(a, b, k)| {
            use support::Step;
            let mut all = a;
            for t in 0..3 {
                all.push(Step::Texture(t, k));
                all.push(Step::Texture(t, k + 1));
                all.push(Step::Op(texshade::vm::Op::Add));
            }
            all.extend(b);
            one_stage(&all)
        }),
        1 => (steps(true, 15), steps(true, 15), 0u32..3)
            .prop_map(|(a, b, set)| two_stages(&a, &b, set)),
    ];
    let split_count = std::cell::Cell::new(0usize);
    let mut runner = TestRunner::new(Config::with_cases(256));
    let result = runner.run(&(program, inputs(), 3u32..7), |(p, i, limit)| {
        let machine = Machine::from_toml(&format!("max_inputs_per_pass = {limit}")).unwrap();
        check_split(&p, &i, &machine, &split_count)
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let split_count = split_count.get();
    eprintln!("{split_count} of 256 random programs were split");
    assert!(split_count > 0, "no random program was split");
}

fn check_split(
    program: &Program,
    inputs: &ProcInputs,
    machine: &Machine,
    split_count: &std::cell::Cell<usize>,
) -> Result<(), TestCaseError> {
    let Ok(compiled) = compile(program, machine) else {
        return Ok(());
    };
    let Some(split) = &compiled.split else {
        return Ok(());
    };
    split_count.set(split_count.get() + 1);
    prop_assert!(check(&split.program, &machine.limits()).is_ok());
    let vm = Vm::new(&compiled.bytecode);
    let n = 8;
    let mut out = vec![[f32::NAN; 4]; n];
    vm.run(inputs, 0..n, &mut out).unwrap();
    for (f, px) in out.iter().enumerate() {
        let want = run(program, &inputs.at(f))
            .expect("checked programs run")
            .to_bits();
        let naive_split = run(&split.program, &inputs.at(f))
            .expect("split runs")
            .to_bits();
        prop_assert_eq!(
            naive_split,
            want,
            "naive split, fragment {}\n{}",
            f,
            program
        );
        prop_assert_eq!(
            px.map(f32::to_bits),
            want,
            "vm split, fragment {}\n{}",
            f,
            program
        );
    }
    Ok(())
}
