//! [`PerFragment`]: the batched engines fed from a per-fragment description of the inputs,
//! the one input trait an embedder writes ([`FragmentInputs`]).
//!
//! The engines ask for a whole batch of one input at a time ([`BatchInputs`]); the adapter
//! answers by calling the embedder's function for each fragment of the batch. That function
//! and its [`FragmentInputs`] are generic parameters, not trait objects, so they inline into
//! the adapter's lane loop: the engines make the same one dynamic call per input per batch
//! as with any other [`BatchInputs`], and none per fragment. An input that is cheaper to
//! produce a batch at a time (a texture gathered from memory, a rasteriser's interpolants)
//! implements [`BatchInputs`] directly, as the pipeline does.

use std::ops::Range;

use super::{BatchInputs, Coords, Lane, Lanes4, BATCH};
use crate::interp::FragmentInputs;
use crate::program::{ParamId, TexId};

/// Batched inputs from a function of the fragment index: `PerFragment(|i| inputs of
/// fragment i)`, where the inputs are any [`FragmentInputs`] (usually a small struct built
/// on the spot, as a rasteriser would interpolate it). Fragment `i` is the index within the
/// run: `vm.run(&inputs, frags, out)` shades `frags.start + k` into `out[k]`.
///
/// Params are set when the shader is bound, once per run, not per fragment: the batched
/// engines read them from fragment 0's inputs.
///
/// ```
/// use texshade_vm::exec::PerFragment;
/// use texshade_vm::{FragmentInputs, TexId};
///
/// /// Fragment `i` of a 16-pixel-wide strip: one coordinate set, a gradient texture.
/// struct Strip(usize);
///
/// impl FragmentInputs for Strip {
///     fn sample(&self, _tex: TexId, coord: [f32; 4]) -> [f32; 4] {
///         [coord[0], coord[1], 0.5, 1.0]
///     }
///     fn coord_set(&self, _set: u32) -> [f32; 4] {
///         [(self.0 % 16) as f32 / 16.0, 0.25, 0.0, 1.0]
///     }
/// }
///
/// let inputs = PerFragment(Strip);
/// assert_eq!(inputs.fragment(3).coord_set(0)[0], 3.0 / 16.0);
/// ```
#[derive(Clone, Copy, Debug, Default)]
pub struct PerFragment<F>(pub F);

impl<F, I> PerFragment<F>
where
    F: Fn(usize) -> I,
{
    /// The inputs of fragment `i` (what the naive interpreter, [`crate::run`], takes).
    pub fn fragment(&self, i: usize) -> I {
        (self.0)(i)
    }
}

/// Lane `lane` of `coords` as one coordinate.
#[inline(always)]
fn at(coords: Coords<'_>, lane: usize) -> [f32; 4] {
    [
        coords[0][lane],
        coords[1][lane],
        coords[2][lane],
        coords[3][lane],
    ]
}

/// Component `c` of lane `lane` of `out` set from `v`, for every `c`.
#[inline(always)]
fn put(out: &mut Lanes4, lane: usize, v: [f32; 4]) {
    for (comp, x) in out.iter_mut().zip(v) {
        comp[lane] = x;
    }
}

impl<F, I> BatchInputs for PerFragment<F>
where
    F: Fn(usize) -> I + Sync,
    I: FragmentInputs,
{
    fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
        for (lane, i) in (0..BATCH).zip(frags) {
            put(out, lane, (self.0)(i).coord_set(set));
        }
    }

    fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4) {
        for (lane, i) in (0..BATCH).zip(frags) {
            put(out, lane, (self.0)(i).sample(TexId(tex), at(coords, lane)));
        }
    }

    fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane) {
        for (lane, i) in (0..BATCH).zip(frags) {
            out[lane] = (self.0)(i).sample_depth(TexId(tex), at(coords, lane));
        }
    }

    fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
        for (lane, i) in (0..BATCH).zip(frags) {
            put(out, lane, (self.0)(i).light(light));
        }
    }

    fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
        for (lane, i) in (0..BATCH).zip(frags) {
            put(out, lane, (self.0)(i).color());
        }
    }

    fn param(&self, param: u16) -> [f32; 4] {
        (self.0)(0).param(ParamId(param))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exec::{OutputTooShort, Vm};
    use crate::ConstantInputs;

    /// `texture a 0`, `lighting 0`, `modulate`, as the compiler emits it.
    const PROGRAM: &str = "texshade bytecode 1
machine banks 8 regs 8 latency 1 2 3 input 1
texture a
stage s ii 8 length 5
  input @0 texture a set 0 -> b0r0 b1r0 b2r0 b3r0
  input @1 lighting 0 -> b4r0 b5r0 b6r0 b7r0
  @2 mul.s0 b0r1, b0r0, b4r0 | mul.s0 b1r1, b1r0, b5r0 | mul.s0 b2r1, b2r0, b6r0 | mul.s0 b3r1, b3r0, b7r0
  result @4 -> b0r1 b1r1 b2r1 b3r1
end
output 0
";

    fn vm() -> Vm {
        Vm::new(&crate::bytecode::text::assemble(PROGRAM).expect("assembles"))
    }

    /// Fragment `i`: a texture and a light that vary with `i`, nothing else bound.
    struct Ramp(usize);

    impl FragmentInputs for Ramp {
        fn sample(&self, _tex: TexId, coord: [f32; 4]) -> [f32; 4] {
            [coord[0], 1.0 - coord[0], 0.5, 2.0]
        }
        fn coord_set(&self, _set: u32) -> [f32; 4] {
            [self.0 as f32 / 300.0, 0.0, 0.0, 1.0]
        }
        fn light(&self, _light: u32) -> [f32; 4] {
            [0.5, 1.0, (self.0 % 7) as f32 / 7.0, 1.0]
        }
    }

    #[test]
    fn per_fragment_inputs_reach_every_lane_of_every_batch() {
        let program = crate::bytecode::text::assemble(PROGRAM).expect("assembles");
        let vm = Vm::new(&program);
        let inputs = PerFragment(Ramp);
        let n = 2 * BATCH + 17;
        let mut out = vec![[f32::NAN; 4]; n];
        vm.run(&inputs, 5..5 + n, &mut out).unwrap();
        for (k, px) in out.iter().enumerate() {
            let f = inputs.fragment(5 + k);
            let (t, l) = (f.sample(TexId(0), f.coord_set(0)), f.light(0));
            let want: [f32; 4] = std::array::from_fn(|c| {
                let m = crate::clamp(crate::clamp(t[c]) * crate::clamp(l[c]));
                m.clamp(0.0, 1.0)
            });
            assert_eq!(px.map(f32::to_bits), want.map(f32::to_bits), "fragment {k}");
        }
    }

    #[test]
    fn an_output_shorter_than_the_fragments_is_refused_untouched() {
        let vm = vm();
        let mut out = vec![[7.0f32; 4]; 3];
        let err = vm.run(&ConstantInputs::default(), 0..4, &mut out);
        assert_eq!(
            err,
            Err(OutputTooShort {
                fragments: 4,
                room: 3
            })
        );
        assert_eq!(out, vec![[7.0; 4]; 3]);
        let mut scratch = vm.scratch(&ConstantInputs::default());
        assert!(vm
            .run_with(&mut scratch, &ConstantInputs::default(), 10..20, &mut out)
            .is_err());
        let lowp = crate::exec::lowp::LowpVm::from_loaded(vm.loaded().clone());
        assert!(lowp
            .run(&ConstantInputs::default(), 0..4, &mut out)
            .is_err());
        // A longer output is fine: the first entries are written.
        let mut long = vec![[7.0f32; 4]; 5];
        vm.run(&ConstantInputs::default(), 0..4, &mut long).unwrap();
        assert_eq!(long[..4], [[0.0; 4]; 4]);
        assert_eq!(long[4], [7.0; 4]);
    }
}
