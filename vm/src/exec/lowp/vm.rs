//! [`LowpVm`]: a loaded program turned into [`QOp`]s (which slots hold finished values
//! tracked through it, for [`mul_q13`](super::kernels)), and the batch loop with its AVX2
//! and AVX-512BW copies chosen at run time.

use std::ops::Range;

use super::fetch::fetch;
use super::kernels::{exec, QOp};
use super::q13::{dequantize, quantize, quantize_wide, QLane, QLanes4, FRAC_BITS, ONE};
#[cfg(target_arch = "x86_64")]
use super::{avx2, avx512};
use crate::bytecode::Bytecode;
use crate::exec::load::{compact, Finish, Loaded, ZERO};
use crate::exec::output::room_for;
use crate::exec::{load, BatchInputs, Lanes4, OutputTooShort, BATCH};
use crate::ops::ScalarOp;

#[derive(Clone, Debug)]
struct QStage {
    ops: Vec<QOp>,
}

/// A loaded program in lowp, ready to run on any number of fragments.
#[derive(Clone, Debug)]
pub struct LowpVm {
    loaded: Loaded,
    stages: Vec<QStage>,
    /// Run the copy of the batch loop compiled for AVX2 (16 lanes of i16 per instruction).
    avx2: bool,
    /// Run the copy compiled for AVX-512BW (32 lanes of i16 per instruction; its own
    /// kernels where it has them, the AVX2 ones elsewhere). Implies `avx2`.
    avx512: bool,
}

/// The fetch buffers of one batch loop: coordinates (f32, as samplers take them), an f32
/// input (a depth) and a fixed-point one.
struct Bufs {
    coords: Lanes4,
    tmp: Lanes4,
    qtmp: QLanes4,
}

/// Per-thread working memory: one Q2.13 lane array per slot, and the fetch buffers
/// (made once here: allocating and zeroing them per run cost a tenth of the engine's
/// instructions on fig2 at 512x512, where the rasteriser calls the engine every few
/// batches).
pub struct LowpScratch {
    slots: Vec<QLane>,
    bufs: Box<Bufs>,
}

impl LowpVm {
    pub fn new(bc: &Bytecode) -> LowpVm {
        LowpVm::from_loaded(load(bc))
    }

    /// Run a loaded program: [`compact`]ed here (raw moves and dead ops dropped, slots
    /// reused, inputs at equal coordinates adjacent), which changes no value in lowp either
    /// (a raw move copies exactly).
    pub fn from_loaded(loaded: Loaded) -> LowpVm {
        let loaded = compact(&loaded);
        let n = loaded.slot_count;
        // Which slots hold a finished value (in [-ONE, ONE]) at each point of the batch,
        // walking it in the order it runs: the zero slot, constants in range and params
        // (never written by the program), every input (quantized: clamped), and the
        // result of every op with a clamp. A raw result, or a slot not yet written in the
        // batch, is not known to be.
        let mut finished = vec![false; n.max(1)];
        finished[ZERO as usize] = true;
        for &(s, v) in &loaded.consts {
            if let Some(f) = finished.get_mut(s as usize) {
                *f = (-(ONE as i32)..=ONE as i32).contains(&(quantize_wide(v) as i32));
            }
        }
        for &(s, _, _) in &loaded.params {
            if let Some(f) = finished.get_mut(s as usize) {
                *f = true;
            }
        }
        let mut stages = Vec::with_capacity(loaded.stages.len());
        for st in &loaded.stages {
            for s in st.inputs.iter().flat_map(|i| i.slots.iter().flatten()) {
                if let Some(f) = finished.get_mut(*s as usize) {
                    *f = true;
                }
            }
            let mut ops = Vec::with_capacity(st.ops.len());
            // Ops writing nowhere have no effect; a source out of range or equal to the
            // destination (neither comes out of `compact`) reads zero.
            for op in st
                .ops
                .iter()
                .filter(|op| op.dst != ZERO && (op.dst as usize) < n)
            {
                let mut q = QOp::new(op);
                for s in &mut q.src {
                    if *s == q.dst || *s as usize >= n {
                        *s = ZERO;
                    }
                }
                let fin = |s: u32| finished.get(s as usize).copied().unwrap_or(false);
                q.mul_q13 = q.op == ScalarOp::Mul
                    && q.k == FRAC_BITS
                    && q.lo == -(ONE as i32)
                    && fin(q.src[0])
                    && fin(q.src[1]);
                finished[q.dst as usize] = op.finish != Finish::Raw;
                ops.push(q);
            }
            stages.push(QStage { ops });
        }
        #[cfg(target_arch = "x86_64")]
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let avx2 = false;
        #[cfg(target_arch = "x86_64")]
        let avx512 = avx2 && avx512::available();
        #[cfg(not(target_arch = "x86_64"))]
        let avx512 = false;
        LowpVm {
            loaded,
            stages,
            avx2,
            avx512,
        }
    }

    pub fn loaded(&self) -> &Loaded {
        &self.loaded
    }

    /// Working memory for one thread, with constants and params in place.
    pub fn scratch(&self, inputs: &dyn BatchInputs) -> LowpScratch {
        let mut slots = vec![[0; BATCH]; self.loaded.slot_count.max(1)];
        for &(s, v) in &self.loaded.consts {
            if let Some(slot) = slots.get_mut(s as usize) {
                *slot = [quantize_wide(v); BATCH];
            }
        }
        for &(s, p, c) in &self.loaded.params {
            if let Some(slot) = slots.get_mut(s as usize) {
                *slot = [quantize(inputs.param(p)[c as usize & 3]); BATCH];
            }
        }
        slots[ZERO as usize] = [0; BATCH];
        LowpScratch {
            slots,
            bufs: Box::new(Bufs {
                coords: [[0.0; BATCH]; 4],
                tmp: [[0.0; BATCH]; 4],
                qtmp: [[0; BATCH]; 4],
            }),
        }
    }

    /// Shade fragments `frags` into `out` (one RGBA per fragment, clamped to [0, 1]); an
    /// `out` shorter than `frags` is refused before anything is shaded, as by [`Vm::run`].
    ///
    /// [`Vm::run`]: crate::exec::Vm::run
    pub fn run(
        &self,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) -> Result<(), OutputTooShort> {
        // run_with refuses a short output before it shades anything.
        let mut scratch = self.scratch(inputs);
        self.run_with(&mut scratch, inputs, frags, out)
    }

    /// As [`LowpVm::run`], reusing `scratch` (made by [`LowpVm::scratch`]).
    pub fn run_with(
        &self,
        scratch: &mut LowpScratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) -> Result<(), OutputTooShort> {
        room_for(&frags, out)?;
        if scratch.slots.len() < self.loaded.slot_count.max(1) {
            *scratch = self.scratch(inputs);
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx512 && self.avx2 {
            // SAFETY: `avx512` is set only when the CPU reported AVX-512F and AVX-512BW,
            // `avx2` only when it reported AVX2.
            unsafe { self.run_avx512(scratch, inputs, frags, out) };
            return Ok(());
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only when the CPU reported AVX2.
            unsafe { self.run_avx2(scratch, inputs, frags, out) };
            return Ok(());
        }
        self.run_batches::<false, false>(scratch, inputs, frags, out);
        Ok(())
    }

    /// The batch loop compiled for AVX-512BW (and AVX2, whose kernels it also calls).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f,avx512bw")]
    unsafe fn run_avx512(
        &self,
        scratch: &mut LowpScratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        self.run_batches::<true, true>(scratch, inputs, frags, out);
    }

    /// The batch loop compiled for AVX2: every lane loop is inlined into it.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(
        &self,
        scratch: &mut LowpScratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        self.run_batches::<true, false>(scratch, inputs, frags, out);
    }

    /// `AVX2`: the copy inside [`LowpVm::run_avx2`] or [`LowpVm::run_avx512`], which may
    /// call AVX2 kernels; `AVX512`: the copy inside `run_avx512`, which may call AVX-512BW
    /// kernels (always with `AVX2`).
    #[inline(always)]
    fn run_batches<const AVX2: bool, const AVX512: bool>(
        &self,
        scratch: &mut LowpScratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        let n = frags.len().min(out.len());
        let mut done = 0;
        let LowpScratch { slots, bufs } = scratch;
        while done < n {
            let m = (n - done).min(BATCH);
            let start = frags.start + done;
            self.batch::<AVX2, AVX512>(
                slots,
                inputs,
                start..start + m,
                &mut out[done..done + m],
                bufs,
            );
            done += m;
        }
    }

    /// Shade `out.len()` fragments starting at fragment 0 over the rayon pool.
    pub fn run_parallel(&self, inputs: &dyn BatchInputs, out: &mut [[f32; 4]]) {
        crate::exec::par_chunks(
            out,
            || self.scratch(inputs),
            // Each chunk's range is its own length: never short.
            |scratch, frags, chunk| {
                let _ = self.run_with(scratch, inputs, frags, chunk);
            },
        );
    }

    #[inline(always)]
    fn batch<const AVX2: bool, const AVX512: bool>(
        &self,
        slots: &mut [QLane],
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
        bufs: &mut Bufs,
    ) {
        let Bufs { coords, tmp, qtmp } = bufs;
        for (stage, qstage) in self.loaded.stages.iter().zip(&self.stages) {
            // The coordinate set `coords` holds: inputs at equal coordinates are adjacent
            // (`compact`), so each set is gathered once per stage.
            let mut held = None;
            for inp in &stage.inputs {
                fetch(
                    inp.fetch,
                    slots,
                    inputs,
                    frags.clone(),
                    (coords, &mut held),
                    tmp,
                    qtmp,
                );
                for (c, s) in inp.slots.iter().enumerate() {
                    if let Some(dst) = s.and_then(|s| slots.get_mut(s as usize)) {
                        *dst = qtmp[c];
                    }
                }
            }
            for op in &qstage.ops {
                exec::<AVX2, AVX512>(op, slots);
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
        // The output rule in i16 (`fragment_component(dequantize(q))` is
        // `dequantize(clamp(q, 0, ONE))`: the conversion is exact and monotone), one
        // conversion per lane into `tmp`, then interleaved; the AVX2 copy interleaves the
        // i16 lanes first and converts whole pixels.
        let lanes = result.map(|s| slots.get(s as usize).unwrap_or(&slots[0]));
        #[cfg(target_arch = "x86_64")]
        if AVX512 {
            // SAFETY: AVX512 is true only inside `run_avx512`, run only when the CPU has
            // AVX-512F and AVX-512BW.
            unsafe { avx512::store_rgba(lanes, out) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: AVX2 is true only inside `run_avx2`, run only when the CPU has AVX2.
            unsafe { avx2::store_rgba(lanes, out) };
            return;
        }
        for (c, src) in lanes.into_iter().enumerate() {
            for (d, &q) in tmp[c].iter_mut().zip(src) {
                *d = dequantize(q.clamp(0, ONE));
            }
        }
        for (px, i) in out.iter_mut().zip(0..BATCH) {
            *px = [tmp[0][i], tmp[1][i], tmp[2][i], tmp[3][i]];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX-512 and AVX2 copies of the batch loop (mulhrs kernels, the narrow ops, the
    /// interleaving store) give the bits of the portable one, on full and partial batches.
    #[test]
    fn the_vector_loops_equal_the_portable_loop() {
        const PROGRAM: &str = "texshade bytecode 1
machine banks 8 regs 8 latency 1 2 3 input 1
texture a
texture b
stage one ii 8 length 8
  const b7r7 = -0.5
  input @0 texture a set 0 -> b0r0 b1r0 b2r0 b3r0
  input @1 texture b set 1 -> b4r0 b5r0 b6r0 b0r1
  @2 mul.s0 b1r1, b0r0, b4r0 | mul.s3 b2r1, b1r0, b5r0 | add.s1 b3r1, b2r0, b7r7 | mul.raw b4r1, b3r0, b0r1
  @3 mul.s0 b5r1, b3r1, b6r0 | mad.s-1 b6r1, b4r1, b2r0, b1r0
  result @5 -> b1r1 b2r1 b5r1 b6r1
end
output 0
";
        let bc = crate::bytecode::text::assemble(PROGRAM).expect("assembles");
        let fast = LowpVm::new(&bc);
        let slow = LowpVm {
            avx2: false,
            avx512: false,
            ..fast.clone()
        };
        let avx2_only = LowpVm {
            avx512: false,
            ..fast.clone()
        };
        assert!(fast.stages[0].ops.iter().any(|q| q.mul_q13));
        let inputs = Wavy;
        let n = 2 * BATCH + 13;
        let (mut a, mut b, mut c) = (
            vec![[0.0f32; 4]; n],
            vec![[0.0f32; 4]; n],
            vec![[0.0f32; 4]; n],
        );
        fast.run(&inputs, 5..5 + n, &mut a).unwrap();
        slow.run(&inputs, 5..5 + n, &mut b).unwrap();
        avx2_only.run(&inputs, 5..5 + n, &mut c).unwrap();
        for i in 0..n {
            let want = b[i].map(f32::to_bits);
            assert_eq!(a[i].map(f32::to_bits), want, "fastest copy, fragment {i}");
            assert_eq!(c[i].map(f32::to_bits), want, "avx2 copy, fragment {i}");
        }
        assert!(a.iter().flatten().any(|&x| x > 0.0 && x < 1.0));
    }

    /// Inputs that vary per fragment and cover [-1.2, 1.2].
    struct Wavy;

    fn wavy(seed: u32, frags: &Range<usize>, out: &mut Lanes4) {
        for (c, lane) in out.iter_mut().enumerate() {
            for (i, x) in lane.iter_mut().enumerate() {
                let h = ((frags.start + i) as u32
                    ^ (seed * 4 + c as u32).wrapping_mul(0x9E37_79B9))
                .wrapping_mul(0x85EB_CA6B);
                *x = (h >> 8) as f32 / (1u32 << 24) as f32 * 2.4 - 1.2;
            }
        }
    }

    impl BatchInputs for Wavy {
        fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
            wavy(set, &frags, out);
        }
        fn sample(
            &self,
            tex: u16,
            _c: crate::exec::Coords<'_>,
            frags: Range<usize>,
            out: &mut Lanes4,
        ) {
            wavy(10 + tex as u32, &frags, out);
        }
        fn sample_depth(
            &self,
            _t: u16,
            _c: crate::exec::Coords<'_>,
            _f: Range<usize>,
            out: &mut crate::exec::Lane,
        ) {
            *out = [0.0; BATCH];
        }
        fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
            wavy(20 + light, &frags, out);
        }
        fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
            wavy(30, &frags, out);
        }
        fn param(&self, _p: u16) -> [f32; 4] {
            [0.5; 4]
        }
    }
}
