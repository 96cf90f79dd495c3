//! What the compiling fuzz targets (`fuzz_compile`, `fuzz_machine`) check of every
//! program that compiles: on the same fixed inputs, each of `lanes` VM lanes gives the
//! naive interpreter's bits.

use std::fmt::Display;

use texshade_vm::bytecode::Bytecode;
use texshade_vm::exec::Vm;
use texshade_vm::{run, ConstantInputs, Program};

/// Panics (a fuzz finding) unless the VM running `bytecode` over `lanes` fragments agrees
/// bit for bit with `vm::run` on `program`; `context` names the case in the message.
pub fn assert_vm_matches_naive(
    program: &Program,
    bytecode: &Bytecode,
    lanes: usize,
    context: &dyn Display,
) {
    let inputs = ConstantInputs {
        textures: vec![[0.5, -0.25, 1.0, 0.75]; program.textures.len()],
        coord_sets: vec![[0.25, 0.5, 0.75, 1.0]; 8],
        lights: vec![[1.0, 0.5, 0.25, 1.0]; 4],
        color: [0.1, 0.2, 0.3, 0.4],
        params: vec![[0.9, -0.9, 0.0, 1.0]; program.params.len()],
    };
    let want = run(program, &inputs).expect("a checked program runs");
    let mut out = vec![[0.0f32; 4]; lanes];
    Vm::new(bytecode)
        .run(&inputs, 0..lanes, &mut out)
        .expect("the output has room");
    for lane in out {
        assert_eq!(lane.map(f32::to_bits), want.to_bits(), "{context}");
    }
}
