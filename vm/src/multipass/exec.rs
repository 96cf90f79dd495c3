//! The reference executor of a pass plan, one fragment at a time.
//!
//! Combiner stages compute in f32 through the vm's op semantics ([`Op::apply`]), so a
//! stage is exactly the stack op it stands for. What differs from the single-pass shader
//! is the storage between passes: on a `unorm8` target every pass write and every blend
//! quantises to 8 bits (round to nearest of 255 steps), signed values stored scaled and
//! biased, x -> (x + 1) / 2, and an unsigned value clamped to [0, 1]; on a `float32`
//! target a buffer holds the f32 exactly.
//!
//! Inputs (texture samples, colours) are taken as given: the test feeds both engines the
//! same samples, so the error measured is the passes' own.

use crate::{FragmentInputs, ScalarOp};
use crate::{Input, Op, Shift, Value};

use super::plan::{Expr, Leaf, Map, Pass, Plan};
use super::target::{BlendOp, BufferFormat, CombinerOp};

fn quantise(x: f32) -> f32 {
    (x.clamp(0.0, 1.0) * 255.0).round() / 255.0
}

/// The value as a buffer of `format` stores it.
fn store(format: BufferFormat, biased: bool, v: Value) -> Value {
    match format {
        BufferFormat::Float32 => v,
        BufferFormat::Unorm8 if biased => v.map(|x| quantise((x + 1.0) * 0.5)),
        BufferFormat::Unorm8 => v.map(quantise),
    }
}

fn leaf(l: &Leaf, buffers: &[Value], inputs: &dyn FragmentInputs) -> Value {
    match *l {
        Leaf::Input(Input::Texture { tex, set }) => {
            Value(inputs.sample(tex, inputs.coord_set(set))).clamped()
        }
        Leaf::Input(Input::TexCoord(set)) => Value(inputs.coord_set(set)).clamped(),
        Leaf::Input(Input::Lighting(l)) => Value(inputs.light(l)).clamped(),
        Leaf::Input(Input::Color) => Value(inputs.color()).clamped(),
        // The planner refuses depth inputs; a depth read as colour here is never used.
        Leaf::Input(Input::Depth(_)) => Value::ZERO,
        Leaf::Const(bits) => Value(bits.map(f32::from_bits)),
        Leaf::Param(p) => Value(inputs.param(p)).clamped(),
        Leaf::Buffer(b) => buffers.get(b as usize).copied().unwrap_or(Value::ZERO),
        // 2b - 1, the same arithmetic as the `add-signed` x2 stage.
        Leaf::Expanded(b) => {
            let v = buffers.get(b as usize).copied().unwrap_or(Value::ZERO);
            Op::Add.apply(
                [v, Value::splat(-0.5), v],
                Shift::new(1).unwrap_or(Shift::ZERO),
            )
        }
    }
}

/// The value a pass's combiner chain computes for one fragment, `buffers` holding the
/// stored values of every buffer at the fragment's pixel (indexed by [`super::plan::BufId`]).
pub fn eval(e: &Expr, buffers: &[Value], inputs: &dyn FragmentInputs) -> Value {
    match e {
        Expr::Leaf(l) => leaf(l, buffers, inputs),
        Expr::Stage { op, shift, args } => {
            let mut v = [Value::ZERO; 3];
            for (slot, (map, arg)) in v.iter_mut().zip(args) {
                let x = eval(arg, buffers, inputs);
                *slot = match map {
                    Map::Identity => x,
                    Map::Negate => x.map(|c| ScalarOp::Neg.eval(c, 0.0, 0.0)),
                    Map::Invert => x.map(|c| ScalarOp::Sub.eval(1.0, c, 0.0)),
                };
            }
            let s = *shift;
            match op {
                CombinerOp::Modulate => Op::Modulate.apply(v, s),
                CombinerOp::Add => Op::Add.apply(v, s),
                CombinerOp::AddSigned => {
                    let sum = Op::Add.apply(v, Shift::ZERO);
                    Op::Add.apply([sum, Value::splat(-0.5), sum], s)
                }
                CombinerOp::Interpolate => Op::Lerp.apply(v, s),
                CombinerOp::Replace => v[0].map(|c| s.finish(c)),
            }
        }
    }
}

/// What `pass` leaves in its destination buffer: its source `src` replacing or blended
/// into the stored `dst`, then stored in `format` (8-bit quantisation, biasing).
pub fn composite(format: BufferFormat, pass: &Pass, dst: Value, src: Value) -> Value {
    let value = match pass.blend {
        None => src,
        Some(BlendOp::Add) => Op::Add.apply([dst, src, src], Shift::ZERO),
        Some(BlendOp::Multiply) => Op::Modulate.apply([dst, src, src], Shift::ZERO),
    };
    store(format, pass.biased, value)
}

/// The fragment colour read out of the output buffer's stored value.
pub fn fragment_colour(stored: Value) -> Value {
    stored.map(crate::value::fragment_component)
}

/// The fragment colour the plan computes (components in [0, 1]).
pub fn run(plan: &Plan, inputs: &dyn FragmentInputs) -> Value {
    let format = plan.target.buffer_format;
    let mut buffers = vec![Value::ZERO; plan.buffers as usize];
    for pass in &plan.passes {
        let src = eval(&pass.expr, &buffers, inputs);
        let Some(dst) = buffers.get_mut(pass.dest as usize) else {
            continue;
        };
        *dst = composite(format, pass, *dst, src);
    }
    let out = buffers
        .get(plan.output as usize)
        .copied()
        .unwrap_or(Value::ZERO);
    fragment_colour(out)
}
