//! The infix language on arbitrary text: errors with spans inside the source, never a
//! panic; what compiles pushes exactly one value.
#![no_main]

use libfuzzer_sys::fuzz_target;
use texshade_compiler::front::expr;
use texshade_vm::{Program, Shift};

fuzz_target!(|data: &[u8]| {
    let src = String::from_utf8_lossy(data);
    let mut program = Program::new();
    let (mut out, mut spans) = (Vec::new(), Vec::new());
    match expr::compile(&src, 7, Shift::new(2).unwrap(), &mut program, &mut out, &mut spans) {
        Ok(()) => assert_eq!(out.len(), spans.len()),
        Err(diags) => {
            for d in diags {
                assert!(d.span.start <= d.span.end && d.span.end as usize <= src.len() + 7);
            }
        }
    }
});
