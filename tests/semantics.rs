//! Every instruction of SPEC section 2 against a hand-computed expectation, run on the
//! naive interpreter (the oracle every other engine is compared with).

use texshade::compiler::front::builder::{ProgramBuilder, ShaderBuilder};
use texshade::vm::interp::run_stages;
use texshade::vm::{
    run, Cmp, ConstantInputs, Entry, FragmentInputs, Instr, Op, ParamId, Program, TexId, Value,
};

/// The inputs most tests use: textures a = (0.5, 0.25, -0.5, 1), b = (0.5, 0.5, 0.5, 0.5).
fn inputs() -> ConstantInputs {
    ConstantInputs {
        textures: vec![[0.5, 0.25, -0.5, 1.0], [0.5; 4]],
        coord_sets: vec![
            [0.1, 0.2, 0.3, 0.4],
            [0.5, 0.6, 0.7, 0.8],
            [-0.1, -0.2, -0.3, -0.4],
            [2.0, -2.0, 0.5, 1.0],
        ],
        lights: vec![[0.25; 4], [0.75, 0.5, 0.25, 1.0]],
        color: [0.2, 0.4, 0.6, 0.8],
        params: vec![[0.3, -0.3, 3.0, f32::NAN]],
    }
}

fn program(f: impl FnOnce(&mut ShaderBuilder<'_>)) -> Program {
    let mut b = ProgramBuilder::new();
    // Intern a and b first so that their ids match `inputs()`.
    {
        let mut s = b.shader("s");
        s.texture("a", 0).texture("b", 0).pop().pop();
        f(&mut s);
    }
    b.finish().expect("valid program")
}

/// The raw top of the final stack (before the [0, 1] clamp of the fragment colour).
fn top_with(f: impl FnOnce(&mut ShaderBuilder<'_>), inputs: &dyn FragmentInputs) -> Value {
    let p = program(f);
    let finals = run_stages(&p, inputs).expect("runs");
    match finals[0].as_ref().and_then(|s| s.last()) {
        Some(Entry::Color(v)) => *v,
        other => panic!("top is {other:?}"),
    }
}

fn top(f: impl FnOnce(&mut ShaderBuilder<'_>)) -> Value {
    top_with(f, &inputs())
}

fn v(r: f32, g: f32, b: f32, a: f32) -> Value {
    Value::new(r, g, b, a)
}

#[test]
fn texture_samples_are_clamped() {
    let mut i = inputs();
    i.textures[0] = [2.0, -3.0, 0.5, f32::NAN];
    assert_eq!(
        top_with(
            |s| {
                s.texture("a", 0);
            },
            &i
        ),
        v(1.0, -1.0, 0.5, 0.0)
    );
}

#[test]
fn texcoord_is_relative_to_base_param_and_clamped() {
    assert_eq!(
        top(|s| {
            s.texcoord(1);
        }),
        v(0.5, 0.6, 0.7, 0.8)
    );
    assert_eq!(
        top(|s| {
            s.base_param(2).texcoord(1);
        }),
        v(1.0, -1.0, 0.5, 1.0)
    );
}

#[test]
fn lighting_is_relative_to_base_light() {
    assert_eq!(
        top(|s| {
            s.lighting(0);
        }),
        Value::splat(0.25)
    );
    assert_eq!(
        top(|s| {
            s.base_light(1).lighting(0);
        }),
        v(0.75, 0.5, 0.25, 1.0)
    );
}

#[test]
fn color_and_params_are_clamped() {
    assert_eq!(
        top(|s| {
            s.color();
        }),
        v(0.2, 0.4, 0.6, 0.8)
    );
    assert_eq!(
        top(|s| {
            s.param("p");
        }),
        v(0.3, -0.3, 1.0, 0.0)
    );
}

#[test]
fn constants() {
    assert_eq!(
        top(|s| {
            s.constant1(-0.5);
        }),
        Value::splat(-0.5)
    );
    assert_eq!(
        top(|s| {
            s.constant3(0.1, 0.2, 0.3);
        }),
        v(0.1, 0.2, 0.3, 1.0)
    );
    assert_eq!(
        top(|s| {
            s.constant4(0.1, 0.2, 0.3, 0.4);
        }),
        v(0.1, 0.2, 0.3, 0.4)
    );
    assert_eq!(
        top(|s| {
            s.constant1(3.0);
        }),
        Value::ONE
    );
    assert_eq!(
        top(|s| {
            s.constant4(-3.0, 0.0, 0.0, 0.0);
        }),
        v(-1.0, 0.0, 0.0, 0.0)
    );
}

#[test]
fn stack_ops() {
    // dup: two copies; adding them doubles.
    assert_eq!(
        top(|s| {
            s.constant1(0.25).dup().add();
        }),
        Value::splat(0.5)
    );
    // pop drops the top.
    assert_eq!(
        top(|s| {
            s.constant1(0.1).constant1(0.2).pop();
        }),
        Value::splat(0.1)
    );
    // swap: 0.1 0.2 swap sub = 0.2 - 0.1.
    assert_eq!(
        top(|s| {
            s.constant1(0.1).constant1(0.5).swap().sub();
        }),
        Value::splat(0.5 - 0.1)
    );
    // pick 0 is dup; pick 2 copies the third entry.
    assert_eq!(
        top(|s| {
            s.constant1(0.1).constant1(0.2).constant1(0.3).pick(2);
        }),
        Value::splat(0.1)
    );
    // roll 2 moves the third entry to the top: 0.2 0.3 0.1, then sub: 0.3 - 0.1.
    assert_eq!(
        top(|s| {
            s.constant1(0.1).constant1(0.2).constant1(0.3).roll(2).sub();
        }),
        Value::splat(0.3 - 0.1)
    );
    assert_eq!(
        top(|s| {
            s.constant1(0.1)
                .constant1(0.2)
                .constant1(0.3)
                .roll(2)
                .pop()
                .sub();
        }),
        Value::splat(0.2 - 0.3)
    );
}

#[test]
fn arithmetic() {
    let a = |s: &mut ShaderBuilder<'_>| {
        s.texture("a", 0);
    };
    // a = (0.5, 0.25, -0.5, 1), b = 0.5
    assert_eq!(
        top(|s| {
            a(s);
            s.texture("b", 0).add();
        }),
        v(1.0, 0.75, 0.0, 1.0)
    );
    assert_eq!(
        top(|s| {
            a(s);
            s.texture("b", 0).sub();
        }),
        v(0.0, -0.25, -1.0, 0.5)
    );
    assert_eq!(
        top(|s| {
            a(s);
            s.texture("b", 0).modulate();
        }),
        v(0.25, 0.125, -0.25, 0.5)
    );
    // mad a b c = a*b + c with c = 0.25
    assert_eq!(
        top(|s| {
            a(s);
            s.texture("b", 0).constant1(0.25).mad();
        }),
        v(0.5, 0.375, 0.0, 0.75)
    );
    // lerp a b t = a*(1-t) + b*t with t = 0.25
    assert_eq!(
        top(|s| {
            a(s);
            s.texture("b", 0).constant1(0.25).lerp();
        }),
        v(0.5, 0.3125, -0.25, 0.875)
    );
    assert_eq!(
        top(|s| {
            a(s);
            s.negate();
        }),
        v(-0.5, -0.25, 0.5, -1.0)
    );
    assert_eq!(
        top(|s| {
            a(s);
            s.complement();
        }),
        v(0.5, 0.75, 1.0, 0.0)
    );
    assert_eq!(
        top(|s| {
            a(s);
            s.texture("b", 0).min();
        }),
        v(0.5, 0.25, -0.5, 0.5)
    );
    assert_eq!(
        top(|s| {
            a(s);
            s.texture("b", 0).max();
        }),
        v(0.5, 0.5, 0.5, 1.0)
    );
    assert_eq!(
        top(|s| {
            a(s);
            s.abs();
        }),
        v(0.5, 0.25, 0.5, 1.0)
    );
    // dot3 = 0.25 + 0.125 - 0.25 = 0.125; dot4 adds 0.5.
    assert_eq!(
        top(|s| {
            a(s);
            s.texture("b", 0).dot3();
        }),
        Value::splat(0.125)
    );
    assert_eq!(
        top(|s| {
            a(s);
            s.texture("b", 0).dot4();
        }),
        Value::splat(0.625)
    );
}

#[test]
fn sums_saturate_at_one() {
    // 0.75 + 0.75 = 1.5 clamps to 1; -0.75 - 0.75 clamps to -1.
    assert_eq!(
        top(|s| {
            s.constant1(0.75).constant1(0.75).add();
        }),
        Value::ONE
    );
    assert_eq!(
        top(|s| {
            s.constant1(-0.75).constant1(0.75).sub();
        }),
        Value::splat(-1.0)
    );
}

#[test]
fn shift_scales_then_clamps() {
    assert_eq!(
        top(|s| {
            s.constant1(0.1).constant1(0.2).shift(1).add();
        }),
        Value::splat((0.1f32 + 0.2) * 2.0)
    );
    assert_eq!(
        top(|s| {
            s.constant1(0.5).constant1(0.5).shift(-1).modulate();
        }),
        Value::splat(0.125)
    );
    assert_eq!(
        top(|s| {
            s.constant1(0.5).constant1(0.5).shift(3).modulate();
        }),
        Value::ONE
    );
    // The shift state persists until changed, and does not touch access ops.
    assert_eq!(
        top(|s| {
            s.shift(2)
                .constant1(0.1)
                .constant1(0.1)
                .add()
                .constant1(0.25)
                .modulate();
        }),
        Value::splat(((0.1f32 + 0.1) * 4.0 * 0.25) * 4.0)
    );
}

#[test]
fn an_internal_clamp_changes_the_answer() {
    // (0.75 + 0.75) clamps to 1 before `shift 3 modulate` by 0.1: 1 * 0.1 * 8 = 0.8,
    // where unclamped arithmetic would give 1.5 * 0.1 * 8 = 1.2 -> 1.
    let got = top(|s| {
        s.constant1(0.75)
            .constant1(0.75)
            .add()
            .constant1(0.1)
            .shift(3)
            .modulate();
    });
    assert_eq!(got, Value::splat(0.1f32 * 8.0));
    // And the other way: a product below the 1/8 step vanishes nowhere, but a sum that
    // exceeds 1 caps the result: 0.5 + 0.75 -> 1, times 0.25 << 1 = 0.5 (not 0.625).
    let got = top(|s| {
        s.constant1(0.5)
            .constant1(0.75)
            .add()
            .constant1(0.25)
            .shift(1)
            .modulate();
    });
    assert_eq!(got, Value::splat(0.5));
}

#[test]
fn comparisons_are_black_or_white() {
    let ab = |s: &mut ShaderBuilder<'_>| {
        s.texture("a", 0).texture("b", 0);
    };
    // a = (0.5, 0.25, -0.5, 1) against 0.5
    for (cmp, want) in [
        (Cmp::Lt, v(0.0, 1.0, 1.0, 0.0)),
        (Cmp::Le, v(1.0, 1.0, 1.0, 0.0)),
        (Cmp::Gt, v(0.0, 0.0, 0.0, 1.0)),
        (Cmp::Ge, v(1.0, 0.0, 0.0, 1.0)),
        (Cmp::Eq, v(1.0, 0.0, 0.0, 0.0)),
        (Cmp::Ne, v(0.0, 1.0, 1.0, 1.0)),
    ] {
        let got = top(|s| {
            ab(s);
            s.push(Instr::Op(Op::Cmp(cmp)));
        });
        assert_eq!(got, want, "{}", Op::Cmp(cmp).name());
    }
    // The shift applies to comparisons too.
    assert_eq!(
        top(|s| {
            ab(s);
            s.shift(-1).ne();
        }),
        v(0.0, 0.5, 0.5, 0.5)
    );
}

#[test]
fn logic_and_select() {
    let ab = |s: &mut ShaderBuilder<'_>| {
        s.texture("a", 0).texture("b", 0);
    };
    assert_eq!(
        top(|s| {
            ab(s);
            s.and();
        }),
        v(0.5, 0.25, -0.5, 0.5)
    );
    assert_eq!(
        top(|s| {
            ab(s);
            s.or();
        }),
        v(0.5, 0.5, 0.5, 1.0)
    );
    assert_eq!(
        top(|s| {
            s.texture("a", 0).not();
        }),
        v(0.5, 0.75, 1.0, 0.0)
    );
    // select a b m: a where m > 0, else b; m = (0.5, 0, -0.5, 1) from constant4.
    assert_eq!(
        top(|s| {
            ab(s);
            s.constant4(0.5, 0.0, -0.5, 1.0).select();
        }),
        v(0.5, 0.5, 0.5, 1.0)
    );
}

#[test]
fn shuffling_moves_values_unchanged() {
    assert_eq!(
        top(|s| {
            s.texture("a", 0).swizzle("abgr");
        }),
        v(1.0, -0.5, 0.25, 0.5)
    );
    assert_eq!(
        top(|s| {
            s.texture("a", 0).swizzle("xxxw");
        }),
        v(0.5, 0.5, 0.5, 1.0)
    );
    // mask rb a b: r and b from b (the top), the rest from a.
    assert_eq!(
        top(|s| {
            s.texture("a", 0).texture("b", 0).mask("rb");
        }),
        v(0.5, 0.25, 0.5, 1.0)
    );
    // Shuffling ignores the shift state.
    assert_eq!(
        top(|s| {
            s.shift(3).texture("a", 0).swizzle("rrrr");
        }),
        Value::splat(0.5)
    );
}

/// A procedural world for the depth and `texgen` tests: texture 0 returns its
/// coordinates, texture 1 (a depth texture) stores depth 0.5 everywhere.
struct World;

impl FragmentInputs for World {
    fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
        match tex.0 {
            0 => [coord[0] * 0.5, coord[1] * 0.5, 0.0, 1.0],
            _ => [0.0; 4],
        }
    }
    fn sample_depth(&self, _tex: TexId, _coord: [f32; 4]) -> f32 {
        0.5
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        match set {
            0 => [0.25, 0.75, 0.0, 1.0],
            1 => [0.0, 0.0, 0.8, 2.0], // depth z/w = 0.4
            _ => [0.0, 0.0, 1.6, 2.0], // depth 0.8
        }
    }
    fn light(&self, _light: u32) -> [f32; 4] {
        [1.0; 4]
    }
    fn color(&self) -> [f32; 4] {
        [0.0; 4]
    }
    fn param(&self, _param: ParamId) -> [f32; 4] {
        [0.0; 4]
    }
}

#[test]
fn depth_comparisons_yield_ordinary_values() {
    // A shadow test: fragment depth (z/w of set 1 = 0.4) <= stored depth 0.5 -> lit.
    let mut b = ProgramBuilder::new();
    b.depth_texture("shadow");
    {
        let mut s = b.shader("lit");
        s.depth(1).texture("shadow", 1).le().lighting(0).modulate();
    }
    let p = b.finish().unwrap();
    assert_eq!(run(&p, &World).unwrap(), Value::ONE);

    // At depth 0.8 the fragment is behind the occluder: in shadow.
    let mut b = ProgramBuilder::new();
    b.depth_texture("shadow");
    {
        let mut s = b.shader("dark");
        s.depth(2).texture("shadow", 2).le().lighting(0).modulate();
    }
    let p = b.finish().unwrap();
    assert_eq!(run(&p, &World).unwrap(), Value::ZERO);
}

#[test]
fn texgen_feeds_one_stage_into_the_next() {
    // Stage `bump` computes coordinates (0.5, 0.25, 0, 1) and (1, 1, 1, 1); texgen binds
    // the top to set 0 and the next to set 1. Stage `look` samples texture 0 (which
    // returns half its coordinates) at set 0: a dependent lookup.
    let mut b = ProgramBuilder::new();
    {
        let mut s = b.shader("bump");
        s.constant1(1.0).constant4(0.5, 0.25, 0.0, 1.0);
    }
    b.texgen("bump", 0, 2);
    {
        let mut s = b.shader("look");
        s.texture("env", 0).texcoord(1).modulate();
    }
    let p = b.finish().unwrap();
    assert_eq!(run(&p, &World).unwrap(), v(0.25, 0.125, 0.0, 1.0));

    // Without the texgen the lookup sees the interpolated set 0 = (0.25, 0.75, 0, 1)
    // and set 1 is (0, 0, 0.8, 2) clamped.
    let mut b = ProgramBuilder::new();
    {
        let mut s = b.shader("look");
        s.texture("env", 0).texcoord(1).modulate();
    }
    let p = b.finish().unwrap();
    assert_eq!(run(&p, &World).unwrap(), v(0.0, 0.0, 0.0, 1.0));
}

#[test]
fn the_fragment_colour_is_clamped_to_zero_one() {
    let p = program(|s| {
        s.constant4(-0.5, 0.5, 1.0, -1.0);
    });
    assert_eq!(run(&p, &inputs()).unwrap(), v(0.0, 0.5, 1.0, 0.0));
}

#[test]
fn figure_2_by_hand() {
    // a = 0.5, b = 0.5: b*a = 0.25. c = 0.75 -> C = 0.5; d = 0.875 -> D = 0.75.
    // C*D = 0.375; sum 0.625; E0 = 0.125: 0.625 * 0.125 * 8 = 0.625.
    let mut b = ProgramBuilder::new();
    {
        let mut s = b.shader("fig2");
        s.texture("a", 0).texture("b", 1).modulate();
        s.texture("c", 0).constant1(-0.5).shift(1).add().shift(0);
        s.texture("d", 1).constant1(-0.5).shift(1).add().shift(0);
        s.modulate().add();
        s.lighting(0).shift(3).modulate();
    }
    let p = b.finish().unwrap();
    let i = ConstantInputs {
        textures: vec![[0.5; 4], [0.5; 4], [0.75; 4], [0.875; 4]],
        lights: vec![[0.125; 4]],
        ..ConstantInputs::default()
    };
    assert_eq!(run(&p, &i).unwrap(), Value::splat(0.625));
}
