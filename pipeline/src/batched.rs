//! The fast engines: the compiled program on the batched bytecode VM
//! ([`texshade_vm::exec::Vm`], highp, bit-exact with the naive engine) or on the Q2.13
//! fixed-point VM ([`texshade_vm::exec::lowp::LowpVm`], within the compiler's bound).
//!
//! Both read a [`FragmentBatch`] through [`BatchInputs`]: coordinate sets, lights and the
//! vertex colour are lent in place from the batch's arrays for a full batch
//! (`Inputs::rows`) and copied column by column for a partial one, and textures are
//! sampled lane by lane at whatever coordinates the VM hands over (the interpolated
//! set's rows, or the output of an earlier stage after a `texgen`), with the
//! texture's filter and constants decided once per call ([`Texture::sample_lanes`]).
//! The lookups of one coordinate set share its projection `(s/q, t/q)`, computed once per
//! batch into the VM's memo (`Inputs::sample_memo`; docs/perf.md, "The brdf case,
//! session 8": +10 % on the peer brdf case, whose six lookups divided by q each).

use std::ops::Range;
use std::sync::Mutex;

use texshade_compiler::lowp::{eligible, LowpBound};
use texshade_compiler::machine::Machine;
use texshade_compiler::{compile, Compiled};
use texshade_vm::exec::lowp::{quantize, quantize_lanes, LowpScratch, LowpVm, QLanes4};
use texshade_vm::exec::{
    BatchInputs, CoordMemo, Coords, Lane, Lanes4, OutputTooShort, Rows, Scratch, Vm, BATCH,
};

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

    fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4) {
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

    /// The lookups of a flat texture at a coordinate set share its projection: the first
    /// leaves `(s/q, t/q)` in the memo ([`Texture::project_lanes`]) and every lookup
    /// samples there instead of at `(s, t, q)`, so a set's division by q runs once per
    /// batch, not once per lookup (Figure 6's BRDF divides two sets for six lookups).
    /// Exact: [`Texture::reads_projected`] says why a flat texture's value at the
    /// projected coordinates is its value at the set's, for every q (0, negative, NaN,
    /// infinite included); the memo is only ever filled with that projection. `unorm8`
    /// views and environment maps sample at the set's coordinates as before.
    fn sample_memo(
        &self,
        tex: u16,
        coords: Coords<'_>,
        memo: &mut CoordMemo,
        frags: Range<usize>,
        out: &mut Lanes4,
    ) {
        let n = frags.len().min(BATCH);
        match self.texture(tex) {
            Some(t) if t.reads_projected() && self.binding.unorm8(tex as usize).is_none() => {
                let project = |m: &mut Lanes4| Texture::project_lanes(coords, n, m);
                // Textures of one size at one coordinate set share their texel positions
                // too (fig2's a and c, b and d): the first lookup keeps them.
                if let Some(key) = t.position_key() {
                    let mut first = false;
                    let key = key | (n as u64) << 48;
                    let (uv, kept, word) = memo.derived(project, key, |uv, kept| {
                        first = true;
                        t.sample_lanes_keeping(uv.each_ref(), n, kept, out)
                    });
                    if !first {
                        t.sample_lanes_kept(uv.each_ref(), kept, word, n, out);
                    }
                    return;
                }
                let uv = memo.get_or_fill(project);
                t.sample_lanes(uv.each_ref(), n, self.lod(tex, &frags), out)
            }
            _ => self.sample(tex, coords, frags, out),
        }
    }

    /// Under the `unorm8` precision, an 8-bit texture's lookups come to lowp in Q2.13
    /// straight from the filtered bytes (no f32 values, no conversion): the nearest Q2.13
    /// value of what [`BatchInputs::sample`] gives, as the fixed-point contract asks.
    fn sample_q(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut QLanes4) {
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

    fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane) {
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
    /// four lights and four sets), and samples at a set's rows where they lie (copying
    /// them was another 9 % of that frame, in callgrind). A partial batch is copied.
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

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::texture::{Filter, Format, Precision, Shape, Wrap};

    /// Figure 6's factors (16x16 clamp, unsigned and signed), a power-of-two repeat one
    /// (the tuned RGBA8 path), a float trilinear one (its LOD column read) and a cube map
    /// (looked up by direction: never projected).
    fn textures() -> Vec<Arc<Texture>> {
        let bytes = |n: u32, seed: u32| -> Vec<u8> {
            (0..n * n * 4)
                .map(|i| (i.wrapping_mul(2_654_435_761).wrapping_add(seed) >> 13) as u8)
                .collect()
        };
        let rgba8 = |n, format, filter, wrap, seed| {
            Texture::from_rgba8(n, n, &bytes(n, seed), format, filter, wrap).unwrap()
        };
        let floats = (0..32 * 32)
            .map(|i| [(i % 7) as f32 * 0.3 - 1.0, (i % 5) as f32 * 0.2, 0.5, 1.0])
            .collect();
        let trilinear = Texture::new(
            32,
            32,
            floats,
            Format::Float,
            Filter::Trilinear,
            Wrap::Repeat,
        )
        .unwrap();
        let mut cube = rgba8(4, Format::Unsigned, Filter::Bilinear, Wrap::Clamp, 9);
        cube.levels[0] = crate::texture::Level {
            width: 4,
            height: 24,
            texels: (0..96).map(|i| [i as f32 / 96.0, 0.5, 0.25, 1.0]).collect(),
        };
        cube.packed = None;
        cube.shape = Shape::Cube;
        vec![
            rgba8(16, Format::Unsigned, Filter::Bilinear, Wrap::Clamp, 1),
            rgba8(16, Format::Signed, Filter::Bilinear, Wrap::Clamp, 2),
            rgba8(8, Format::Unsigned, Filter::Bilinear, Wrap::Repeat, 3),
            rgba8(16, Format::Signed, Filter::Nearest, Wrap::Repeat, 4),
            trilinear,
            cube,
            // Two more power-of-two repeat RGBA8 textures: one of texture 2's size (its
            // lookups share texture 2's positions), one of another.
            rgba8(8, Format::Unsigned, Filter::Bilinear, Wrap::Repeat, 5),
            rgba8(16, Format::Unsigned, Filter::Bilinear, Wrap::Repeat, 6),
        ]
        .into_iter()
        .map(Arc::new)
        .collect()
    }

    /// Coordinates at q of every sign and class (0, -0, NaN, infinities, tiny, huge, 1),
    /// with s and t scaled by q where it is finite so most lookups land on the texture.
    fn batch(n: usize, textures: usize) -> FragmentBatch {
        const QS: [f32; 14] = [
            3.6,
            -3.8,
            0.0,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1.0,
            1e-30,
            -1e-30,
            1e30,
            f32::MIN_POSITIVE,
            0.5,
            2.0,
        ];
        let mut cols: Columns4 = std::array::from_fn(|_| Vec::new());
        for i in 0..n {
            let q = QS[i % QS.len()];
            let scale = if q.is_finite() && q != 0.0 { q } else { 1.0 };
            let h = (i as u32).wrapping_mul(0x9E37_79B9);
            let (s, t) = (
                (h >> 8) as f32 / 16_777_216.0,
                (h & 0xffff) as f32 / 65536.0,
            );
            cols[0].push((s * 1.4 - 0.2) * scale);
            cols[1].push((t * 1.4 - 0.2) * scale);
            cols[2].push(0.5 - s);
            cols[3].push(q);
        }
        let mut lod = vec![None; textures];
        lod[4] = Some((0..n).map(|i| (i % 11) as f32 * 0.45 - 0.5).collect());
        FragmentBatch {
            len: n,
            x: vec![0; n],
            y: vec![0; n],
            depth: vec![0.5; n],
            coords: vec![Some(cols)],
            lights: Vec::new(),
            color: None,
            lod,
        }
    }

    /// The lookups of one coordinate set through one memo (the first fills it with the
    /// projection, the rest reuse it) give the bits of a lookup each at the set's own
    /// coordinates, at both sampler precisions, for full and partial batches, with the
    /// textures in either order (a cube map or an `unorm8` view first leaves the memo
    /// empty), and power-of-two RGBA8 textures of one size sharing their texel
    /// positions, another size between them. And the memo is read: a memo filled with
    /// other coordinates changes what a flat texture's lookup gives.
    #[test]
    fn shared_projection_gives_the_bits_of_per_lookup_projection() {
        let textures = textures();
        for precision in [Precision::Exact, Precision::Unorm8] {
            let mut binding = Binding {
                program: Default::default(),
                textures: textures.clone(),
                params: Vec::new(),
                sampler: Default::default(),
            };
            binding.set_sampler(precision);
            let b = batch(3 * BATCH + 5, textures.len());
            let inputs = Inputs {
                batch: &b,
                binding: &binding,
            };
            let all = textures.len() as u16;
            let orders: [Vec<u16>; 3] = [
                (0..all).collect(),
                (0..all).rev().collect(),
                vec![2, 6, 7, 2, 6, 0, 6, 7, 7, 2],
            ];
            for order in &orders {
                for start in (0..b.len).step_by(BATCH) {
                    let frags = start..(start + BATCH).min(b.len);
                    let n = frags.len();
                    let mut coords = [[0.0; BATCH]; 4];
                    inputs.coord_set(0, frags.clone(), &mut coords);
                    let mut memo = CoordMemo::new();
                    for &tex in order {
                        let (mut want, mut got) = ([[0.0; BATCH]; 4], [[0.0; BATCH]; 4]);
                        inputs.sample(tex, coords.each_ref(), frags.clone(), &mut want);
                        inputs.sample_memo(
                            tex,
                            coords.each_ref(),
                            &mut memo,
                            frags.clone(),
                            &mut got,
                        );
                        for c in 0..4 {
                            for i in 0..n {
                                assert_eq!(
                                    got[c][i].to_bits(),
                                    want[c][i].to_bits(),
                                    "{precision:?} texture {tex} lane {} channel {c}: \
                                     coords {:?}",
                                    start + i,
                                    [coords[0][i], coords[1][i], coords[2][i], coords[3][i]],
                                );
                            }
                        }
                    }
                }
            }
        }
        // A stale memo (another set's projection) is what the lookup reads.
        let binding = Binding {
            program: Default::default(),
            textures,
            params: Vec::new(),
            sampler: Default::default(),
        };
        let b = batch(BATCH, binding.textures.len());
        let inputs = Inputs {
            batch: &b,
            binding: &binding,
        };
        let mut coords = [[0.0; BATCH]; 4];
        inputs.coord_set(0, 0..BATCH, &mut coords);
        let mut memo = CoordMemo::new();
        memo.get_or_fill(|m| *m = [[0.3; BATCH], [0.7; BATCH], [0.0; BATCH], [1.0; BATCH]]);
        let (mut fresh, mut stale) = ([[0.0; BATCH]; 4], [[0.0; BATCH]; 4]);
        inputs.sample(1, coords.each_ref(), 0..BATCH, &mut fresh);
        inputs.sample_memo(1, coords.each_ref(), &mut memo, 0..BATCH, &mut stale);
        assert_ne!(fresh, stale);
        assert!(stale[0].iter().all(|&x| x == stale[0][0]));
    }
}
