//! The whole compiler on arbitrary text: parse, check, lower, schedule, verify, emit.
//! Whatever compiles must run on the VM bit for bit as on the naive interpreter.
#![no_main]

use libfuzzer_sys::fuzz_target;
use texshade_compiler::machine::Machine;
use texshade_compiler::{compile, front};
use texshade_vm::exec::Vm;
use texshade_vm::{run, ConstantInputs, Limits};

fuzz_target!(|data: &[u8]| {
    let src = String::from_utf8_lossy(data);
    let Ok((program, _)) = front::parse(&src, &Limits::default()) else {
        return;
    };
    let Ok(compiled) = compile(&program, &Machine::default()) else {
        return;
    };
    let inputs = ConstantInputs {
        textures: vec![[0.5, -0.25, 1.0, 0.75]; program.textures.len()],
        coord_sets: vec![[0.25, 0.5, 0.75, 1.0]; 8],
        lights: vec![[1.0, 0.5, 0.25, 1.0]; 4],
        color: [0.1, 0.2, 0.3, 0.4],
        params: vec![[0.9, -0.9, 0.0, 1.0]; program.params.len()],
    };
    let want = run(&program, &inputs).expect("a checked program runs");
    let mut out = [[0.0f32; 4]; 1];
    Vm::new(&compiled.bytecode).run(&inputs, 0..1, &mut out);
    assert_eq!(out[0].map(f32::to_bits), want.to_bits(), "{program}");
});
