//! Arbitrary text as a VLIW machine description through `Machine::from_toml`. Must hold:
//! no panic; what loads serialises back to TOML that loads as the same machine; and on
//! it a few corpus shaders compile (or are refused with a scheduling error: a small
//! machine may not fit them), never with a schedule the verifier rejects, and what
//! compiles runs on the batched VM bit for bit as on the naive interpreter.
#![no_main]

use libfuzzer_sys::fuzz_target;
use texshade_compiler::compile::CompileError;
use texshade_compiler::machine::Machine;
use texshade_compiler::{compile, front};
use texshade_vm::Limits;

#[path = "common.rs"]
mod common;

const SHADERS: &[&str] = &[
    include_str!("../../tests/shaders/eq7.tsh"),
    include_str!("../../tests/shaders/fig2.tsh"),
    include_str!("../../tests/shaders/glossy.tsh"),
    include_str!("../../tests/shaders/shadow1.tsh"),
];

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(machine) = Machine::from_toml(&text) else {
        return;
    };
    let _ = machine.to_string();
    let written = toml::to_string(&machine).expect("a machine serialises");
    assert_eq!(
        Machine::from_toml(&written).as_ref(),
        Ok(&machine),
        "{written}"
    );
    for src in SHADERS {
        let (program, _) = front::parse(src, &Limits::default()).expect("corpus shader");
        let compiled = match compile(&program, &machine) {
            Ok(c) => c,
            Err(e @ CompileError::Invalid { .. }) => panic!("{e}\non {machine}"),
            Err(_) => continue,
        };
        common::assert_vm_matches_naive(
            &program,
            &compiled.bytecode,
            3,
            &format_args!("on {machine}"),
        );
    }
});
