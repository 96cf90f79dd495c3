//! Arbitrary text as a multitexture target description through `Target::from_toml`.
//! Must hold: no panic; on what loads, a few corpus shaders plan (or are refused with a
//! reason), every pass fits its target (its combiner chain and its blend), and its reference execution gives finite
//! colours in [0, 1], equal bit for bit to the naive interpreter on a `float32` target.
#![no_main]

use libfuzzer_sys::fuzz_target;
use texshade_compiler::front;
use texshade_compiler::multipass::target::BufferFormat;
use texshade_compiler::multipass::{exec, plan_program, Assumptions, Target};
use texshade_vm::{run, ConstantInputs, Limits};

/// (shader, its signed textures), as compiler/tests/multipass.rs assumes them.
const SHADERS: &[(&str, &[&str])] = &[
    (include_str!("../../tests/shaders/eq7.tsh"), &["g1", "h1"]),
    (include_str!("../../tests/shaders/fig2.tsh"), &[]),
    (include_str!("../../tests/shaders/glossy.tsh"), &[]),
    (include_str!("../../tests/shaders/brdf2.tsh"), &["g1", "h1"]),
];

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let Ok(target) = Target::from_toml(&text) else {
        return;
    };
    for (src, signed) in SHADERS {
        let (program, _) = front::parse(src, &Limits::default()).expect("corpus shader");
        let assume = Assumptions {
            signed_textures: signed.iter().map(|s| s.to_string()).collect(),
        };
        let Ok(plan) = plan_program(&program, &target, &assume) else {
            continue;
        };
        for (i, pass) in plan.passes.iter().enumerate() {
            assert!(pass.expr.fits(&target), "pass {i} does not fit {target:?}");
            assert!(
                pass.blend.is_none_or(|b| target.has_blend(b)),
                "pass {i}'s blend"
            );
        }
        // 8-bit texels (k / 255, signed 2k / 255 - 1), as both engines would see them.
        let texel = |t: &String, k: f32| {
            let k = k / 255.0;
            if signed.contains(&t.as_str()) {
                [2.0 * k - 1.0, 1.0 - k, k, 0.5]
            } else {
                [k, 1.0 - k, 0.5, 1.0]
            }
        };
        let inputs = ConstantInputs {
            textures: (0..program.textures.len())
                .map(|i| texel(&program.textures[i], (37 * i % 256) as f32))
                .collect(),
            coord_sets: vec![[0.25, 0.5, 0.75, 1.0]; 8],
            lights: vec![[1.0, 0.5, 0.25, 1.0]; 4],
            color: [0.1, 0.2, 0.3, 0.4],
            params: vec![[0.9, 0.1, 0.0, 1.0]; program.params.len()],
        };
        let got = exec::run(&plan, &inputs);
        assert!(got.0.iter().all(|c| (0.0..=1.0).contains(c)), "{got:?}");
        if target.buffer_format == BufferFormat::Float32 {
            let want = run(&program, &inputs).expect("a checked program runs");
            assert_eq!(got.to_bits(), want.to_bits(), "float multipass != naive");
        }
    }
});
