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
use texshade_vm::exec::Vm;
use texshade_vm::{run, ConstantInputs, Limits};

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
        let inputs = ConstantInputs {
            textures: vec![[0.5, -0.25, 1.0, 0.75]; program.textures.len()],
            coord_sets: vec![[0.25, 0.5, 0.75, 1.0]; 8],
            lights: vec![[1.0, 0.5, 0.25, 1.0]; 4],
            color: [0.1, 0.2, 0.3, 0.4],
            params: vec![[0.9, -0.9, 0.0, 1.0]; program.params.len()],
        };
        let want = run(&program, &inputs).expect("a checked program runs");
        let mut out = [[0.0f32; 4]; 3];
        Vm::new(&compiled.bytecode).run(&inputs, 0..3, &mut out);
        for lane in out {
            assert_eq!(lane.map(f32::to_bits), want.to_bits(), "on {machine}");
        }
    }
});
