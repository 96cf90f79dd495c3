//! Arbitrary bytes as bytecode: the loader validates or refuses; whatever loads runs on
//! the batched VM (a full batch and a partial one) without a panic or an out-of-bounds
//! access.
#![no_main]

use libfuzzer_sys::fuzz_target;
use texshade_vm::bytecode::{decode, encode};
use texshade_vm::exec::Vm;
use texshade_vm::ConstantInputs;

fuzz_target!(|data: &[u8]| {
    // Half the inputs get a valid header, so the fuzzer reaches past the magic quickly.
    let mut bytes = data.to_vec();
    if data.first().is_some_and(|b| b & 1 == 1) {
        bytes = [b"TSBC\x01\x00".as_slice(), &data[1..]].concat();
    }
    if let Ok(bc) = decode(&bytes) {
        assert_eq!(decode(&encode(&bc)).as_ref(), Ok(&bc));
        let vm = Vm::new(&bc);
        let inputs = ConstantInputs {
            textures: vec![[0.5, -0.25, 1.0, 0.75]; 4],
            coord_sets: vec![[0.25, 0.5, 0.75, 1.0]; 4],
            lights: vec![[1.0, 0.5, 0.25, 1.0]; 2],
            color: [0.1, 0.2, 0.3, 0.4],
            params: vec![[0.9, -0.9, 0.0, 1.0]; 4],
        };
        let mut out = vec![[0.0f32; 4]; 70];
        vm.run(&inputs, 0..70, &mut out).expect("the output has room");
        assert!(out.iter().flatten().all(|x| (0.0..=1.0).contains(x) || x.is_nan()));
    }
});
