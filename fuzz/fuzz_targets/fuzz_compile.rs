//! The whole compiler on arbitrary text: parse, check, lower, schedule, verify, emit.
//! Whatever compiles must run on the VM bit for bit as on the naive interpreter.
#![no_main]

use libfuzzer_sys::fuzz_target;
use texshade_compiler::machine::Machine;
use texshade_compiler::{compile, front};
use texshade_vm::Limits;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let src = String::from_utf8_lossy(data);
    let Ok((program, _)) = front::parse(&src, &Limits::default()) else {
        return;
    };
    let Ok(compiled) = compile(&program, &Machine::default()) else {
        return;
    };
    common::assert_vm_matches_naive(&program, &compiled.bytecode, 1, &program);
});
