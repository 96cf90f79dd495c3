//! Modulo variable expansion end to end (issue 16, item 5): a value that outlives II gets
//! a register per copy of an unrolled kernel, so II is not raised for its lifetime. The
//! compiler's schedule verifies with fragment `f` on copy `f mod k` (`verify`), the
//! cycle-by-cycle model of one processing element computes what the stage computes
//! (`simulate`), the bytecode carries every copy's registers (version 2, bytes and text
//! round trip) and the VM running any copy agrees with the naive interpreter bit for bit.

mod support;

use std::path::Path;

use std::cell::Cell;

use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use support::{inputs, ProcInputs};
use texshade::compiler::machine::Machine;
use texshade::compiler::scalar::ScalarStage;
use texshade::compiler::sched::schedule_without_expansion;
use texshade::compiler::verify::{simulate, verify};
use texshade::compiler::{compile, front, Compiled};
use texshade::vm::bytecode::{decode, encode, text, VERSION, VERSION_EXPANDED};
use texshade::vm::exec::Vm;
use texshade::vm::{run, Limits, ParamId, Program};

/// The default machine with two read ports per bank: the read ports no longer bind
/// stress-chain, its `b`'s lifetime does.
fn two_read_ports() -> Machine {
    Machine::from_toml("name = \"2 read ports\"\nread_ports = 2").unwrap()
}

fn parse(src: &str) -> Program {
    front::parse(src, &Limits::default()).unwrap().0
}

fn stress_chain() -> Program {
    parse(&std::fs::read_to_string("tests/shaders/stress-chain.tsh").unwrap())
}

fn params(p: ParamId) -> [f32; 4] {
    [0.1 * f32::from(p.0 as u8), 0.5, -0.25, 1.0]
}

/// Input values of fragment `f` for a stage: each input and component different.
fn stage_inputs(stage: &ScalarStage, f: usize) -> Vec<[f32; 4]> {
    (0..stage.inputs.len())
        .map(|i| [0, 1, 2, 3].map(|c| ((f * 7 + i * 5 + c * 3) % 23) as f32 / 11.0 - 1.0))
        .collect()
}

/// Every schedule verifies, and `simulate` (fragment `f` on copy `f mod k`, several
/// fragments in flight) gives each fragment what `eval` gives it, bit for bit.
fn check_schedules(c: &Compiled, m: &Machine) {
    for (stage, s) in c.scalar.stages.iter().zip(&c.schedules) {
        verify(stage, m, s).unwrap_or_else(|v| panic!("{v}\n{}", s.text()));
        let frags: Vec<Vec<[f32; 4]>> = (0..3 * s.unroll() as usize + 3)
            .map(|f| stage_inputs(stage, f))
            .collect();
        let got = simulate(stage, s, &frags, &params);
        for (f, inputs) in frags.iter().enumerate() {
            let want = stage.eval(inputs, &params);
            let bits = |v: &[[f32; 4]]| {
                v.iter()
                    .flat_map(|x| x.map(f32::to_bits))
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&got[f]), bits(&want), "{} fragment {f}", stage.name);
        }
    }
}

/// The bytecode round trips through bytes and text, and the VM on copy `f mod k` of it
/// shades fragment `f` as the naive interpreter does, for every copy.
fn check_bytecode(program: &Program, c: &Compiled, inputs: &ProcInputs, fragments: usize) {
    let bc = &c.bytecode;
    let bytes = encode(bc);
    let back = decode(&bytes).unwrap();
    assert_eq!(&back, bc);
    assert_eq!(encode(&back), bytes);
    let asm = text::disassemble(bc);
    assert_eq!(&text::assemble(&asm).unwrap(), bc, "{asm}");
    let k = bc.unroll();
    let vms: Vec<Vm> = (0..k).map(|j| Vm::new(&bc.copy(j))).collect();
    for f in 0..fragments {
        let want = run(program, &inputs.at(f)).unwrap().to_bits();
        let mut out = [[0f32; 4]; 1];
        vms[f % k].run(inputs, f..f + 1, &mut out).unwrap();
        assert_eq!(
            out[0].map(f32::to_bits),
            want,
            "fragment {f} on copy {}",
            f % k
        );
    }
}

#[test]
fn stress_chain_expands_to_its_bounds_on_two_read_ports() {
    let m = two_read_ports();
    let program = stress_chain();
    let c = compile(&program, &m).unwrap();
    let s = &c.schedules[0];
    // Before expansion (`TEXSHADE_MVE=0`): II 43, length 129 (copies split `b`'s
    // lifetime and take issue slots). With it: both at their bounds.
    assert_eq!((s.ii, s.ii_lower_bound), (40, 40), "{}", s.text());
    assert_eq!((s.length, s.length_lower_bound), (126, 126));
    assert_eq!(s.unroll(), 3);
    assert!(s.registers_used <= m.registers());
    check_schedules(&c, &m);
    assert_eq!(c.bytecode.version(), VERSION_EXPANDED);
    assert_eq!(c.bytecode.stages[0].unroll(), 3);
    let inputs = inputs()
        .new_tree(&mut TestRunner::deterministic())
        .unwrap()
        .current();
    check_bytecode(&program, &c, &inputs, 12);
}

#[test]
fn the_expanded_text_forms_are_golden() {
    let c = compile(&stress_chain(), &two_read_ports()).unwrap();
    let dir = Path::new("tests/mve");
    texshade_golden::assert_text(
        &dir.join("stress-chain.2-read-ports.schedule"),
        &c.schedules[0].text(),
    );
    texshade_golden::assert_text(
        &dir.join("stress-chain.2-read-ports.bytecode"),
        &text::disassemble(&c.bytecode),
    );
}

#[test]
fn programs_without_expansion_stay_version_1() {
    // The default machine: stress-chain's II is raised (expansion refused, and said so);
    // the bytecode is the version-1 format, as before.
    let c = compile(&stress_chain(), &Machine::default()).unwrap();
    let s = &c.schedules[0];
    assert_eq!(s.unroll(), 1);
    assert!(s.expansion_refused.is_some(), "{}", s.text());
    assert!(s.text().contains("modulo variable expansion refused"));
    assert_eq!(c.bytecode.version(), VERSION);
    assert_eq!(encode(&c.bytecode)[4..6], VERSION.to_le_bytes());
    assert!(text::disassemble(&c.bytecode).starts_with("texshade bytecode 1\n"));
}

#[test]
fn corrupt_copies_are_decode_errors() {
    let c = compile(&stress_chain(), &two_read_ports()).unwrap();
    let bytes = encode(&c.bytecode);
    // Every truncation fails; a register byte out of range in the last copy fails.
    for n in (0..bytes.len()).step_by(7) {
        assert!(decode(&bytes[..n]).is_err());
    }
    let mut bad = bytes.clone();
    let at = bytes.len() - 4;
    bad[at] = 200;
    assert!(decode(&bad).unwrap_err().reason.contains("register"));
    // A copy line out of order, or one missing, is an assembler error with its line.
    let asm = text::disassemble(&c.bytecode);
    let missing: String = asm
        .lines()
        .filter(|l| !l.starts_with("  copy 2 result"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(text::assemble(&missing)
        .unwrap_err()
        .reason
        .contains("incomplete"));
    let skipped = asm.replace("  copy 1 ", "  copy 3 ");
    assert!(text::assemble(&skipped).is_err());
}

/// A chain of `ops.len()` steps on a running value, each reading the same sample `b`
/// (so that `b` lives as long as the chain) and a constant: stress-chain's shape with
/// random ops and lengths.
fn chain(ops: &[(u8, u8)]) -> String {
    let mut s = String::from("shader chain\n  texture a 0\n");
    for &(op, c) in ops {
        let k = f32::from(c) / 16.0 - 0.5;
        match op % 4 {
            0 => s.push_str(&format!("  constant1 {k}\n  texture b 1\n  mad\n")),
            1 => s.push_str("  texture b 1\n  add\n"),
            2 => s.push_str(&format!("  texture b 1\n  constant1 {k}\n  lerp\n")),
            _ => s.push_str(&format!(
                "  texture b 1\n  modulate\n  constant1 {k}\n  add\n"
            )),
        }
    }
    s.push_str("end\n");
    s
}

#[test]
fn random_chains_expand_verify_and_run_every_copy() {
    let machines = [
        two_read_ports(),
        Machine::default(),
        Machine::from_toml("name = \"2 slots\"\nissue_slots = 2").unwrap(),
    ];
    let (expanded, cases, lower) = (Cell::new(0), Cell::new(0), Cell::new(0));
    let strategy = (prop::collection::vec((0u8..4, 0u8..32), 6..24), inputs());
    // A fixed seed: the counts asserted below are of these cases.
    let mut runner = TestRunner::new_with_rng(
        Config::with_cases(24),
        TestRng::deterministic_rng(RngAlgorithm::ChaCha),
    );
    runner
        .run(&strategy, |(ops, inputs)| {
            let program = parse(&chain(&ops));
            for m in &machines {
                let c = compile(&program, m).map_err(|e| TestCaseError::fail(e.to_string()))?;
                cases.set(cases.get() + 1);
                if c.schedules.iter().any(|s| s.unroll() > 1) {
                    expanded.set(expanded.get() + 1);
                }
                check_schedules(&c, m);
                check_bytecode(&program, &c, &inputs, 2 * c.bytecode.unroll() + 3);
                // Never a higher II than without expansion; often a lower one.
                for (stage, s) in c.scalar.stages.iter().zip(&c.schedules) {
                    match schedule_without_expansion(stage, m) {
                        Ok(before) => {
                            prop_assert!(
                                s.ii <= before.ii,
                                "{} on {}: II {} > {}",
                                stage.name,
                                m.name,
                                s.ii,
                                before.ii
                            );
                            if s.ii < before.ii {
                                lower.set(lower.get() + 1);
                            }
                        }
                        Err(_) => lower.set(lower.get() + 1),
                    }
                }
            }
            Ok(())
        })
        .unwrap();
    // Not vacuous: most chains are long enough to need expansion somewhere.
    let (expanded, cases, lower) = (expanded.get(), cases.get(), lower.get());
    eprintln!("{expanded} of {cases} compilations expanded, {lower} stages at a lower II");
    assert!(expanded * 4 >= cases, "{expanded} of {cases} expanded");
    assert!(lower * 4 >= cases, "{lower} of {cases} at a lower II");
}

/// Over the corpus: no stage's II is higher with expansion than without, on the machines
/// where it changes something; on the default machine every schedule is the one without
/// expansion (so the bytecode of every corpus shader is unchanged).
#[test]
fn no_corpus_stage_gets_a_higher_ii() {
    let machines = [
        Machine::default(),
        Machine::from_toml("name = \"bus 2\"\ninput_bus = 2\noutput_bus = 2").unwrap(),
        two_read_ports(),
        Machine::from_toml(
            "name = \"narrow\"\nissue_slots = 2\nregister_banks = 6\nregisters_per_bank = 12\n\
             processing_elements = 2\n[latency]\nmultiply = 3\nmultiply_add = 4",
        )
        .unwrap(),
    ];
    let mut paths: Vec<_> = std::fs::read_dir("tests/shaders")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "tsh"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 20);
    let mut lower = 0;
    for path in &paths {
        let program = parse(&std::fs::read_to_string(path).unwrap());
        for m in &machines {
            let Ok(c) = compile(&program, m) else {
                continue;
            };
            for (stage, s) in c.scalar.stages.iter().zip(&c.schedules) {
                let what = format!("{} {} on {}", path.display(), stage.name, m.name);
                let before = schedule_without_expansion(stage, m).unwrap();
                assert!(s.ii <= before.ii, "{what}: II {} > {}", s.ii, before.ii);
                lower += usize::from(s.ii < before.ii);
                if m.name == "default" {
                    assert_eq!(s.unroll(), 1, "{what}");
                    assert_eq!(
                        (&s.bundles, &s.arrivals, &s.outputs, s.ii, s.length),
                        (
                            &before.bundles,
                            &before.arrivals,
                            &before.outputs,
                            before.ii,
                            before.length
                        ),
                        "{what}"
                    );
                }
            }
        }
    }
    // bump-reflect, stress-wide (bus 2), stress-chain (2 read ports), fig2, stress-live,
    // stress-twice... (narrow): see docs/mve.md.
    assert!(lower >= 6, "{lower} stages at a lower II");
}
