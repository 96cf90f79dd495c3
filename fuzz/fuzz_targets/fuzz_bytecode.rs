//! Arbitrary bytes as bytecode: the loader validates or refuses; whatever loads runs on
//! the batched VM (a full batch and a partial one) without a panic or an out-of-bounds
//! access. Version 2 (kernels unrolled by modulo variable expansion) is reached as often
//! as version 1, and every copy of a loaded program runs.
#![no_main]

use libfuzzer_sys::fuzz_target;
use texshade_vm::bytecode::{decode, encode};
use texshade_vm::exec::Vm;
use texshade_vm::ConstantInputs;

fuzz_target!(|data: &[u8]| {
    // Half the inputs get a valid header, so the fuzzer reaches past the magic quickly:
    // version 1 or 2 by the first byte's second bit.
    let mut bytes = data.to_vec();
    if let Some(&b) = data.first().filter(|b| *b & 1 == 1) {
        let version: &[u8] = if b & 2 == 0 { b"\x01\x00" } else { b"\x02\x00" };
        bytes = [b"TSBC".as_slice(), version, &data[1..]].concat();
    }
    if let Ok(bc) = decode(&bytes) {
        // Compared as bytes: a constant may be any f32, NaN included, which `==` on the
        // decoded structure would call unequal to itself.
        let bytes = encode(&bc);
        assert_eq!(decode(&bytes).map(|again| encode(&again)), Ok(bytes));
        let inputs = ConstantInputs {
            textures: vec![[0.5, -0.25, 1.0, 0.75]; 4],
            coord_sets: vec![[0.25, 0.5, 0.75, 1.0]; 4],
            lights: vec![[1.0, 0.5, 0.25, 1.0]; 2],
            color: [0.1, 0.2, 0.3, 0.4],
            params: vec![[0.9, -0.9, 0.0, 1.0]; 4],
        };
        for j in 0..bc.unroll() {
            let vm = Vm::new(&bc.copy(j));
            let mut out = vec![[0.0f32; 4]; 70];
            vm.run(&inputs, 0..70, &mut out).expect("the output has room");
            assert!(out.iter().flatten().all(|x| (0.0..=1.0).contains(x) || x.is_nan()));
        }
    }
});
