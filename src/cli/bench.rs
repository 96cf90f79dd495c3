//! `texshade bench FILE`: the engines side by side on the same fragments.
//!
//! Every engine shades fragments `0..N` of [`Procedural`] inputs (textures are cheap
//! functions of the coordinates, coordinates vary per fragment) in one process, timed
//! after one warm-up pass (one thread: the thread's CPU time, so that other processes
//! holding the core are not counted; more threads: the wall clock): `ROUNDS` (5) rounds that take the engines in
//! turn, each engine's fastest round reported (a shared machine only ever slows a round
//! down; one round per engine, as before, gave lowp/vm anywhere from 1.3x to 2.2x on
//! Figure 2 under a load of 10 on 2 cores). Before any number is printed the results
//! are compared: the highp VM must equal the naive interpreter bit for bit, and lowp
//! must stay within the error bound the compiler proved for the program.

use std::ops::Range;
use std::time::{Duration, Instant};

use texshade_compiler::machine::Machine;
use texshade_compiler::{compile, lowp};
use texshade_vm::exec::lowp::{quantize, LowpVm, QLanes4, ONE};
use texshade_vm::exec::{BatchInputs, Lane, Lanes4, Vm, BATCH};
use texshade_vm::{FragmentInputs, Limits, ParamId, Program, TexId};

use super::bench_tape::{FragmentTape, Recorder, Tape, WINDOW};
use super::source::Source;
use super::{CmdResult, Failure};

/// Procedural inputs: fragment `i` sits at pixel `(i mod 1024, i / 1024 mod 1024)` of a
/// 1024 x 1024 grid; every input is a few f32 operations on the pixel position or the
/// sampled coordinates, written once per component so that the per-fragment view
/// ([`Procedural::fragment`]) and the batched one give the same bits.
#[derive(Clone, Copy, Debug, Default)]
pub struct Procedural;

#[inline(always)]
fn pixel(i: usize) -> (f32, f32) {
    // Through i32 so the batched form vectorises (no u64 -> f32 conversion in SSE/AVX2).
    let i = i as u32;
    let u = ((i & 1023) as i32 as f32 + 0.5) * (1.0 / 1024.0);
    let v = (((i >> 10) & 1023) as i32 as f32 + 0.5) * (1.0 / 1024.0);
    (u, v)
}

impl Procedural {
    /// Coordinate set `set` of fragment `i`: signed positions, a product, and q > 0.
    #[inline(always)]
    pub fn coord(set: u32, i: usize) -> [f32; 4] {
        let (u, v) = pixel(i);
        let k = set as f32;
        [
            u * 2.0 - 1.0 + k * 0.125,
            v * 2.0 - 1.0 - k * 0.0625,
            u * v + k * 0.03125,
            1.0 + u * 0.5,
        ]
    }

    /// Colour texture `tex` at `c`: gradients and a product, some outside [-1, 1].
    #[inline(always)]
    pub fn texel(tex: u16, c: [f32; 4]) -> [f32; 4] {
        let t = tex as f32 * 0.125;
        [
            c[0] * (0.9 - t) + c[1] * 0.375,
            c[1] * 0.8 - c[0] * (0.25 + t),
            c[0] * c[1] * 1.5 + t,
            0.5 + c[0] * 0.5,
        ]
    }

    /// Depth texture `tex` at `c`: a tilted plane, unclamped.
    #[inline(always)]
    pub fn depth(tex: u16, c: [f32; 4]) -> f32 {
        c[2] * 0.75 + c[0] * 0.0625 + tex as f32 * 0.015625
    }

    #[inline(always)]
    pub fn light(light: u32, i: usize) -> [f32; 4] {
        let (u, v) = pixel(i);
        [
            0.5 + u * 0.375,
            0.25 + light as f32 * 0.125,
            0.75 - v * 0.5,
            1.0,
        ]
    }

    #[inline(always)]
    pub fn color(i: usize) -> [f32; 4] {
        let (u, v) = pixel(i);
        [u, v, 1.0 - u, 1.0]
    }

    pub fn param(param: u16) -> [f32; 4] {
        [0.25 + param as f32 * 0.125, 0.5, -0.25, 1.0]
    }

    /// The inputs of fragment `i`, for the naive interpreter.
    pub fn fragment(i: usize) -> ProceduralFragment {
        ProceduralFragment(i)
    }
}

/// One fragment of [`Procedural`].
#[derive(Clone, Copy, Debug)]
pub struct ProceduralFragment(pub usize);

impl FragmentInputs for ProceduralFragment {
    fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
        Procedural::texel(tex.0, coord)
    }
    fn sample_depth(&self, tex: TexId, coord: [f32; 4]) -> f32 {
        Procedural::depth(tex.0, coord)
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        Procedural::coord(set, self.0)
    }
    fn light(&self, light: u32) -> [f32; 4] {
        Procedural::light(light, self.0)
    }
    fn color(&self) -> [f32; 4] {
        Procedural::color(self.0)
    }
    fn param(&self, param: ParamId) -> [f32; 4] {
        Procedural::param(param.0)
    }
}

/// Run `f` compiled for AVX2 when the CPU has it (as the VM's batch loops are): every
/// input method goes through it, f32 and fixed point alike. No FMA, and Rust does not
/// contract `a * b + c`, so the values are the bits of the portable code.
#[inline(always)]
fn wide<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { avx2(f) };
        }
    }
    f()
}

/// Lane `i` of every component from `f(fragment)`; lanes past the batch get fragments
/// past the range (harmless: they are never written out).
// Structure-of-arrays transposes index several arrays by lane.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn per_lane(frags: &Range<usize>, out: &mut Lanes4, f: impl Fn(usize) -> [f32; 4]) {
    for i in 0..BATCH {
        let v = f(frags.start + i);
        for c in 0..4 {
            out[c][i] = v[c];
        }
    }
}

#[allow(clippy::needless_range_loop)]
impl BatchInputs for Procedural {
    fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
        wide(|| {
            per_lane(&frags, out, |i| Procedural::coord(set, i));
        })
    }
    fn sample(&self, tex: u16, coords: &Lanes4, _frags: Range<usize>, out: &mut Lanes4) {
        wide(|| {
            for i in 0..BATCH {
                let v = Procedural::texel(
                    tex,
                    [coords[0][i], coords[1][i], coords[2][i], coords[3][i]],
                );
                for c in 0..4 {
                    out[c][i] = v[c];
                }
            }
        })
    }
    fn sample_depth(&self, tex: u16, coords: &Lanes4, _frags: Range<usize>, out: &mut Lane) {
        wide(|| {
            for (i, d) in out.iter_mut().enumerate() {
                *d = Procedural::depth(
                    tex,
                    [coords[0][i], coords[1][i], coords[2][i], coords[3][i]],
                );
            }
        })
    }
    fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
        wide(|| {
            per_lane(&frags, out, |i| Procedural::light(light, i));
        })
    }
    fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
        wide(|| {
            per_lane(&frags, out, Procedural::color);
        })
    }
    fn param(&self, param: u16) -> [f32; 4] {
        Procedural::param(param)
    }

    // Fixed point for lowp: the same values as the f32 methods, quantized (the test
    // below checks every fragment of the grid), computed without f32 where the value is
    // exact in Q2.13, else converted in the loop that computes it.
    fn coord_set_q(&self, set: u32, frags: Range<usize>, out: &mut QLanes4) {
        // A closure this long is not inlined into `wide`'s AVX2 copy: a function is.
        #[inline(always)]
        fn lanes(set: u32, start: usize, out: &mut QLanes4) {
            let f = |i: usize| Procedural::coord(set, start + i);
            quantized(&mut out[0], |i| f(i)[0]);
            quantized(&mut out[1], |i| f(i)[1]);
            quantized(&mut out[2], |i| f(i)[2]);
            quantized(&mut out[3], |i| f(i)[3]);
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(set: u32, start: usize, out: &mut QLanes4) {
            lanes(set, start, out)
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { avx2(set, frags.start, out) };
        }
        lanes(set, frags.start, out)
    }
    fn sample_q(&self, tex: u16, coords: &Lanes4, _frags: Range<usize>, out: &mut QLanes4) {
        // As in `coord_set_q`.
        #[inline(always)]
        fn lanes(tex: u16, coords: &Lanes4, out: &mut QLanes4) {
            let f = |i: usize| {
                Procedural::texel(
                    tex,
                    [coords[0][i], coords[1][i], coords[2][i], coords[3][i]],
                )
            };
            quantized(&mut out[0], |i| f(i)[0]);
            quantized(&mut out[1], |i| f(i)[1]);
            quantized(&mut out[2], |i| f(i)[2]);
            quantized(&mut out[3], |i| f(i)[3]);
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(tex: u16, coords: &Lanes4, out: &mut QLanes4) {
            lanes(tex, coords, out)
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { avx2(tex, coords, out) };
        }
        lanes(tex, coords, out)
    }
    fn light_q(&self, light: u32, frags: Range<usize>, out: &mut QLanes4) {
        wide(|| {
            // 0.5 + 0.375 u is 4096 + 3 (2x + 1) / 2 in Q2.13, always a tie: to even.
            // 0.75 - 0.5 v is 6144 - 2 (2y + 1), exactly.
            let base = frags.start as u32;
            for (i, d) in out[0].iter_mut().enumerate() {
                let m = (3 * (2 * pixel_x(base, i) + 1)) >> 1;
                *d = 4096 + m + (m & 1);
            }
            out[1] = [quantize(Procedural::light(light, 0)[1]); BATCH];
            for (i, d) in out[2].iter_mut().enumerate() {
                *d = 6144 - 2 * (2 * pixel_y(base, i) + 1);
            }
            out[3] = [ONE; BATCH];
        })
    }
    fn color_q(&self, frags: Range<usize>, out: &mut QLanes4) {
        wide(|| {
            // u = (2x + 1) / 2048 is 4 (2x + 1) in Q2.13.
            let base = frags.start as u32;
            for (i, d) in out[0].iter_mut().enumerate() {
                *d = 4 * (2 * pixel_x(base, i) + 1);
            }
            for (i, d) in out[1].iter_mut().enumerate() {
                *d = 4 * (2 * pixel_y(base, i) + 1);
            }
            for (i, d) in out[2].iter_mut().enumerate() {
                *d = ONE - 4 * (2 * pixel_x(base, i) + 1);
            }
            out[3] = [ONE; BATCH];
        })
    }
}

/// `out[i] = quantize(f(i))`: one component per loop, so the loop vectorises.
#[inline(always)]
fn quantized(out: &mut [i16; BATCH], f: impl Fn(usize) -> f32) {
    for (i, d) in out.iter_mut().enumerate() {
        *d = quantize(f(i));
    }
}

/// The pixel column of lane `i` of a batch starting at fragment `base` (as [`pixel`]
/// computes it, in integers).
#[inline(always)]
fn pixel_x(base: u32, i: usize) -> i16 {
    (base.wrapping_add(i as u32) & 1023) as i16
}

/// The pixel row, as [`pixel_x`].
#[inline(always)]
fn pixel_y(base: u32, i: usize) -> i16 {
    ((base.wrapping_add(i as u32) >> 10) & 1023) as i16
}

/// An engine of the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchEngine {
    Naive,
    Vm,
    Lowp,
}

impl BenchEngine {
    pub fn name(self) -> &'static str {
        match self {
            BenchEngine::Naive => "naive",
            BenchEngine::Vm => "vm",
            BenchEngine::Lowp => "lowp",
        }
    }
}

/// `--engines naive,vm,lowp`: a comma-separated list, each at most once.
pub fn parse_engines(s: &str) -> Result<Vec<BenchEngine>, String> {
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim) {
        let e = match name {
            "naive" => BenchEngine::Naive,
            "vm" => BenchEngine::Vm,
            "lowp" => BenchEngine::Lowp,
            _ => {
                return Err(format!(
                    "unknown engine `{name}` (expected naive, vm or lowp)"
                ))
            }
        };
        if out.contains(&e) {
            return Err(format!("engine `{name}` given twice"));
        }
        out.push(e);
    }
    Ok(out)
}

/// `--engines`: which engines run, in order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EngineList(pub Vec<BenchEngine>);

fn engine_list(s: &str) -> Result<EngineList, String> {
    parse_engines(s).map(EngineList)
}

/// The options of `texshade bench`.
#[derive(Clone, Debug, clap::Args)]
pub struct BenchArgs {
    /// Shader file (concise form or the paper's listing); `-` for standard input.
    pub file: String,
    /// Engines to run, comma-separated: naive, vm, lowp (lowp is skipped, with a note,
    /// for a program it cannot run within a proven bound).
    #[arg(long, value_name = "LIST", value_parser = engine_list, default_value = "naive,vm,lowp")]
    pub engines: EngineList,
    /// Fragments to shade per engine.
    #[arg(long, value_name = "N", default_value_t = 1 << 20)]
    pub fragments: usize,
    /// Threads per engine (contiguous chunks of the fragments).
    #[arg(long, value_name = "T", default_value_t = 1)]
    pub threads: usize,
    /// Print `{"fragments": N, "threads": T, "engines": {NAME: {"mfrag_per_s": X}}}`.
    #[arg(long)]
    pub json: bool,
    /// Inputs computed in the timed region (`live`), or recorded per engine beforehand
    /// and replayed from memory (`precomputed`: the engines' own speed).
    #[arg(long, value_enum, value_name = "MODE", default_value = "live")]
    pub inputs: InputMode,
    /// For a scene file (`.toml`): --size, --frames, --engine.
    #[command(flatten)]
    pub scene: super::bench_scene::SceneArgs,
}

/// A compiled shader and the engines that can run it.
struct Engines {
    program: Program,
    vm: Vm,
    /// The lowp engine and its proven bound, or why the program has none.
    lowp: Result<(LowpVm, f32), String>,
}

/// CPU time of the calling thread: on one thread what the engine used, leaving out the
/// time other processes of a shared machine held the core.
fn thread_cpu_time() -> Option<Duration> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    (rc == 0).then(|| Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
}

/// Where one engine's inputs come from in one call.
#[derive(Clone, Copy)]
enum Feed<'a> {
    Live,
    Record(&'a Recorder),
    Replay(&'a Tape),
}

/// `--inputs`: computed while timed, or recorded first and replayed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum InputMode {
    /// Procedural inputs computed inside the timed region (each engine in its format).
    Live,
    /// The inputs of the first 4096 fragments of each thread's chunk, recorded per
    /// engine before timing and replayed from memory, over and over, in the timed rounds.
    // Recorded and replayed by super::bench_tape; a plain comment, as clap shows the doc
    // comment as the help text.
    Precomputed,
}

/// The fragments of each thread's chunk: a multiple of BATCH, so every thread runs
/// whole batches.
fn chunk_len(n: usize, threads: usize) -> usize {
    n.div_ceil(threads.max(1)).div_ceil(BATCH).max(1) * BATCH
}

impl Engines {
    /// Shade `frags` into `out` on the calling thread.
    fn run(
        &self,
        e: BenchEngine,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
        feed: Feed,
    ) -> Result<(), String> {
        let batched: &dyn BatchInputs = match feed {
            Feed::Live => &Procedural,
            Feed::Record(r) => r,
            Feed::Replay(t) => t,
        };
        match e {
            BenchEngine::Naive => {
                for (px, i) in out.iter_mut().zip(frags) {
                    let f = Procedural::fragment(i);
                    let v = match feed {
                        Feed::Live => texshade_vm::run(&self.program, &f),
                        Feed::Record(r) => {
                            texshade_vm::run(&self.program, &FragmentTape::Record(f, r))
                        }
                        Feed::Replay(t) => {
                            texshade_vm::run(&self.program, &FragmentTape::Replay(f, t))
                        }
                    }
                    .map_err(|e| e.to_string())?;
                    *px = v.0;
                }
            }
            BenchEngine::Vm => self.vm.run(batched, frags, out),
            BenchEngine::Lowp => match &self.lowp {
                Ok((vm, _)) => vm.run(batched, frags, out),
                Err(why) => return Err(why.clone()),
            },
        }
        Ok(())
    }

    /// Record the inputs engine `e` reads for the first [`WINDOW`] fragments of each
    /// thread's chunk of `0..out.len()`, one tape per chunk (untimed).
    fn record(
        &self,
        e: BenchEngine,
        threads: usize,
        out: &mut [[f32; 4]],
    ) -> Result<Vec<Tape>, String> {
        let per = chunk_len(out.len(), threads);
        let mut tapes = Vec::new();
        for (k, chunk) in out.chunks_mut(per).enumerate() {
            let rec = Recorder::default();
            let start = k * per;
            let w = chunk.len().min(WINDOW);
            self.run(e, start..start + w, &mut chunk[..w], Feed::Record(&rec))?;
            tapes.push(rec.into_tape());
        }
        Ok(tapes)
    }

    /// Shade fragments `0..out.len()` on `threads` threads (contiguous chunks), timed;
    /// from `tapes` (one per chunk, rewound here) when given.
    fn timed(
        &self,
        e: BenchEngine,
        threads: usize,
        out: &mut [[f32; 4]],
        tapes: Option<&[Tape]>,
    ) -> Result<Duration, String> {
        tapes.iter().flat_map(|t| t.iter()).for_each(Tape::rewind);
        let feed = |k: usize| match tapes.and_then(|t| t.get(k)) {
            Some(t) => Feed::Replay(t),
            None => Feed::Live,
        };
        if threads <= 1 {
            let t0 = thread_cpu_time();
            self.run(e, 0..out.len(), out, feed(0))?;
            if let (Some(t0), Some(t1)) = (t0, thread_cpu_time()) {
                return Ok(t1.saturating_sub(t0));
            }
            // No thread clock: the wall clock of a second run.
            let t0 = Instant::now();
            self.run(e, 0..out.len(), out, feed(0))?;
            return Ok(t0.elapsed());
        }
        let t0 = Instant::now();
        {
            let per = chunk_len(out.len(), threads);
            let results: Vec<Result<(), String>> = std::thread::scope(|s| {
                let handles: Vec<_> = out
                    .chunks_mut(per)
                    .enumerate()
                    .map(|(k, chunk)| {
                        let f = feed(k);
                        s.spawn(move || {
                            let start = k * per;
                            self.run(e, start..start + chunk.len(), chunk, f)
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| {
                        h.join()
                            .unwrap_or_else(|_| Err("a worker thread panicked".into()))
                    })
                    .collect()
            });
            results.into_iter().collect::<Result<(), String>>()?;
        }
        Ok(t0.elapsed())
    }
}

/// Timed rounds per engine (the best counts; see [`run`]).
const ROUNDS: usize = 5;
/// Time after which an engine runs no more rounds.
const ROUND_BUDGET: Duration = Duration::from_secs(2);

/// One engine's measurement.
struct Measured {
    engine: BenchEngine,
    mfrag_per_s: f64,
}

pub fn run(args: &BenchArgs, limits: &Limits) -> CmdResult {
    if args.file.ends_with(".toml") {
        return super::bench_scene::run(&args.file, &args.scene, args.json);
    }
    if args.fragments == 0 {
        return Err(Failure::Usage(
            "error: --fragments must be at least 1".into(),
        ));
    }
    if args.threads == 0 {
        return Err(Failure::Usage("error: --threads must be at least 1".into()));
    }
    if args.engines.0.is_empty() {
        return Err(Failure::Usage("error: --engines names no engine".into()));
    }
    let source = Source::read(&args.file)?;
    let (program, _) = source.program(limits)?;
    let compiled = compile(&program, &Machine::default())
        .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?;
    let lowp = lowp::eligible(&compiled.scalar)
        .map(|b| (LowpVm::new(&compiled.bytecode), b.max_abs_error))
        .map_err(|e| e.to_string());
    let engines = Engines {
        vm: Vm::new(&compiled.bytecode),
        program,
        lowp,
    };

    let n = args.fragments;
    let run_engines: Vec<BenchEngine> = args
        .engines
        .0
        .iter()
        .copied()
        .filter(|&e| match (e, &engines.lowp) {
            (BenchEngine::Lowp, Err(why)) => {
                eprintln!("note: lowp skipped: {why}");
                false
            }
            _ => true,
        })
        .collect();
    let mut outputs: Vec<(BenchEngine, Vec<[f32; 4]>)> = Vec::new();
    let mut tapes: Vec<Option<Vec<Tape>>> = Vec::new();
    let fail =
        |e: BenchEngine| move |m: String| Failure::Error(format!("error: {}: {m}", e.name()));
    for &e in &run_engines {
        // Written before timing so page faults of a fresh allocation are not counted.
        let mut out = vec![[f32::NAN; 4]; n];
        // Warm-up on a slice (caches, page faults, thread start-up), or the recording
        // run (the first WINDOW fragments of each chunk).
        tapes.push(match args.inputs {
            InputMode::Live => {
                let warm = n.min(1 << 14);
                engines
                    .timed(e, args.threads, &mut out[..warm], None)
                    .map_err(fail(e))?;
                None
            }
            InputMode::Precomputed => {
                Some(engines.record(e, args.threads, &mut out).map_err(fail(e))?)
            }
        });
        outputs.push((e, out));
    }
    // Rounds interleave the engines, and each engine's best round counts: on a shared
    // machine a round is slowed by whatever else runs, never sped up, so the fastest
    // round is the closest to the engine's own speed, and interleaving exposes every
    // engine to the same background load.
    // An engine that has already spent ROUND_BUDGET (the naive interpreter on a million
    // fragments) runs no further rounds.
    let mut best = vec![Duration::MAX; run_engines.len()];
    let mut spent = vec![Duration::ZERO; run_engines.len()];
    for _ in 0..ROUNDS {
        for (k, (e, out)) in outputs.iter_mut().enumerate() {
            if spent[k] >= ROUND_BUDGET {
                continue;
            }
            let t = engines
                .timed(*e, args.threads, out, tapes[k].as_deref())
                .map_err(fail(*e))?;
            best[k] = best[k].min(t);
            spent[k] += t;
        }
    }
    let measured: Vec<Measured> = run_engines
        .iter()
        .zip(&best)
        .map(|(&engine, t)| Measured {
            engine,
            mfrag_per_s: n as f64 / t.as_secs_f64().max(1e-9) / 1e6,
        })
        .collect();
    check_agreement(&engines, &outputs)?;
    print_report(args, &measured);
    Ok(())
}

/// highp engines bit for bit; lowp within its bound of the highp result.
fn check_agreement(engines: &Engines, outputs: &[(BenchEngine, Vec<[f32; 4]>)]) -> CmdResult {
    let get = |e| outputs.iter().find(|(x, _)| *x == e).map(|(_, o)| o);
    if let (Some(naive), Some(vm)) = (get(BenchEngine::Naive), get(BenchEngine::Vm)) {
        if let Some(i) =
            (0..naive.len()).find(|&i| naive[i].map(f32::to_bits) != vm[i].map(f32::to_bits))
        {
            return Err(Failure::Error(format!(
                "error: the vm disagrees with the naive interpreter at fragment {i}: vm {:?}, naive {:?}",
                vm[i], naive[i]
            )));
        }
    }
    let highp = get(BenchEngine::Vm).or(get(BenchEngine::Naive));
    if let (Some(hi), Some(lo), Ok((_, bound))) = (highp, get(BenchEngine::Lowp), &engines.lowp) {
        for (i, (h, l)) in hi.iter().zip(lo).enumerate() {
            if (0..4).any(|c| (h[c] - l[c]).abs() > *bound) {
                return Err(Failure::Error(format!(
                    "error: lowp is further than its bound {bound} from highp at fragment {i}: lowp {l:?}, highp {h:?}"
                )));
            }
        }
    }
    Ok(())
}

fn print_report(args: &BenchArgs, measured: &[Measured]) {
    let rate = |e| {
        measured
            .iter()
            .find(|m| m.engine == e)
            .map(|m| m.mfrag_per_s)
    };
    if args.json {
        // Keys in the documented order, engines in the order they ran.
        let engines: Vec<String> = measured
            .iter()
            .map(|m| {
                format!(
                    "\"{}\": {{\"mfrag_per_s\": {}}}",
                    m.engine.name(),
                    m.mfrag_per_s
                )
            })
            .collect();
        println!(
            "{{\"fragments\": {}, \"threads\": {}, \"engines\": {{{}}}}}",
            args.fragments,
            args.threads,
            engines.join(", ")
        );
        return;
    }
    println!(
        "{}: {} fragments, {} thread{}",
        args.file,
        args.fragments,
        args.threads,
        if args.threads == 1 { "" } else { "s" }
    );
    for m in measured {
        println!(
            "  {:<6} {:>10.2} Mfragments/s",
            m.engine.name(),
            m.mfrag_per_s
        );
    }
    if let (Some(n), Some(v)) = (rate(BenchEngine::Naive), rate(BenchEngine::Vm)) {
        println!("  vm/naive  {:.1}x", v / n);
    }
    if let (Some(v), Some(l)) = (rate(BenchEngine::Vm), rate(BenchEngine::Lowp)) {
        println!("  lowp/vm   {:.2}x", l / v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn engines_parse_and_refuse_unknown_or_repeated_names() {
        assert_eq!(
            parse_engines("naive,vm").unwrap(),
            vec![BenchEngine::Naive, BenchEngine::Vm]
        );
        assert!(parse_engines("vm,gpu").is_err());
        assert!(parse_engines("vm,vm").is_err());
    }

    /// Every fragment of the grid (and past it): the fixed-point methods give the
    /// quantized f32 values.
    #[test]
    fn fixed_point_inputs_are_the_quantized_f32_inputs() {
        let mut f = [[0.0f32; BATCH]; 4];
        let mut q = [[0i16; BATCH]; 4];
        let mut want = [[0i16; BATCH]; 4];
        let mut coords = [[0.0f32; BATCH]; 4];
        let check = |q: &QLanes4, f: &Lanes4, want: &mut QLanes4, what: &str| {
            texshade_vm::exec::lowp::quantize_lanes(f, want);
            assert_eq!(q, want, "{what}");
        };
        for start in (0..(1usize << 20) + 2 * BATCH).step_by(BATCH) {
            let frags = start..start + BATCH;
            for l in [0, 3] {
                Procedural.light(l, frags.clone(), &mut f);
                Procedural.light_q(l, frags.clone(), &mut q);
                check(&q, &f, &mut want, "light");
            }
            Procedural.color(frags.clone(), &mut f);
            Procedural.color_q(frags.clone(), &mut q);
            check(&q, &f, &mut want, "color");
            if start % (BATCH * 61) == 0 {
                Procedural.coord_set(2, frags.clone(), &mut coords);
                Procedural.coord_set_q(2, frags.clone(), &mut q);
                check(&q, &coords, &mut want, "coords");
                Procedural.sample(1, &coords, frags.clone(), &mut f);
                Procedural.sample_q(1, &coords, frags.clone(), &mut q);
                check(&q, &f, &mut want, "texture");
            }
        }
    }

    #[test]
    fn batched_and_per_fragment_inputs_agree_bit_for_bit() {
        let frags = 100..100 + BATCH;
        let mut lanes = [[0.0f32; BATCH]; 4];
        Procedural.coord_set(3, frags.clone(), &mut lanes);
        let mut tex = [[0.0f32; BATCH]; 4];
        Procedural.sample(2, &lanes, frags.clone(), &mut tex);
        for (i, f) in frags.enumerate() {
            let one = Procedural::fragment(f);
            let c = one.coord_set(3);
            assert_eq!(
                c.map(f32::to_bits),
                [0, 1, 2, 3].map(|k| lanes[k][i].to_bits())
            );
            let t = one.sample(TexId(2), c);
            assert_eq!(
                t.map(f32::to_bits),
                [0, 1, 2, 3].map(|k| tex[k][i].to_bits())
            );
        }
    }

    /// Replayed inputs give every engine fragment `i mod WINDOW`'s inputs (per chunk),
    /// the same bits as the live run there, and the engines still agree.
    #[test]
    fn replayed_inputs_repeat_the_recorded_window_in_every_engine() {
        let src = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/shaders/fig2.tsh"
        ))
        .unwrap();
        let (program, _) = texshade_compiler::front::parse(&src, &Limits::default()).unwrap();
        let compiled = compile(&program, &Machine::default()).unwrap();
        let engines = Engines {
            vm: Vm::new(&compiled.bytecode),
            lowp: lowp::eligible(&compiled.scalar)
                .map(|b| (LowpVm::new(&compiled.bytecode), b.max_abs_error))
                .map_err(|e| e.to_string()),
            program,
        };
        let n = 2 * WINDOW + 3 * BATCH + 5;
        let mut outputs = Vec::new();
        for e in [BenchEngine::Naive, BenchEngine::Vm, BenchEngine::Lowp] {
            for threads in [1, 2] {
                let mut live = vec![[0.0f32; 4]; n];
                engines.timed(e, threads, &mut live, None).unwrap();
                let mut out = vec![[f32::NAN; 4]; n];
                let tapes = engines.record(e, threads, &mut out).unwrap();
                engines.timed(e, threads, &mut out, Some(&tapes)).unwrap();
                engines.timed(e, threads, &mut out, Some(&tapes)).unwrap();
                let per = chunk_len(n, threads);
                for (i, px) in out.iter().enumerate() {
                    let same = (i / per) * per + (i % per) % WINDOW;
                    assert_eq!(
                        px.map(f32::to_bits),
                        live[same].map(f32::to_bits),
                        "{e:?} {threads} threads fragment {i}"
                    );
                }
                outputs.push((e, out));
            }
        }
        check_agreement(&engines, &outputs[..1]).unwrap();
        let pick = |k: usize| outputs[k].clone();
        check_agreement(&engines, &[pick(0), pick(2), pick(4)]).unwrap();
    }
}
