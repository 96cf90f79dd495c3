//! Schedules with copies (scheduled `mov`s, duplicated preloads) run on the VM exactly
//! like the naive interpreter: the corpus on machines where bank clashes and long
//! lifetimes make the scheduler add them.

use std::path::Path;

use texshade::compiler::front;
use texshade::compiler::machine::Machine;
use texshade::compiler::sched::COPY;
use texshade::compiler::{compile, CompileError};
use texshade::vm::exec::Vm;
use texshade::vm::{run, ConstantInputs, Limits, Program};

fn corpus() -> Vec<(String, Program)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/shaders");
    let mut entries: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
    entries.sort_by_key(|e| e.path());
    entries
        .into_iter()
        .filter(|e| e.path().extension().is_some_and(|x| x == "tsh"))
        .map(|e| {
            let src = std::fs::read_to_string(e.path()).unwrap();
            let (program, _) = front::parse(&src, &Limits::default()).unwrap();
            (e.file_name().to_string_lossy().into_owned(), program)
        })
        .collect()
}

/// xorshift, values in [-1.5, 1.5).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 3.0 - 1.5
    }
    fn vec4(&mut self) -> [f32; 4] {
        [self.next(), self.next(), self.next(), self.next()]
    }
}

fn inputs(program: &Program, rng: &mut Rng) -> ConstantInputs {
    ConstantInputs {
        textures: (0..program.textures.len()).map(|_| rng.vec4()).collect(),
        coord_sets: (0..16).map(|_| rng.vec4()).collect(),
        lights: (0..8).map(|_| rng.vec4()).collect(),
        color: rng.vec4(),
        params: (0..program.params.len()).map(|_| rng.vec4()).collect(),
    }
}

/// Compile the corpus on `machine`, run every compiled shader on the VM against the
/// interpreter; returns how many schedules contain copies.
fn check(machine: &Machine) -> usize {
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    let mut with_copies = 0;
    for (name, program) in corpus() {
        let compiled = match compile(&program, machine) {
            Ok(c) => c,
            Err(CompileError::Schedule { .. }) => continue,
            Err(e) => panic!("{name} on {}: {e}", machine.name),
        };
        let copies = compiled
            .schedules
            .iter()
            .flat_map(|s| s.bundles.iter().flat_map(|b| &b.ops))
            .filter(|o| o.node == COPY)
            .count();
        let dups = compiled.schedules.iter().any(|s| {
            s.preloads
                .iter()
                .enumerate()
                .any(|(i, p)| s.preloads[..i].iter().any(|q| q.value == p.value))
        });
        if copies > 0 || dups {
            with_copies += 1;
        }
        let vm = Vm::new(&compiled.bytecode);
        for _ in 0..16 {
            let inp = inputs(&program, &mut rng);
            let want = run(&program, &inp).unwrap();
            let mut out = [[0.0f32; 4]; 3];
            vm.run(&inp, 0..3, &mut out);
            for px in out {
                assert_eq!(
                    px.map(f32::to_bits),
                    want.to_bits(),
                    "{name} on {}: vm {px:?} naive {:?}",
                    machine.name,
                    want.0
                );
            }
        }
    }
    with_copies
}

#[test]
fn four_banks_with_copies_match_the_interpreter() {
    let m = Machine::from_toml("name = \"4-bank\"\nregister_banks = 4\nregisters_per_bank = 16")
        .unwrap();
    assert!(check(&m) > 0, "no schedule on 4 banks used a copy");
}

#[test]
fn default_machine_with_copies_matches_the_interpreter() {
    // stress-chain's input outlives II: its lifetime is split by copies.
    assert!(check(&Machine::default()) > 0);
}
