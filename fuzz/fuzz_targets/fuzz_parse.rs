//! The whole front end (form detection, parsing, static checks) on arbitrary text; a
//! program that passes the checks must run on the naive interpreter without error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use texshade_compiler::front::{self, render};
use texshade_vm::{run, ConstantInputs, Limits};

fuzz_target!(|data: &[u8]| {
    let src = String::from_utf8_lossy(data);
    match front::parse(&src, &Limits::default()) {
        Ok((program, _info)) => {
            let inputs = ConstantInputs {
                textures: vec![[0.5, -0.25, 1.0, 0.75]; 4],
                coord_sets: vec![[0.25, 0.5, 0.75, 1.0]; 4],
                lights: vec![[1.0, 0.5, 0.25, 1.0]; 2],
                color: [0.1, 0.2, 0.3, 0.4],
                params: vec![[0.9, -0.9, 0.0, 1.0]],
            };
            if let Err(e) = run(&program, &inputs) {
                panic!("a checked program failed to run: {e}\n{program}");
            }
        }
        Err(diags) => {
            let _ = render(&diags, "fuzz.tsh", &src);
        }
    }
});
