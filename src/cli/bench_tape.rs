//! `texshade bench --inputs precomputed`: every input an engine asks for, generated
//! before the timed rounds and replayed from memory in them.
//!
//! The procedural inputs are a few f32 operations per component (and, for lowp, a
//! conversion to Q2.13); on Figure 2 they were a quarter of the highp VM's instructions
//! and half of lowp's (callgrind, `vm/src/exec/lowp/mod.rs`). Recorded, each input fetch is a
//! copy of what the engine would have been given, in its own format (f32 lanes for highp
//! and the naive interpreter, Q2.13 lanes where lowp asks for them), so the timed region
//! holds the engine's own work plus the same kind of memory traffic for every engine.
//!
//! A [`Tape`] is recorded by running the engine (untimed) over the first [`WINDOW`]
//! fragments of each thread's chunk with [`Recorder`] inputs, which pass the
//! [`Procedural`] values through and keep them in call order. Replay gives the same
//! values in the same order and starts again at the end of the tape: every batch makes
//! the same calls, so fragment `i` of a chunk gets the inputs of fragment `i mod WINDOW`,
//! in every engine alike (the agreement check still applies). The window keeps a tape
//! in the caches (Figure 2: 320 KB of f32 for highp), as a texture cache would: a tape
//! of a million fragments made the timed rounds stream 80 MB from memory, which slowed
//! highp below its live-input speed. A tape too short for a call (it cannot happen: the
//! engines are deterministic) gives the live value rather than fail.

use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use texshade_vm::exec::lowp::QLanes4;
use texshade_vm::exec::{BatchInputs, Coords, Lane, Lanes4, BATCH};
use texshade_vm::{FragmentInputs, ParamId, TexId};

use super::bench_inputs::{Procedural, ProceduralFragment};

/// Fragments recorded per chunk: a multiple of every batch width.
pub const WINDOW: usize = 4096;

/// The inputs one engine read over one range of fragments, in call order.
#[derive(Default)]
pub struct Tape {
    /// f32 lanes of the batched methods (4 per vector call, 1 per depth).
    lanes: Vec<Lane>,
    /// Q2.13 lanes of the fixed-point methods, 4 per call.
    qlanes: Vec<[i16; BATCH]>,
    /// Per-fragment values of the naive interpreter (a depth in component 0).
    values: Vec<[f32; 4]>,
    at_lane: AtomicUsize,
    at_q: AtomicUsize,
    at_value: AtomicUsize,
}

impl Tape {
    /// Back to the start, for the next round.
    pub fn rewind(&self) {
        self.at_lane.store(0, Ordering::Relaxed);
        self.at_q.store(0, Ordering::Relaxed);
        self.at_value.store(0, Ordering::Relaxed);
    }

    /// The next `n` items, from the start again at the end of the tape.
    fn take<'a, T: Copy>(items: &'a [T], at: &AtomicUsize, n: usize) -> Option<&'a [T]> {
        let mut k = at.load(Ordering::Relaxed);
        if k + n > items.len() {
            k = 0;
        }
        let got = items.get(k..k + n)?;
        at.store(k + n, Ordering::Relaxed);
        Some(got)
    }

    fn lanes4(&self, out: &mut Lanes4) -> bool {
        match Tape::take(&self.lanes, &self.at_lane, 4) {
            Some(src) => {
                out.copy_from_slice(src);
                true
            }
            None => false,
        }
    }

    fn qlanes4(&self, out: &mut QLanes4) -> bool {
        match Tape::take(&self.qlanes, &self.at_q, 4) {
            Some(src) => {
                out.copy_from_slice(src);
                true
            }
            None => false,
        }
    }

    fn value(&self) -> Option<[f32; 4]> {
        Tape::take(&self.values, &self.at_value, 1).map(|v| v[0])
    }
}

/// Live [`Procedural`] inputs that keep a copy of everything they hand out.
#[derive(Default)]
pub struct Recorder {
    tape: Mutex<Tape>,
}

impl Recorder {
    pub fn into_tape(self) -> Tape {
        let tape = self.tape.into_inner().unwrap_or_else(|e| e.into_inner());
        tape.rewind();
        tape
    }

    fn keep(&self, f: impl FnOnce(&mut Tape)) {
        let mut t = self.tape.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut t);
    }
}

impl BatchInputs for Recorder {
    fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
        Procedural.coord_set(set, frags, out);
        self.keep(|t| t.lanes.extend_from_slice(out));
    }
    fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4) {
        Procedural.sample(tex, coords, frags, out);
        self.keep(|t| t.lanes.extend_from_slice(out));
    }
    fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane) {
        Procedural.sample_depth(tex, coords, frags, out);
        self.keep(|t| t.lanes.push(*out));
    }
    fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
        Procedural.light(light, frags, out);
        self.keep(|t| t.lanes.extend_from_slice(out));
    }
    fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
        Procedural.color(frags, out);
        self.keep(|t| t.lanes.extend_from_slice(out));
    }
    fn param(&self, param: u16) -> [f32; 4] {
        Procedural.param(param)
    }
    fn coord_set_q(&self, set: u32, frags: Range<usize>, out: &mut QLanes4) {
        Procedural.coord_set_q(set, frags, out);
        self.keep(|t| t.qlanes.extend_from_slice(out));
    }
    fn sample_q(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut QLanes4) {
        Procedural.sample_q(tex, coords, frags, out);
        self.keep(|t| t.qlanes.extend_from_slice(out));
    }
    fn light_q(&self, light: u32, frags: Range<usize>, out: &mut QLanes4) {
        Procedural.light_q(light, frags, out);
        self.keep(|t| t.qlanes.extend_from_slice(out));
    }
    fn color_q(&self, frags: Range<usize>, out: &mut QLanes4) {
        Procedural.color_q(frags, out);
        self.keep(|t| t.qlanes.extend_from_slice(out));
    }
}

/// Replays a [`Tape`] to a batched engine.
impl BatchInputs for Tape {
    fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
        if !self.lanes4(out) {
            Procedural.coord_set(set, frags, out);
        }
    }
    fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4) {
        if !self.lanes4(out) {
            Procedural.sample(tex, coords, frags, out);
        }
    }
    fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane) {
        match Tape::take(&self.lanes, &self.at_lane, 1) {
            Some(src) => *out = src[0],
            None => Procedural.sample_depth(tex, coords, frags, out),
        }
    }
    fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
        if !self.lanes4(out) {
            Procedural.light(light, frags, out);
        }
    }
    fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
        if !self.lanes4(out) {
            Procedural.color(frags, out);
        }
    }
    fn param(&self, param: u16) -> [f32; 4] {
        Procedural.param(param)
    }
    fn coord_set_q(&self, set: u32, frags: Range<usize>, out: &mut QLanes4) {
        if !self.qlanes4(out) {
            Procedural.coord_set_q(set, frags, out);
        }
    }
    fn sample_q(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut QLanes4) {
        if !self.qlanes4(out) {
            Procedural.sample_q(tex, coords, frags, out);
        }
    }
    fn light_q(&self, light: u32, frags: Range<usize>, out: &mut QLanes4) {
        if !self.qlanes4(out) {
            Procedural.light_q(light, frags, out);
        }
    }
    fn color_q(&self, frags: Range<usize>, out: &mut QLanes4) {
        if !self.qlanes4(out) {
            Procedural.color_q(frags, out);
        }
    }
}

/// One fragment of the naive interpreter, recording into `rec` or replaying from `tape`.
pub enum FragmentTape<'a> {
    Record(ProceduralFragment, &'a Recorder),
    Replay(ProceduralFragment, &'a Tape),
}

impl FragmentTape<'_> {
    fn get(&self, live: impl Fn(&ProceduralFragment) -> [f32; 4]) -> [f32; 4] {
        match self {
            FragmentTape::Record(f, rec) => {
                let v = live(f);
                rec.keep(|t| t.values.push(v));
                v
            }
            FragmentTape::Replay(f, tape) => tape.value().unwrap_or_else(|| live(f)),
        }
    }
}

impl FragmentInputs for FragmentTape<'_> {
    fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
        self.get(|f| f.sample(tex, coord))
    }
    fn sample_depth(&self, tex: TexId, coord: [f32; 4]) -> f32 {
        self.get(|f| [f.sample_depth(tex, coord), 0.0, 0.0, 0.0])[0]
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        self.get(|f| f.coord_set(set))
    }
    fn light(&self, light: u32) -> [f32; 4] {
        self.get(|f| f.light(light))
    }
    fn color(&self) -> [f32; 4] {
        self.get(|f| f.color())
    }
    fn param(&self, param: ParamId) -> [f32; 4] {
        Procedural::param(param.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tape_replays_what_was_recorded_then_falls_back_to_live_values() {
        let rec = Recorder::default();
        let mut a = [[0.0; BATCH]; 4];
        let mut q = [[0; BATCH]; 4];
        rec.color(0..BATCH, &mut a);
        rec.light_q(1, BATCH..2 * BATCH, &mut q);
        let tape = rec.into_tape();
        let (mut b, mut r) = ([[1.0; BATCH]; 4], [[1; BATCH]; 4]);
        tape.color(0..BATCH, &mut b);
        tape.light_q(1, BATCH..2 * BATCH, &mut r);
        assert_eq!((a, q), (b, r));
        // At the end it starts again.
        tape.color(2 * BATCH..3 * BATCH, &mut b);
        assert_eq!(a, b);
        tape.rewind();
        tape.light_q(1, 0..BATCH, &mut r);
        assert_eq!(q, r);
        // A tape with nothing of a kind gives the live value, not a panic.
        let empty = Tape::default();
        empty.light_q(1, BATCH..2 * BATCH, &mut r);
        assert_eq!(q, r);
    }
}
