//! The compiled bytecode on the batched VM against the naive interpreter, bit for bit,
//! over the whole shader corpus.

use std::path::Path;

use texshade::compiler::front;
use texshade::compiler::machine::Machine;
use texshade::compiler::{compile, CompileError};
use texshade::vm::exec::Vm;
use texshade::vm::{run, ConstantInputs, Limits, Program};

fn corpus() -> Vec<(String, Program)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/shaders");
    let mut out = Vec::new();
    let mut entries: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let path = e.path();
        let src = std::fs::read_to_string(&path).unwrap();
        let (program, _) = front::parse(&src, &Limits::default())
            .unwrap_or_else(|d| panic!("{}: {}", path.display(), d[0].message));
        out.push((
            path.file_name().unwrap().to_string_lossy().into_owned(),
            program,
        ));
    }
    out
}

/// A small deterministic generator (xorshift) so failures reproduce.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        // Values in [-1.5, 1.5): some outside the clamp range.
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 3.0 - 1.5
    }
    fn vec4(&mut self) -> [f32; 4] {
        [self.next(), self.next(), self.next(), self.next()]
    }
}

fn random_inputs(program: &Program, rng: &mut Rng) -> ConstantInputs {
    ConstantInputs {
        textures: (0..program.textures.len()).map(|_| rng.vec4()).collect(),
        coord_sets: (0..16).map(|_| rng.vec4()).collect(),
        lights: (0..8).map(|_| rng.vec4()).collect(),
        color: rng.vec4(),
        params: (0..program.params.len()).map(|_| rng.vec4()).collect(),
    }
}

#[test]
fn vm_matches_the_interpreter_on_the_corpus() {
    let machine = Machine::default();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    for (name, program) in corpus() {
        let compiled = match compile(&program, &machine) {
            Ok(c) => c,
            Err(CompileError::Schedule { .. }) => continue,
            Err(e) => panic!("{name}: {e}"),
        };
        let vm = Vm::new(&compiled.bytecode);
        for _ in 0..32 {
            let inputs = random_inputs(&program, &mut rng);
            let want = run(&program, &inputs).unwrap();
            let mut out = [[0.0f32; 4]; 3];
            vm.run(&inputs, 0..3, &mut out);
            for px in out {
                assert_eq!(
                    px.map(f32::to_bits),
                    want.to_bits(),
                    "{name}: vm {px:?} naive {:?}",
                    want.0
                );
            }
        }
    }
}

#[test]
fn every_corpus_shader_compiles_on_the_default_machine_or_says_why() {
    let machine = Machine::default();
    for (name, program) in corpus() {
        match compile(&program, &machine) {
            Ok(c) => {
                let s = &c.schedules[c.scalar.output];
                eprintln!(
                    "{name}: ii {} (bound {}) length {} (bound {}) registers {} used {}",
                    s.ii,
                    s.ii_lower_bound,
                    s.length,
                    s.length_lower_bound,
                    s.registers,
                    s.registers_used
                );
            }
            Err(e) => {
                let msg = e.to_string();
                eprintln!("{name}: {msg}");
                assert!(matches!(e, CompileError::Schedule { .. }), "{name}: {msg}");
            }
        }
    }
}
