//! The fast engines: the compiled program on the batched bytecode VM
//! ([`texshade_vm::exec::Vm`], highp, bit-exact with the naive engine) or on the Q2.13
//! fixed-point VM ([`texshade_vm::exec::lowp::LowpVm`], within the compiler's bound).
//!
//! Both read a [`FragmentBatch`] through [`BatchInputs`]: coordinate sets, lights and the
//! vertex colour are copied column by column straight from the batch's arrays, and
//! textures are sampled lane by lane at whatever coordinates the VM hands over (the
//! interpolated set, or the output of an earlier stage after a `texgen`), with the
//! texture's filter and constants decided once per call ([`Texture::sample_lanes`]).

use std::ops::Range;
use std::sync::Mutex;

use texshade_compiler::lowp::{eligible, LowpBound};
use texshade_compiler::machine::Machine;
use texshade_compiler::{compile, Compiled};
use texshade_vm::exec::lowp::{quantize, quantize_lanes, LowpScratch, LowpVm, QLanes4};
use texshade_vm::exec::{BatchInputs, Lane, Lanes4, OutputTooShort, Rows, Scratch, Vm, BATCH};

use crate::batch::{Columns4, FragmentBatch};
use crate::engine::{Binding, ShadeEngine, ShadeError};
use crate::texture::Texture;

/// A batch and the resources of its shader, as the VM reads them.
struct Inputs<'a> {
    batch: &'a FragmentBatch,
    binding: &'a Binding,
}

/// Rows `frags` of `cols` into the first lanes of `out`; zeros when `cols` is absent
/// or shorter (as the naive engine reads a missing column).
#[inline]
fn copy_rows(cols: Option<&Columns4>, frags: Range<usize>, out: &mut Lanes4) {
    let n = frags.len().min(BATCH);
    for (k, lane) in out.iter_mut().enumerate() {
        let dst = &mut lane[..n];
        match cols.and_then(|c| c[k].get(frags.start..frags.start + n)) {
            Some(src) => dst.copy_from_slice(src),
            None => dst.fill(0.0),
        }
    }
}

/// Rows `frags` of `cols` into the first lanes of `out` in Q2.13 ([`quantize`] of each
/// value, as the default fixed-point methods give it), without an f32 copy in between; the
/// loop compiled for AVX-512 or AVX2 where the CPU has them (it was 5.5 % of a lowp frame
/// of fig2 in SSE2, `perf record`).
fn quantize_rows(cols: Option<&Columns4>, frags: Range<usize>, out: &mut QLanes4) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F.
            return unsafe { quantize_rows_avx512(cols, frags, out) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { quantize_rows_avx2(cols, frags, out) };
        }
    }
    quantize_rows_in(cols, frags, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn quantize_rows_avx512(cols: Option<&Columns4>, frags: Range<usize>, out: &mut QLanes4) {
    quantize_rows_in(cols, frags, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn quantize_rows_avx2(cols: Option<&Columns4>, frags: Range<usize>, out: &mut QLanes4) {
    quantize_rows_in(cols, frags, out)
}

#[inline(always)]
fn quantize_rows_in(cols: Option<&Columns4>, frags: Range<usize>, out: &mut QLanes4) {
    let n = frags.len().min(BATCH);
    for (k, lane) in out.iter_mut().enumerate() {
        let dst = &mut lane[..n];
        match cols.and_then(|c| c[k].get(frags.start..frags.start + n)) {
            Some(src) => {
                for (d, &x) in dst.iter_mut().zip(src) {
                    *d = quantize(x);
                }
            }
            None => dst.fill(0),
        }
    }
}

impl Inputs<'_> {
    fn texture(&self, tex: u16) -> Option<&Texture> {
        self.binding.textures.get(tex as usize).map(|t| t.as_ref())
    }

    /// The levels of detail of texture `tex` for fragments `frags`, if it has them.
    fn lod(&self, tex: u16, frags: &Range<usize>) -> Option<&[f32]> {
        self.batch
            .lod
            .get(tex as usize)
            .and_then(Option::as_ref)
            .and_then(|c| c.get(frags.start..))
    }
}

impl BatchInputs for Inputs<'_> {
    fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
        let cols = self.batch.coords.get(set as usize).and_then(Option::as_ref);
        copy_rows(cols, frags, out);
    }

    fn sample(&self, tex: u16, coords: &Lanes4, frags: Range<usize>, out: &mut Lanes4) {
        let n = frags.len().min(BATCH);
        let lod = self.lod(tex, &frags);
        if let Some(u) = self.binding.unorm8(tex as usize) {
            return u.sample_lanes(coords, n, lod, out);
        }
        match self.texture(tex) {
            Some(t) => t.sample_lanes(coords, n, lod, out),
            None => out.iter_mut().for_each(|l| l[..n].fill(0.0)),
        }
    }

    /// Under the `unorm8` precision, an 8-bit texture's lookups come to lowp in Q2.13
    /// straight from the filtered bytes (no f32 values, no conversion): the nearest Q2.13
    /// value of what [`BatchInputs::sample`] gives, as the fixed-point contract asks.
    fn sample_q(&self, tex: u16, coords: &Lanes4, frags: Range<usize>, out: &mut QLanes4) {
        let n = frags.len().min(BATCH);
        match self.binding.unorm8(tex as usize) {
            Some(u) => u.sample_lanes_q(coords, n, self.lod(tex, &frags), out),
            None => {
                let mut tmp = [[0.0; BATCH]; 4];
                self.sample(tex, coords, frags, &mut tmp);
                quantize_lanes(&tmp, out);
            }
        }
    }

    fn coord_set_q(&self, set: u32, frags: Range<usize>, out: &mut QLanes4) {
        let cols = self.batch.coords.get(set as usize).and_then(Option::as_ref);
        quantize_rows(cols, frags, out);
    }

    fn light_q(&self, light: u32, frags: Range<usize>, out: &mut QLanes4) {
        let cols = self
            .batch
            .lights
            .get(light as usize)
            .and_then(Option::as_ref);
        quantize_rows(cols, frags, out);
    }

    fn color_q(&self, frags: Range<usize>, out: &mut QLanes4) {
        quantize_rows(self.batch.color.as_ref(), frags, out);
    }

    fn sample_depth(&self, tex: u16, coords: &Lanes4, frags: Range<usize>, out: &mut Lane) {
        let n = frags.len().min(BATCH);
        match self.texture(tex) {
            Some(t) => t.sample_depth_lanes(coords, n, out),
            None => out[..n].fill(0.0),
        }
    }

    fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
        let cols = self
            .batch
            .lights
            .get(light as usize)
            .and_then(Option::as_ref);
        copy_rows(cols, frags, out);
    }

    fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
        copy_rows(self.batch.color.as_ref(), frags, out);
    }

    /// A full batch's rows of a coordinate set, light or the colour, in place: the highp
    /// VM clamps them into its slots without copying them first (`copy_rows` was 3
    /// instructions per fragment and column set, 9 % of the shadow case's frame with its
    /// four lights and four sets). A partial batch is copied.
    fn rows(&self, of: Rows, frags: Range<usize>) -> Option<[Option<&Lane>; 4]> {
        if frags.len() != BATCH {
            return None;
        }
        let cols = match of {
            Rows::Set(k) => self.batch.coords.get(k as usize),
            Rows::Light(l) => self.batch.lights.get(l as usize),
            Rows::Color => Some(&self.batch.color),
        };
        let Some(cols) = cols.and_then(Option::as_ref) else {
            return Some([None; 4]);
        };
        // As `copy_rows`: a column absent or shorter than the batch reads zeros.
        let row = |k: usize| cols[k].get(frags.clone()).and_then(|r| r.try_into().ok());
        Some([row(0), row(1), row(2), row(3)])
    }

    fn param(&self, param: u16) -> [f32; 4] {
        self.binding
            .params
            .get(param as usize)
            .copied()
            .unwrap_or([0.0; 4])
    }
}

/// Working memory of an engine's VM, kept between calls: making it (slot arrays,
/// constants and params in place) cost about as much as shading a VM batch of Figure 2,
/// and the rasteriser calls an engine every few VM batches. Each rendering thread takes
/// one out for the call and puts it back; a scratch is only ever used by the engine
/// that made it (its constants and params are that engine's).
struct ScratchPool<T>(Mutex<Vec<T>>);

impl<T> ScratchPool<T> {
    fn new() -> ScratchPool<T> {
        ScratchPool(Mutex::new(Vec::new()))
    }

    fn take(&self) -> Option<T> {
        self.0.lock().ok().and_then(|mut v| v.pop())
    }

    fn put(&self, s: T) {
        if let Ok(mut v) = self.0.lock() {
            v.push(s);
        }
    }
}

impl<T> Clone for ScratchPool<T> {
    /// A clone starts with no scratch of its own.
    fn clone(&self) -> ScratchPool<T> {
        ScratchPool::new()
    }
}

impl<T> std::fmt::Debug for ScratchPool<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ScratchPool")
    }
}

fn compiled(binding: &Binding) -> Result<Compiled, ShadeError> {
    compile(&binding.program, &Machine::default()).map_err(ShadeError::Compile)
}

/// The compiled program on the highp batched VM: the same colours as
/// [`crate::engine::NaiveEngine`], bit for bit.
#[derive(Clone, Debug)]
pub struct VmEngine {
    pub binding: Binding,
    vm: Vm,
    scratch: ScratchPool<Scratch>,
}

impl VmEngine {
    /// Compile the bound program for the default machine.
    pub fn new(binding: Binding) -> Result<VmEngine, ShadeError> {
        let c = compiled(&binding)?;
        Ok(VmEngine {
            vm: Vm::new(&c.bytecode),
            binding,
            scratch: ScratchPool::new(),
        })
    }
}

fn check_len(batch: &FragmentBatch, out: &[[f32; 4]]) -> Result<usize, ShadeError> {
    let n = batch.len;
    if out.len() < n {
        return Err(ShadeError::Output {
            room: out.len(),
            fragments: n,
        });
    }
    Ok(n)
}

/// Shade `batch` with `binding`'s textures and params on a VM, given by its `scratch` and
/// `run_with` (the same calls on both VMs, each in its own number format), in a scratch
/// of `pool` (made when none is free, kept for the next call).
fn shade_on<T>(
    binding: &Binding,
    pool: &ScratchPool<T>,
    batch: &FragmentBatch,
    out: &mut [[f32; 4]],
    scratch: impl FnOnce(&dyn BatchInputs) -> T,
    run_with: impl FnOnce(
        &mut T,
        &dyn BatchInputs,
        Range<usize>,
        &mut [[f32; 4]],
    ) -> Result<(), OutputTooShort>,
) -> Result<(), ShadeError> {
    let n = check_len(batch, out)?;
    let inputs = Inputs { batch, binding };
    let mut s = pool.take().unwrap_or_else(|| scratch(&inputs));
    let ran = run_with(&mut s, &inputs, 0..n, &mut out[..n]);
    pool.put(s);
    ran.map_err(ShadeError::from)
}

impl ShadeEngine for VmEngine {
    fn shade(&self, batch: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
        shade_on(
            &self.binding,
            &self.scratch,
            batch,
            out,
            |i| self.vm.scratch(i),
            |s, i, f, o| self.vm.run_with(s, i, f, o),
        )
    }

    fn reads_window(&self) -> bool {
        false
    }
}

/// The compiled program on the Q2.13 fixed-point VM. Only programs the compiler finds
/// eligible run on it; every colour component is then within [`LowpEngine::bound`] of
/// the highp (and so the naive) result.
#[derive(Clone, Debug)]
pub struct LowpEngine {
    pub binding: Binding,
    vm: LowpVm,
    bound: LowpBound,
    scratch: ScratchPool<LowpScratch>,
}

impl LowpEngine {
    /// Compile the bound program and check that it may run in lowp.
    pub fn new(binding: Binding) -> Result<LowpEngine, ShadeError> {
        let c = compiled(&binding)?;
        let bound = eligible(&c.scalar).map_err(ShadeError::Lowp)?;
        Ok(LowpEngine {
            vm: LowpVm::new(&c.bytecode),
            bound,
            binding,
            scratch: ScratchPool::new(),
        })
    }

    /// The guaranteed largest |lowp - highp| of a colour component, in [0, 1] units.
    pub fn bound(&self) -> LowpBound {
        self.bound
    }
}

impl ShadeEngine for LowpEngine {
    fn shade(&self, batch: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
        shade_on(
            &self.binding,
            &self.scratch,
            batch,
            out,
            |i| self.vm.scratch(i),
            |s, i, f, o| self.vm.run_with(s, i, f, o),
        )
    }

    fn reads_window(&self) -> bool {
        false
    }
}
