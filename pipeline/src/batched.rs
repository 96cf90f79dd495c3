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
use texshade_vm::exec::{BatchInputs, Lane, Lanes4, OutputTooShort, Scratch, Vm, BATCH};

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
    use std::path::Path;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::Arc;

    use super::*;
    use crate::render::{render_with, RenderOptions, Shading};
    use crate::scene::Scene;
    use crate::texture::Precision;

    /// The highp VM over inputs that sample every texture both ways, check each lookup of
    /// an 8-bit texture against the `exact` one within its view's bound, and hand the VM
    /// the unorm8 values (so dependent lookups follow the unorm8 render).
    struct Checked {
        vm: Vm,
        exact: Binding,
        fast: Binding,
        lookups: Arc<AtomicU64>,
        worst: Arc<AtomicU64>,
    }

    struct Both<'a> {
        exact: Inputs<'a>,
        fast: Inputs<'a>,
        engine: &'a Checked,
    }

    impl BatchInputs for Both<'_> {
        fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
            self.fast.coord_set(set, frags, out)
        }
        fn sample(&self, tex: u16, coords: &Lanes4, frags: Range<usize>, out: &mut Lanes4) {
            let n = frags.len().min(BATCH);
            self.fast.sample(tex, coords, frags.clone(), out);
            let Some(view) = self.fast.binding.unorm8(tex as usize) else {
                return;
            };
            let mut exact = [[0.0; BATCH]; 4];
            self.exact.sample(tex, coords, frags, &mut exact);
            let bound = view.bound();
            for (e, u) in exact.iter().zip(out.iter()) {
                for (e, u) in e[..n].iter().zip(&u[..n]) {
                    if !e.is_finite() {
                        continue;
                    }
                    let d = (e - u).abs();
                    assert!(d <= bound, "texture {tex}: {u} vs exact {e}, bound {bound}");
                    self.engine
                        .worst
                        .fetch_max((d / bound * 1e6) as u64, Ordering::Relaxed);
                }
            }
            self.engine.lookups.fetch_add(n as u64, Ordering::Relaxed);
        }
        fn sample_depth(&self, tex: u16, coords: &Lanes4, frags: Range<usize>, out: &mut Lane) {
            self.fast.sample_depth(tex, coords, frags, out)
        }
        fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
            self.fast.light(light, frags, out)
        }
        fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
            self.fast.color(frags, out)
        }
        fn param(&self, param: u16) -> [f32; 4] {
            self.fast.param(param)
        }
    }

    impl ShadeEngine for Checked {
        fn shade(&self, batch: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
            let n = check_len(batch, out)?;
            let inputs = Both {
                exact: Inputs {
                    batch,
                    binding: &self.exact,
                },
                fast: Inputs {
                    batch,
                    binding: &self.fast,
                },
                engine: self,
            };
            Ok(self.vm.run(&inputs, 0..n, &mut out[..n])?)
        }
        fn reads_window(&self) -> bool {
            false
        }
    }

    fn example(name: &str) -> Scene {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenes");
        Scene::load(&dir.join(name)).unwrap()
    }

    /// Every texture lookup of the example scenes' renders that the `unorm8` precision
    /// changes is within the stated bound of the exact one. (Not fig6: its R = 16 fits
    /// take minutes in a debug build; its textures are the 8-bit factors of brdf-trio.)
    #[test]
    fn every_example_scene_samples_within_the_bound() {
        let mut checked_somewhere = 0;
        for name in [
            "peer-fig2.toml",
            "brdf-trio.toml",
            "fig1.toml",
            "fig7.toml",
            "bump-env.toml",
            "shadows-pcf.toml",
            "obj.toml",
        ] {
            let scene = example(name);
            let lookups = Arc::new(AtomicU64::new(0));
            let worst = Arc::new(AtomicU64::new(0));
            let engines: Vec<Box<dyn ShadeEngine>> = scene
                .materials
                .iter()
                .map(|m| {
                    let mut fast = m.binding.clone();
                    fast.set_sampler(Precision::Unorm8);
                    let mut exact = m.binding.clone();
                    exact.set_sampler(Precision::Exact);
                    Box::new(Checked {
                        vm: Vm::new(&compiled(&exact).unwrap().bytecode),
                        exact,
                        fast,
                        lookups: lookups.clone(),
                        worst: worst.clone(),
                    }) as Box<dyn ShadeEngine>
                })
                .collect();
            let shading = Shading::PerFragment(engines);
            let opts = RenderOptions {
                size: Some((48, 40)),
                ..Default::default()
            };
            render_with(&scene, &shading, &opts).unwrap();
            if lookups.load(Ordering::Relaxed) > 0 {
                checked_somewhere += 1;
                // Not vacuous: some lookup comes within sight of the bound.
                let w = worst.load(Ordering::Relaxed) as f64 / 1e6;
                assert!(w > 0.05, "{name}: worst {w} of the bound");
            }
        }
        // peer-fig2's PNGs and the 8-bit BRDF factors of brdf-trio and fig1.
        assert!(checked_somewhere >= 3, "{checked_somewhere}");
    }

    /// Under unorm8 the lowp engine reads the filtered bytes as Q2.13 directly; its image
    /// stays within its bound of the highp engine's at the same precision.
    #[test]
    fn lowp_reads_unorm8_within_its_bound_of_highp() {
        let mut scene = example("peer-fig2.toml");
        scene.set_sampler(Precision::Unorm8);
        let b = &scene.materials[0].binding;
        assert!((0..4).all(|t| b.unorm8(t).is_some()));
        let bound = LowpEngine::new(b.clone()).unwrap().bound().max_abs_error;
        let frame = |engine| {
            let opts = RenderOptions {
                size: Some((64, 64)),
                keep_f32: true,
                engine,
            };
            crate::render::render(&scene, &opts)
                .unwrap()
                .framebuffer
                .rgba32f
                .unwrap()
        };
        let (hi, lo) = (
            frame(crate::render::EngineKind::Vm),
            frame(crate::render::EngineKind::Lowp),
        );
        let worst = hi
            .iter()
            .zip(&lo)
            .flat_map(|(a, b)| (0..4).map(move |k| (a[k] - b[k]).abs()))
            .fold(0.0f32, f32::max);
        assert!(worst <= bound, "{worst} > {bound}");
        assert!(worst > 0.0);
    }
}
