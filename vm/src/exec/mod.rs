//! The batched bytecode executor.
//!
//! A loaded program ([`load`]) is a straight-line list of scalar operations over slots;
//! the executor runs it over a batch of [`BATCH`] fragments at once in
//! structure-of-arrays form: one slot is one lane array, and each op is one tight,
//! branch-free loop over the lanes (the `match` on the op happens once per op per batch,
//! never per lane). The tail of a partial batch runs the same loops on a full batch of
//! lanes, of which only the live ones are fetched and written out.
//!
//! highp: every lane computes with the vm's scalar semantic functions
//! ([`crate::ops::scalar`], [`crate::value::clamp`]), the same f32 operations in the same
//! order as the naive interpreter, so results agree bit for bit.

pub mod load;
pub mod lowp;

use std::ops::Range;

use crate::bytecode::{decode, Bytecode, DecodeError};
use crate::ops::{scalar, ScalarOp};
use crate::value::{clamp, fragment_component};
use load::{CoordSlots, Fetch, Finish, LaneOp, Loaded, ZERO};

pub use load::load;

/// Fragments per batch.
pub const BATCH: usize = 64;

/// One value per fragment of a batch.
pub type Lane = [f32; BATCH];

/// A batch's worth of 4-vectors, one lane per component.
pub type Lanes4 = [Lane; 4];

/// Where a batch's inputs come from. `frags` is the range of fragment indices (within
/// the whole run) of the batch; lane `i` is fragment `frags.start + i`, and only the first
/// `frags.len()` lanes need be written. Coordinates handed to `sample` are whatever the
/// coordinate set holds for each lane: interpolated, or produced by an earlier stage
/// (a dependent lookup).
pub trait BatchInputs: Sync {
    fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4);
    fn sample(&self, tex: u16, coords: &Lanes4, frags: Range<usize>, out: &mut Lanes4);
    fn sample_depth(&self, tex: u16, coords: &Lanes4, frags: Range<usize>, out: &mut Lane);
    fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4);
    fn color(&self, frags: Range<usize>, out: &mut Lanes4);
    fn param(&self, param: u16) -> [f32; 4];
}

/// A loaded program, ready to run on any number of fragments.
#[derive(Clone, Debug)]
pub struct Vm {
    loaded: Loaded,
}

/// Per-thread working memory: one lane array per slot.
pub struct Scratch {
    slots: Vec<Lane>,
}

impl Vm {
    pub fn new(bc: &Bytecode) -> Vm {
        Vm { loaded: load(bc) }
    }

    /// Decode, validate and load bytecode.
    pub fn from_bytes(bytes: &[u8]) -> Result<Vm, DecodeError> {
        Ok(Vm::new(&decode(bytes)?))
    }

    pub fn loaded(&self) -> &Loaded {
        &self.loaded
    }

    /// Working memory for one thread, with constants and params in place.
    pub fn scratch(&self, inputs: &dyn BatchInputs) -> Scratch {
        let mut slots = vec![[0.0; BATCH]; self.loaded.slot_count.max(1)];
        for &(s, v) in &self.loaded.consts {
            slots[s as usize] = [v; BATCH];
        }
        for &(s, p, c) in &self.loaded.params {
            slots[s as usize] = [clamp(inputs.param(p)[c as usize & 3]); BATCH];
        }
        Scratch { slots }
    }

    /// Shade fragments `frags` into `out` (one RGBA per fragment, clamped to [0, 1]),
    /// on the calling thread.
    pub fn run(&self, inputs: &dyn BatchInputs, frags: Range<usize>, out: &mut [[f32; 4]]) {
        let mut scratch = self.scratch(inputs);
        self.run_with(&mut scratch, inputs, frags, out);
    }

    /// As [`Vm::run`], reusing `scratch` (made by [`Vm::scratch`] for the same inputs).
    pub fn run_with(
        &self,
        scratch: &mut Scratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        let n = frags.len().min(out.len());
        let mut done = 0;
        while done < n {
            let m = (n - done).min(BATCH);
            let start = frags.start + done;
            self.batch(scratch, inputs, start..start + m, &mut out[done..done + m]);
            done += m;
        }
    }

    /// Shade `out.len()` fragments starting at fragment 0, batches spread over the rayon
    /// pool. Results do not depend on the number of threads: each batch is independent.
    pub fn run_parallel(&self, inputs: &dyn BatchInputs, out: &mut [[f32; 4]]) {
        use rayon::prelude::*;
        const CHUNK: usize = BATCH * 16;
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each_init(
                || self.scratch(inputs),
                |scratch, (i, chunk)| {
                    let start = i * CHUNK;
                    self.run_with(scratch, inputs, start..start + chunk.len(), chunk);
                },
            );
    }

    fn batch(
        &self,
        scratch: &mut Scratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        let slots = &mut scratch.slots;
        let mut tmp: Box<Lanes4> = Box::new([[0.0; BATCH]; 4]);
        let mut coords: Box<Lanes4> = Box::new([[0.0; BATCH]; 4]);
        for stage in &self.loaded.stages {
            for inp in &stage.inputs {
                fetch(inp.fetch, slots, inputs, frags.clone(), &mut coords, &mut tmp);
                for (c, s) in inp.slots.iter().enumerate() {
                    if let Some(s) = *s {
                        slots[s as usize] = tmp[c];
                    }
                }
            }
            for op in &stage.ops {
                exec(op, slots);
            }
        }
        let Some(result) = self
            .loaded
            .stages
            .get(self.loaded.output)
            .and_then(|s| s.results.first())
        else {
            return;
        };
        for (i, px) in out.iter_mut().enumerate() {
            for c in 0..4 {
                px[c] = fragment_component(slots[result[c] as usize][i]);
            }
        }
    }
}

fn gather(slots: &[Lane], c: CoordSlots, inputs: &dyn BatchInputs, frags: Range<usize>, out: &mut Lanes4) {
    match c {
        CoordSlots::Set(k) => inputs.coord_set(k, frags, out),
        CoordSlots::Slots(s) => {
            for i in 0..4 {
                out[i] = slots[s[i] as usize];
            }
        }
    }
}

fn clamp_lane(l: &mut Lane) {
    for x in l.iter_mut() {
        *x = clamp(*x);
    }
}

/// Fetch one input into `tmp`: colour inputs clamped, depths raw in component 0.
fn fetch(
    f: Fetch,
    slots: &[Lane],
    inputs: &dyn BatchInputs,
    frags: Range<usize>,
    coords: &mut Lanes4,
    tmp: &mut Lanes4,
) {
    match f {
        Fetch::Texture { tex, depth, coords: c } => {
            gather(slots, c, inputs, frags.clone(), coords);
            if depth {
                inputs.sample_depth(tex, coords, frags, &mut tmp[0]);
            } else {
                inputs.sample(tex, coords, frags, tmp);
                tmp.iter_mut().for_each(clamp_lane);
            }
        }
        Fetch::TexCoord(c) => {
            gather(slots, c, inputs, frags, tmp);
            tmp.iter_mut().for_each(clamp_lane);
        }
        Fetch::Depth(c) => {
            gather(slots, c, inputs, frags, coords);
            for i in 0..BATCH {
                tmp[0][i] = coords[2][i] / coords[3][i];
            }
        }
        Fetch::Lighting(l) => {
            inputs.light(l, frags, tmp);
            tmp.iter_mut().for_each(clamp_lane);
        }
        Fetch::Color => {
            inputs.color(frags, tmp);
            tmp.iter_mut().for_each(clamp_lane);
        }
    }
}

#[inline(always)]
fn finish_lanes(dst: &mut Lane, fin: Finish, f: impl Fn(usize) -> f32) {
    match fin {
        Finish::Raw => {
            for (i, d) in dst.iter_mut().enumerate() {
                *d = f(i);
            }
        }
        Finish::Clamp => {
            for (i, d) in dst.iter_mut().enumerate() {
                *d = clamp(f(i));
            }
        }
        Finish::Scale(k) => {
            for (i, d) in dst.iter_mut().enumerate() {
                *d = clamp(f(i) * k);
            }
        }
    }
}

/// Run one op over all lanes. Slots are single-assignment and numbered in execution
/// order, so every source is below the destination: split the scratch there.
#[inline]
fn exec(op: &LaneOp, slots: &mut [Lane]) {
    let d = op.dst as usize;
    if d == ZERO as usize || d >= slots.len() {
        return;
    }
    let (lo, hi) = slots.split_at_mut(d);
    let dst = &mut hi[0];
    let src = |i: usize| -> &Lane {
        let s = op.src[i] as usize;
        // load() guarantees s < d; ZERO otherwise.
        lo.get(s).unwrap_or(&lo[0])
    };
    let (a, b, c) = (src(0), src(1), src(2));
    let fin = op.finish;
    match op.op {
        ScalarOp::Mov => finish_lanes(dst, fin, |i| a[i]),
        ScalarOp::Add => finish_lanes(dst, fin, |i| scalar::add(a[i], b[i])),
        ScalarOp::Sub => finish_lanes(dst, fin, |i| scalar::sub(a[i], b[i])),
        ScalarOp::Mul => finish_lanes(dst, fin, |i| scalar::mul(a[i], b[i])),
        ScalarOp::Mad => finish_lanes(dst, fin, |i| scalar::mad(a[i], b[i], c[i])),
        ScalarOp::Neg => finish_lanes(dst, fin, |i| scalar::negate(a[i])),
        ScalarOp::Min => finish_lanes(dst, fin, |i| scalar::min(a[i], b[i])),
        ScalarOp::Max => finish_lanes(dst, fin, |i| scalar::max(a[i], b[i])),
        ScalarOp::Abs => finish_lanes(dst, fin, |i| scalar::abs(a[i])),
        ScalarOp::Cmp(cmp) => finish_lanes(dst, fin, |i| cmp.eval(a[i], b[i])),
        ScalarOp::Select => finish_lanes(dst, fin, |i| scalar::select(a[i], b[i], c[i])),
    }
}

/// The same constant inputs for every fragment (what `texshade eval --engine vm` feeds a
/// batch of one): textures sample their one value wherever they are sampled.
impl BatchInputs for crate::interp::ConstantInputs {
    fn coord_set(&self, set: u32, _frags: Range<usize>, out: &mut Lanes4) {
        let v = crate::interp::FragmentInputs::coord_set(self, set);
        broadcast(v, out);
    }
    fn sample(&self, tex: u16, _coords: &Lanes4, _frags: Range<usize>, out: &mut Lanes4) {
        let v = self.textures.get(tex as usize).copied().unwrap_or([0.0; 4]);
        broadcast(v, out);
    }
    fn sample_depth(&self, tex: u16, _coords: &Lanes4, _frags: Range<usize>, out: &mut Lane) {
        let v = self.textures.get(tex as usize).copied().unwrap_or([0.0; 4]);
        *out = [v[0]; BATCH];
    }
    fn light(&self, light: u32, _frags: Range<usize>, out: &mut Lanes4) {
        broadcast(crate::interp::FragmentInputs::light(self, light), out);
    }
    fn color(&self, _frags: Range<usize>, out: &mut Lanes4) {
        broadcast(self.color, out);
    }
    fn param(&self, param: u16) -> [f32; 4] {
        self.params.get(param as usize).copied().unwrap_or([0.0; 4])
    }
}

/// Every lane of `out` set to `v`.
pub fn broadcast(v: [f32; 4], out: &mut Lanes4) {
    for (lane, x) in out.iter_mut().zip(v) {
        *lane = [x; BATCH];
    }
}
