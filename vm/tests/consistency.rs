//! The static checks and the naive interpreter agree about every program: a program that
//! passes `check` runs without error and ends each stage with exactly the stack the
//! checks predicted; a program the interpreter rejects never passes `check`.

use proptest::prelude::*;
use texshade_vm::interp::run_stages;
use texshade_vm::{
    check, Cmp, ConstantInputs, Entry, Instr, Item, Limits, Op, ParamId, Program, Shift, Span,
    Stage, StageId, TexGen, TexId,
};

fn instr() -> impl Strategy<Value = Instr> {
    prop_oneof![
        // Pushes weigh more, so that most sequences keep operands on the stack.
        6 => (0u16..3, 0u32..4).prop_map(|(t, s)| Instr::Texture { tex: TexId(t), set: s }),
        3 => (0u32..4).prop_map(Instr::TexCoord),
        1 => (0u32..4).prop_map(Instr::Depth),
        3 => (0u32..3).prop_map(Instr::Lighting),
        1 => Just(Instr::Color),
        1 => Just(Instr::Param(ParamId(0))),
        6 => (-2.0f32..2.0).prop_map(Instr::constant1),
        1 => Just(Instr::Dup),
        1 => Just(Instr::Pop),
        1 => Just(Instr::Swap),
        1 => (0u8..5).prop_map(Instr::Pick),
        1 => (0u8..5).prop_map(Instr::Roll),
        1 => (0usize..Op::ALL.len()).prop_map(|i| Instr::Op(Op::ALL[i])),
        1 => (-8i32..=8).prop_map(|n| Instr::Shift(Shift::new(n).unwrap())),
        1 => prop::array::uniform4(0u8..4).prop_map(Instr::Swizzle),
        1 => (1u8..16).prop_map(Instr::Mask),
        1 => (0u32..3).prop_map(Instr::BaseParam),
        1 => (0u32..2).prop_map(Instr::BaseLight),
        1 => Just(Instr::Op(Op::Cmp(Cmp::Le))),
    ]
}

fn program() -> impl Strategy<Value = Program> {
    (
        prop::collection::vec(prop::collection::vec(instr(), 0..24), 1..4),
        prop::collection::vec((0u16..3, 0u32..4, 0u32..3, any::<bool>()), 0..3),
        any::<bool>(),
    )
        .prop_map(|(stages, texgens, depth_tex)| {
            let mut p = Program::new();
            for name in ["a", "b", "shadow"] {
                p.texture_id(name);
            }
            if depth_tex {
                p.declare_depth_texture("shadow");
            }
            p.param_id("k");
            let n = stages.len();
            for (i, instrs) in stages.into_iter().enumerate() {
                let spans = vec![Span::default(); instrs.len()];
                p.push_stage(Stage {
                    name: format!("s{i}"),
                    span: Span::default(),
                    instrs,
                    spans,
                });
                // Texgens after this stage, some naming later stages (cycles).
                for &(stage, set, count, here) in &texgens {
                    if here && (stage as usize) < n {
                        p.items.push(Item::TexGen(TexGen {
                            stage: StageId(stage),
                            set,
                            count,
                            span: Span::default(),
                        }));
                    }
                }
            }
            p
        })
}

fn inputs() -> ConstantInputs {
    ConstantInputs {
        textures: vec![[0.5, -2.0, f32::NAN, 1.0], [0.25; 4], [0.5; 4]],
        coord_sets: vec![
            [0.1, 0.2, 0.3, 0.4],
            [0.0, 0.0, 1.0, 0.0],
            [f32::INFINITY; 4],
        ],
        lights: vec![[0.7; 4]],
        color: [-0.3, 0.3, 0.9, 1.0],
        params: vec![[0.2; 4]],
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn check_predicts_what_the_interpreter_does(p in program()) {
        let limits = Limits::default();
        let checked = check(&p, &limits);
        let ran = run_stages(&p, &inputs());
        match (&checked, &ran) {
            (Ok(info), Ok(finals)) => {
                for (i, fin) in finals.iter().enumerate() {
                    let fin = fin.as_ref().expect("every stage ran");
                    let kinds: Vec<bool> =
                        fin.iter().map(|e| matches!(e, Entry::Depth(_))).collect();
                    prop_assert_eq!(&kinds, &info.stages[i].final_stack, "stage {}", i);
                    prop_assert!(fin.len() <= limits.stack_depth);
                    for e in fin {
                        if let Entry::Color(v) = e {
                            prop_assert!(v.0.iter().all(|x| (-1.0..=1.0).contains(x)));
                        }
                    }
                }
                // And the fragment colour is defined.
                prop_assert!(texshade_vm::run(&p, &inputs()).is_ok());
            }
            (Ok(_), Err(e)) => prop_assert!(false, "checked but failed to run: {}", e),
            (Err(_), _) => {}
        }
    }
}

#[test]
fn enough_generated_programs_are_valid() {
    // Run the property's generator alone and count: a property over programs that all
    // fail the checks would prove nothing.
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = program();
    let mut valid = 0;
    for _ in 0..2000 {
        let p = strategy.new_tree(&mut runner).unwrap().current();
        valid += check(&p, &Limits::default()).is_ok() as usize;
    }
    assert!(
        valid >= 250,
        "only {valid} of 2000 generated programs are valid"
    );
    eprintln!("{valid} of 2000 generated programs are valid");
}
