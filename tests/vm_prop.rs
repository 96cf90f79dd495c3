//! Differential property tests of the batched VM: random valid programs (one stage, or
//! two joined by `texgen`, with every op, depths and dependent lookups) x random
//! per-fragment inputs (values outside [-1, 1], infinities, NaN), compiled for several
//! machines, run on the highp VM and compared with the naive interpreter bit for bit, on
//! every lane of full and partial batches, on one thread and on two.

mod support;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use support::{inputs, one_stage, steps, two_stages, ProcInputs};
use texshade::compiler::machine::Machine;
use texshade::compiler::{compile, CompileError};
use texshade::vm::exec::{Isa, Vm};
use texshade::vm::{run, Program};

fn machines() -> Vec<Machine> {
    let d = Machine::default();
    vec![
        d.clone(),
        Machine {
            name: "2 slots".into(),
            issue_slots: 2,
            ..d.clone()
        },
        Machine {
            name: "8 slots".into(),
            issue_slots: 8,
            ..d.clone()
        },
        Machine {
            name: "2 ports".into(),
            read_ports: 2,
            write_ports: 2,
            ..d.clone()
        },
        Machine {
            name: "bus 2".into(),
            input_bus: 2,
            ..d
        },
    ]
}

fn pools() -> &'static [rayon::ThreadPool] {
    static POOLS: OnceLock<Vec<rayon::ThreadPool>> = OnceLock::new();
    POOLS.get_or_init(|| {
        [1, 2]
            .map(|k| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(k)
                    .build()
                    .expect("a thread pool")
            })
            .into()
    })
}

/// Fragments each case shades; partial batches on both sides of the batch width.
const MOST: usize = 200;
const RUNS: &[(usize, usize)] = &[(0, 1), (0, 63), (0, 64), (0, 65), (7, 65), (0, MOST)];

static COMPILED: AtomicUsize = AtomicUsize::new(0);
static REFUSED: AtomicUsize = AtomicUsize::new(0);
static EXPANDED: AtomicUsize = AtomicUsize::new(0);

fn check(program: &Program, inputs: &ProcInputs) -> Result<(), TestCaseError> {
    let want: Vec<[u32; 4]> = (0..MOST + 7)
        .map(|i| {
            run(program, &inputs.at(i))
                .expect("checked programs run")
                .to_bits()
        })
        .collect();
    for machine in machines() {
        let compiled = match compile(program, &machine) {
            Ok(c) => c,
            Err(CompileError::Schedule { .. }) => {
                REFUSED.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            Err(e) => {
                return Err(TestCaseError::fail(format!(
                    "{}: {e}\n{program}",
                    machine.name
                )))
            }
        };
        COMPILED.fetch_add(1, Ordering::Relaxed);
        let vm = Vm::new(&compiled.bytecode);
        // Modulo variable expansion: every copy of the unrolled kernel is a whole program
        // for one fragment; the runs below use copy `run mod k` on every batch loop.
        let unroll = compiled.bytecode.unroll();
        if unroll > 1 {
            EXPANDED.fetch_add(1, Ordering::Relaxed);
        }
        let copies: Vec<Vm> = (0..unroll)
            .map(|j| Vm::new(&compiled.bytecode.copy(j)))
            .collect();
        // Every copy of the batch loop this CPU runs (portable, AVX2, AVX-512).
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            for (r, &(start, n)) in RUNS.iter().enumerate() {
                let vm = Vm::with_isa(copies[r % unroll].loaded().clone(), isa);
                let mut out = vec![[f32::NAN; 4]; n];
                vm.run(inputs, start..start + n, &mut out).unwrap();
                for (i, px) in out.iter().enumerate() {
                    prop_assert_eq!(
                        px.map(f32::to_bits),
                        want[start + i],
                        "{} {:?}: fragment {} of {}..{}: vm {:?}\n{}",
                        &machine.name,
                        isa,
                        start + i,
                        start,
                        start + n,
                        px,
                        program
                    );
                }
            }
        }
        for (k, pool) in pools().iter().enumerate() {
            let mut out = vec![[f32::NAN; 4]; MOST];
            pool.install(|| vm.run_parallel(inputs, &mut out));
            for (i, px) in out.iter().enumerate() {
                prop_assert_eq!(
                    px.map(f32::to_bits),
                    want[i],
                    "{} on {} threads: fragment {}: vm {:?}\n{}",
                    &machine.name,
                    k + 1,
                    i,
                    px,
                    program
                );
            }
        }
    }
    Ok(())
}

#[test]
fn vm_matches_the_interpreter_on_random_programs() {
    let program = prop_oneof![
        2 => steps(true, 30).prop_map(|s| one_stage(&s)),
        1 => (steps(true, 15), steps(true, 15), 0u32..3)
            .prop_map(|(a, b, set)| two_stages(&a, &b, set)),
    ];
    let mut runner = TestRunner::new(Config::with_cases(160));
    let result = runner.run(&(program, inputs()), |(p, i)| check(&p, &i));
    if let Err(e) = result {
        panic!("{e}");
    }
    let (ok, refused) = (
        COMPILED.load(Ordering::Relaxed),
        REFUSED.load(Ordering::Relaxed),
    );
    eprintln!(
        "compiled {ok}, refused by the scheduler {refused}, with modulo variable expansion {}",
        EXPANDED.load(Ordering::Relaxed)
    );
    assert!(
        ok > 4 * refused,
        "most programs should compile: {ok} vs {refused}"
    );
}
