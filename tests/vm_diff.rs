//! The compiled bytecode on the batched VM against the naive interpreter, bit for bit,
//! over the whole shader corpus.

mod support;

use support::{assert_vm_matches_naive, corpus, Rng};
use texshade::compiler::machine::Machine;
use texshade::compiler::{compile, CompileError};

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
        assert_vm_matches_naive(&name, &program, &compiled.bytecode, &mut rng, 32);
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
