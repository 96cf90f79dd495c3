//! Benchmarks per stage of the data's way: parse, build (the DAG), optimise, scalarise,
//! schedule (placement with the allocations that decide II), allocate (the final bank
//! rebalancing and registers alone), emit, and all of it as `compile` (compile time of the
//! paper's shaders), then execute (fragments per second of every engine).
//!
//! Execute runs Figure 2, the separable BRDFs N = 1..5, four shadowed lights and the
//! glossy blend over [`Procedural`] inputs on
//!
//! * `naive`: the stack interpreter, one fragment at a time ([`texshade::vm::run`]);
//! * `vm` / `vm-par`: the highp batched VM on one thread / on the rayon pool;
//! * `lowp` / `lowp-par`: the fixed-point VM, where the program is eligible;
//! * `native`: the same shader written by hand as plain f32 loops over SoA lanes, with
//!   the same clamps in the same order and the inputs fetched through the same
//!   [`BatchInputs`] calls: the ceiling for an interpreter of this program. It is checked
//!   bit-equal to the VM before it is timed.
//!
//! `cargo bench --bench stages -- execute` for the engines only; `-- compile_growth` for
//! compile time against the shader's length (see [`compile_growth`]).

// The native shaders index several lane arrays by lane, as a hand-written kernel would.
#![allow(clippy::needless_range_loop)]

use std::hint::black_box;
use std::ops::Range;
use std::path::Path;

use criterion::{criterion_group, BatchSize, BenchmarkId, Criterion, Throughput};

/// The allocator the command uses (src/main.rs), so compile times here are the command's.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;
use texshade::cli::bench::Procedural;

#[path = "../tests/long_shaders/mod.rs"]
mod long_shaders;
use long_shaders::{long_shader, Kind, SIZES};
use texshade::compiler::emit::emit;
use texshade::compiler::front;
use texshade::compiler::machine::Machine;
use texshade::compiler::scalarise::{lower, scalarise};
use texshade::compiler::sched::{placement, schedule};
use texshade::compiler::{compile, lowp};
use texshade::compiler::{dag, opt};
use texshade::vm::exec::lowp::LowpVm;
use texshade::vm::exec::{BatchInputs, Isa, Lanes4, Vm, BATCH};
use texshade::vm::value::{clamp, fragment_component};
use texshade::vm::{Limits, Program};

const SHADERS: [&str; 8] = [
    "fig2", "brdf1", "brdf2", "brdf3", "brdf4", "brdf5", "shadow4", "glossy",
];

/// Fragments per timed iteration of the batched engines.
const FRAGMENTS: usize = 1 << 16;
/// The naive interpreter is timed on fewer (its rate does not depend on the count).
const NAIVE_FRAGMENTS: usize = 1 << 12;

fn source(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/shaders")
        .join(format!("{name}.tsh"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn parse(src: &str) -> Program {
    match front::parse(src, &Limits::default()) {
        Ok((p, _)) => p,
        Err(d) => panic!("{}", d[0].message),
    }
}

// ---------------------------------------------------------------------------------
// Native versions: what a performance programmer would write for each shader by hand.
//
// Inputs come through the same [`BatchInputs`] calls as the VM's (a native shader must
// sample its textures too), into buffers allocated once per run. Then each batch is
// one fused pass per output component over those SoA buffers: every intermediate value
// lives in a register, with the program's clamps in the program's order (the result is
// checked bit-equal to the naive interpreter before timing), and the last step writes
// the output rule straight into the component array that is interleaved into pixels.

/// Which hand-written shader, with the program's texture indices.
#[derive(Clone, Debug)]
enum Native {
    Fig2 {
        a: u16,
        b: u16,
        c: u16,
        d: u16,
    },
    /// (g_i, h_i) per term.
    Brdf(Vec<(u16, u16)>),
    /// (g, h, shadow_l) per light.
    Shadow {
        g: u16,
        h: u16,
        maps: Vec<u16>,
    },
    Glossy {
        mirror: u16,
        glossy: u16,
    },
}

type Lane = [f32; BATCH];

fn tex(p: &Program, name: &str) -> u16 {
    p.find_texture(name)
        .unwrap_or_else(|| panic!("no texture {name}"))
        .0
}

/// The most input buffers a native shader fetches into at once.
const BUFFERS: usize = 13;

/// Working memory of a native run: input buffers, an accumulator, the result.
struct Buffers {
    inp: [Lanes4; BUFFERS],
    depth: Lane,
    acc: Lanes4,
    res: Lanes4,
}

impl Buffers {
    fn new() -> Box<Buffers> {
        Box::new(Buffers {
            inp: [[[0.0; BATCH]; 4]; BUFFERS],
            depth: [0.0; BATCH],
            acc: [[0.0; BATCH]; 4],
            res: [[0.0; BATCH]; 4],
        })
    }
}

impl Native {
    fn of(name: &str, p: &Program) -> Native {
        match name {
            "fig2" => Native::Fig2 {
                a: tex(p, "a"),
                b: tex(p, "b"),
                c: tex(p, "c"),
                d: tex(p, "d"),
            },
            "shadow4" => Native::Shadow {
                g: tex(p, "g"),
                h: tex(p, "h"),
                maps: (0..4).map(|l| tex(p, &format!("shadow{l}"))).collect(),
            },
            "glossy" => Native::Glossy {
                mirror: tex(p, "mirror"),
                glossy: tex(p, "glossy"),
            },
            brdf => {
                let n: usize = brdf[4..].parse().unwrap_or(1);
                Native::Brdf(
                    (0..n)
                        .map(|i| (tex(p, &format!("g{i}")), tex(p, &format!("h{i}"))))
                        .collect(),
                )
            }
        }
    }

    /// Compiled for AVX2 like the VM's loop, so that the ceiling is a fair one.
    fn run(&self, inputs: &dyn BatchInputs, frags: Range<usize>, out: &mut [[f32; 4]]) {
        let mut s = Buffers::new();
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 was just detected on this CPU.
            unsafe { self.run_avx2(inputs, frags, out, &mut s) };
            return;
        }
        self.run_lanes(inputs, frags, out, &mut s)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(
        &self,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
        s: &mut Buffers,
    ) {
        self.run_lanes(inputs, frags, out, s)
    }

    #[inline(always)]
    fn run_lanes(
        &self,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
        s: &mut Buffers,
    ) {
        let mut done = 0;
        let n = frags.len().min(out.len());
        while done < n {
            let m = (n - done).min(BATCH);
            let start = frags.start + done;
            self.batch(inputs, start..start + m, s);
            let r = &s.res;
            for (px, i) in out[done..done + m].iter_mut().zip(0..BATCH) {
                *px = [r[0][i], r[1][i], r[2][i], r[3][i]];
            }
            done += m;
        }
    }

    #[inline(always)]
    fn batch(&self, inputs: &dyn BatchInputs, f: Range<usize>, s: &mut Buffers) {
        match self {
            Native::Fig2 { a, b, c, d } => fig2(inputs, [*a, *b, *c, *d], f, s),
            Native::Brdf(terms) => match terms.len() {
                1 => brdf::<1>(inputs, terms, f, s),
                2 => brdf::<2>(inputs, terms, f, s),
                3 => brdf::<3>(inputs, terms, f, s),
                4 => brdf::<4>(inputs, terms, f, s),
                _ => brdf::<5>(inputs, terms, f, s),
            },
            Native::Shadow { g, h, maps } => shadow(inputs, *g, *h, maps, f, s),
            Native::Glossy { mirror, glossy } => glossy_blend(inputs, *mirror, *glossy, f, s),
        }
    }
}

/// Figure 2: `clamp(8 (clamp(a b) + clamp((2a'-1)(2b'-1))) E0)` with the stack's clamps.
#[inline(always)]
fn fig2(inputs: &dyn BatchInputs, t: [u16; 4], f: Range<usize>, s: &mut Buffers) {
    let [c0, c1, ta, tb, tc, td, e, ..] = &mut s.inp;
    inputs.coord_set(0, f.clone(), c0);
    inputs.coord_set(1, f.clone(), c1);
    inputs.sample(t[0], c0.each_ref(), f.clone(), ta);
    inputs.sample(t[1], c1.each_ref(), f.clone(), tb);
    inputs.sample(t[2], c0.each_ref(), f.clone(), tc);
    inputs.sample(t[3], c1.each_ref(), f.clone(), td);
    inputs.light(0, f, e);
    for k in 0..4 {
        let (ta, tb, tc, td, e) = (&ta[k], &tb[k], &tc[k], &td[k], &e[k]);
        let r = &mut s.res[k];
        for i in 0..BATCH {
            let ab = clamp(clamp(ta[i]) * clamp(tb[i]));
            let c2 = clamp((clamp(tc[i]) + -0.5) * 2.0);
            let d2 = clamp((clamp(td[i]) + -0.5) * 2.0);
            let sum = clamp(ab + clamp(c2 * d2));
            r[i] = fragment_component(clamp(sum * clamp(e[i]) * 8.0));
        }
    }
}

/// Separable BRDF with `N` terms: `clamp(4 E0 sum_i clamp(g_i h_i))`, summed left to right.
#[inline(always)]
fn brdf<const N: usize>(
    inputs: &dyn BatchInputs,
    terms: &[(u16, u16)],
    f: Range<usize>,
    s: &mut Buffers,
) {
    let (c, rest) = s.inp.split_at_mut(2);
    let (g, rest) = rest.split_at_mut(N);
    let (h, rest) = rest.split_at_mut(N);
    let e = &mut rest[0];
    inputs.coord_set(0, f.clone(), &mut c[0]);
    inputs.coord_set(1, f.clone(), &mut c[1]);
    for (t, &(gt, ht)) in terms.iter().enumerate().take(N) {
        inputs.sample(gt, c[0].each_ref(), f.clone(), &mut g[t]);
        inputs.sample(ht, c[1].each_ref(), f.clone(), &mut h[t]);
    }
    inputs.light(0, f, e);
    for k in 0..4 {
        let r = &mut s.res[k];
        for i in 0..BATCH {
            let mut acc = clamp(clamp(g[0][k][i]) * clamp(h[0][k][i]));
            for t in 1..N {
                acc = clamp(acc + clamp(clamp(g[t][k][i]) * clamp(h[t][k][i])));
            }
            r[i] = fragment_component(clamp(acc * clamp(e[k][i]) * 4.0));
        }
    }
}

/// Eq. 9: `clamp(2 sum_l clamp(clamp(clamp(g h) lit_l) E_l) 0.5)`, one pass per light
/// (the accumulator is the only value carried from one light's pass to the next).
#[inline(always)]
fn shadow(
    inputs: &dyn BatchInputs,
    g: u16,
    h: u16,
    maps: &[u16],
    f: Range<usize>,
    s: &mut Buffers,
) {
    let lights = maps.len();
    for (l, &map) in maps.iter().enumerate() {
        let [cg, ch, cs, tg, th, e, ..] = &mut s.inp;
        let l32 = l as u32;
        inputs.coord_set(2 * l32, f.clone(), cg);
        inputs.coord_set(2 * l32 + 1, f.clone(), ch);
        inputs.coord_set(8 + l32, f.clone(), cs);
        inputs.sample(g, cg.each_ref(), f.clone(), tg);
        inputs.sample(h, ch.each_ref(), f.clone(), th);
        inputs.sample_depth(map, cs.each_ref(), f.clone(), &mut s.depth);
        inputs.light(l32, f.clone(), e);
        let (z, w, stored) = (&cs[2], &cs[3], &s.depth);
        let (first, last) = (l == 0, l + 1 == lights);
        for k in 0..4 {
            let (tg, th, e) = (&tg[k], &th[k], &e[k]);
            let term = |i: usize| {
                let lit = if z[i] / w[i] <= stored[i] { 1.0 } else { 0.0 };
                let fr = clamp(clamp(tg[i]) * clamp(th[i]));
                clamp(clamp(fr * lit) * clamp(e[i]))
            };
            let (acc, r) = (&mut s.acc[k], &mut s.res[k]);
            let out = |x: f32| fragment_component(clamp(x * 0.5 * 4.0));
            // The first and last lights decided per pass, not per lane.
            match (first, last) {
                (true, true) => (0..BATCH).for_each(|i| r[i] = out(term(i))),
                (true, false) => (0..BATCH).for_each(|i| acc[i] = term(i)),
                (false, false) => (0..BATCH).for_each(|i| acc[i] = clamp(acc[i] + term(i))),
                (false, true) => (0..BATCH).for_each(|i| r[i] = out(clamp(acc[i] + term(i)))),
            }
        }
    }
}

/// Figure 7: `lerp(mirror, glossy, clamp([t1.x]+ + [t1.y]+))`.
#[inline(always)]
fn glossy_blend(
    inputs: &dyn BatchInputs,
    mirror: u16,
    glossy: u16,
    f: Range<usize>,
    s: &mut Buffers,
) {
    let [c0, c1, tm, tg, ..] = &mut s.inp;
    inputs.coord_set(0, f.clone(), c0);
    inputs.sample(mirror, c0.each_ref(), f.clone(), tm);
    inputs.sample(glossy, c0.each_ref(), f.clone(), tg);
    inputs.coord_set(1, f, c1);
    let (x, y) = (&c1[0], &c1[1]);
    for k in 0..4 {
        let (tm, tg) = (&tm[k], &tg[k]);
        let r = &mut s.res[k];
        for i in 0..BATCH {
            let wi = clamp(max(clamp(x[i]), 0.0));
            let wo = clamp(max(clamp(y[i]), 0.0));
            let t = clamp(wi + wo);
            r[i] = fragment_component(clamp(clamp(tm[i]) * (1.0 - t) + clamp(tg[i]) * t));
        }
    }
}

#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

// ---------------------------------------------------------------------------------

fn bits(v: &[[f32; 4]]) -> Vec<[u32; 4]> {
    v.iter().map(|p| p.map(f32::to_bits)).collect()
}

fn execute(c: &mut Criterion) {
    let machine = Machine::default();
    let mut group = c.benchmark_group("execute");
    group.sample_size(10);
    group.warm_up_time(std::time::Duration::from_millis(300));
    group.measurement_time(std::time::Duration::from_secs(1));
    for name in SHADERS {
        let program = parse(&source(name));
        let compiled = compile(&program, &machine).unwrap_or_else(|e| panic!("{name}: {e}"));
        let vm = Vm::new(&compiled.bytecode);
        let native = Native::of(name, &program);
        let inputs = Procedural;

        // The setup check: naive = vm = native, bit for bit.
        let mut want = vec![[0.0f32; 4]; NAIVE_FRAGMENTS];
        for (i, px) in want.iter_mut().enumerate() {
            *px = texshade::vm::run(&program, &Procedural::fragment(i))
                .unwrap_or_else(|e| panic!("{name}: {e}"))
                .0;
        }
        let mut got = vec![[0.0f32; 4]; NAIVE_FRAGMENTS];
        vm.run(&inputs, 0..NAIVE_FRAGMENTS, &mut got).unwrap();
        assert_eq!(bits(&got), bits(&want), "{name}: vm != naive");
        native.run(&inputs, 0..NAIVE_FRAGMENTS, &mut got);
        assert_eq!(bits(&got), bits(&want), "{name}: native != naive");

        group.throughput(Throughput::Elements(NAIVE_FRAGMENTS as u64));
        group.bench_function(BenchmarkId::new("naive", name), |b| {
            b.iter(|| {
                for (i, px) in got.iter_mut().enumerate() {
                    if let Ok(v) = texshade::vm::run(&program, &Procedural::fragment(i)) {
                        *px = v.0;
                    }
                }
                black_box(&got);
            })
        });

        let mut out = vec![[0.0f32; 4]; FRAGMENTS];
        group.throughput(Throughput::Elements(FRAGMENTS as u64));
        let mut scratch = vm.scratch(&inputs);
        group.bench_function(BenchmarkId::new("vm", name), |b| {
            b.iter(|| {
                vm.run_with(&mut scratch, &inputs, 0..FRAGMENTS, black_box(&mut out))
                    .unwrap()
            })
        });
        group.bench_function(BenchmarkId::new("vm-par", name), |b| {
            b.iter(|| vm.run_parallel(&inputs, black_box(&mut out)))
        });
        if lowp::eligible(&compiled.scalar).is_ok() {
            let lvm = LowpVm::new(&compiled.bytecode);
            group.bench_function(BenchmarkId::new("lowp", name), |b| {
                b.iter(|| lvm.run(&inputs, 0..FRAGMENTS, black_box(&mut out)).unwrap())
            });
            group.bench_function(BenchmarkId::new("lowp-par", name), |b| {
                b.iter(|| lvm.run_parallel(&inputs, black_box(&mut out)))
            });
        }
        group.bench_function(BenchmarkId::new("native", name), |b| {
            b.iter(|| native.run(&inputs, 0..FRAGMENTS, black_box(&mut out)))
        });
    }
    group.finish();
}

/// Compile time per stage of the compiler, on the paper's shaders (target: < 1 ms each).
fn compile_stages(c: &mut Criterion) {
    let machine = Machine::default();
    let names = [
        "fig2", "brdf1", "brdf2", "brdf3", "brdf4", "brdf5", "eq7", "eq8", "shadow1", "shadow2",
        "shadow3", "shadow4", "glossy", "bump-env",
    ];
    let sources: Vec<(&str, String)> = names.iter().map(|&n| (n, source(n))).collect();

    let mut g = c.benchmark_group("parse");
    for (name, src) in &sources {
        g.bench_function(*name, |b| {
            b.iter(|| front::parse(black_box(src), &Limits::default()).is_ok())
        });
    }
    g.finish();

    let programs: Vec<(&str, Program)> = sources.iter().map(|(n, s)| (*n, parse(s))).collect();
    // `lower` is these three: the DAG, the optimiser's passes to a fixed point, scalars.
    let mut g = c.benchmark_group("build");
    for (name, p) in &programs {
        g.bench_function(*name, |b| b.iter(|| dag::build(black_box(p)).is_ok()));
    }
    g.finish();
    let dags: Vec<_> = programs
        .iter()
        .map(|(n, p)| (*n, dag::build(p).unwrap_or_else(|e| panic!("{n}: {e}"))))
        .collect();
    let mut g = c.benchmark_group("optimise");
    for (name, d) in &dags {
        g.bench_function(*name, |b| {
            b.iter(|| opt::optimise(black_box(d)).0.op_count())
        });
    }
    g.finish();
    let mut g = c.benchmark_group("scalarise");
    for (name, d) in &dags {
        let optimised = opt::optimise(d).0;
        g.bench_function(*name, |b| {
            b.iter(|| scalarise(black_box(&optimised)).map_or(0, |p| p.stages.len()))
        });
    }
    g.finish();

    let lowered: Vec<_> = programs
        .iter()
        .map(|(n, p)| (*n, p, lower(p).unwrap_or_else(|e| panic!("{n}: {e}")).0))
        .collect();
    let mut g = c.benchmark_group("schedule");
    for (name, _, scalar) in &lowered {
        g.bench_function(*name, |b| {
            b.iter(|| {
                scalar
                    .stages
                    .iter()
                    .all(|s| schedule(black_box(s), &machine).is_ok())
            })
        });
    }
    g.finish();

    // `schedule` includes the allocations that decide II; this is the final one alone
    // (bank rebalancing and registers) on the placement the schedule was built from.
    let mut g = c.benchmark_group("allocate");
    for (name, _, scalar) in &lowered {
        let placements: Vec<_> = scalar
            .stages
            .iter()
            .map(|s| placement(s, &machine).unwrap_or_else(|e| panic!("{name}: {e}")))
            .collect();
        // The copy rebalancing may change is made outside the timed routine.
        g.bench_function(*name, |b| {
            b.iter_batched(
                || placements.clone(),
                |ps| {
                    ps.into_iter()
                        .all(|p| black_box(p).allocate(&machine).is_ok())
                },
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();

    let mut g = c.benchmark_group("emit");
    for (name, program, scalar) in &lowered {
        let schedules: Vec<_> = scalar
            .stages
            .iter()
            .map(|s| schedule(s, &machine).unwrap_or_else(|e| panic!("{name}: {e}")))
            .collect();
        g.bench_function(*name, |b| {
            b.iter(|| emit(program, black_box(scalar), &schedules, &machine).is_ok())
        });
    }
    g.finish();

    let mut g = c.benchmark_group("compile");
    for (name, p) in &programs {
        g.bench_function(*name, |b| {
            b.iter(|| compile(black_box(p), &machine).is_ok())
        });
    }
    g.finish();
}

/// `STAGES_PROFILE=SHADER:ENGINE[:REPS]` (engine vm, native, or schedule: the compiler's
/// scheduler on the shader's stages): run only that engine on
/// `FRAGMENTS` fragments REPS times (default 10) inside [`profile_run`], for callgrind
/// (`valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*profile_run*'`).
fn profile(spec: &str) {
    let mut it = spec.split(':');
    let name = it.next().unwrap_or("fig2");
    let engine = it.next().unwrap_or("vm");
    let reps: usize = it.next().and_then(|r| r.parse().ok()).unwrap_or(10);
    let program = parse(&source(name));
    // The scheduler needs no engine: every corpus shader, not only those with a
    // hand-written native version.
    if engine == "schedule" {
        let scalar = lower(&program).unwrap_or_else(|e| panic!("{e}")).0;
        let machine = Machine::default();
        profile_run(reps, &mut || {
            for s in &scalar.stages {
                black_box(schedule(s, &machine).is_ok());
            }
        });
        return;
    }
    let compiled = compile(&program, &Machine::default()).unwrap_or_else(|e| panic!("{e}"));
    let vm = Vm::new(&compiled.bytecode);
    let native = Native::of(name, &program);
    let mut out = vec![[0.0f32; 4]; FRAGMENTS];
    let mut scratch = vm.scratch(&Procedural);
    if engine == "isa" {
        compare_isas(&vm, &native, reps);
        return;
    }
    let mut run = || match engine {
        "native" => native.run(&Procedural, 0..FRAGMENTS, &mut out),
        _ => vm
            .run_with(&mut scratch, &Procedural, 0..FRAGMENTS, &mut out)
            .unwrap(),
    };
    run();
    profile_run(reps, &mut run);
    black_box(&out);
}

/// `STAGES_PROFILE=SHADER:isa:REPS`: every copy of the VM's batch loop and the native
/// shader, runs interleaved, best of REPS each (the machine is shared: the best run is
/// the one least disturbed), in Mfragments/s.
fn compare_isas(vm: &Vm, native: &Native, reps: usize) {
    let isas = [Isa::Portable, Isa::Avx2, Isa::Avx512];
    let vms: Vec<Vm> = isas
        .iter()
        .map(|&i| Vm::with_isa(vm.loaded().clone(), i))
        .collect();
    let mut best = [f64::INFINITY; 4];
    let mut out = vec![[0.0f32; 4]; FRAGMENTS];
    let mut scratch = vm.scratch(&Procedural);
    for _ in 0..reps {
        for (k, v) in vms.iter().enumerate() {
            let t = std::time::Instant::now();
            v.run_with(&mut scratch, &Procedural, 0..FRAGMENTS, &mut out)
                .unwrap();
            best[k] = best[k].min(t.elapsed().as_secs_f64());
        }
        let t = std::time::Instant::now();
        native.run(&Procedural, 0..FRAGMENTS, &mut out);
        best[3] = best[3].min(t.elapsed().as_secs_f64());
        black_box(&out);
    }
    let rate = |s: f64| FRAGMENTS as f64 / s / 1e6;
    for (k, v) in vms.iter().enumerate() {
        print!("vm-{:?} {:.1}  ", v.isa(), rate(best[k]));
    }
    println!(
        "native {:.1}  vm(best isa)/native {:.2}x slower",
        rate(best[3]),
        best[..3].iter().cloned().fold(f64::INFINITY, f64::min) / best[3]
    );
}

#[inline(never)]
fn profile_run(reps: usize, run: &mut dyn FnMut()) {
    for _ in 0..reps {
        run();
    }
}

/// The long shaders' machine: the default with 32 registers a bank (256 in all, the most
/// the bytecode names), on which a [`Kind::Few`] shader of any of the [`SIZES`] fits in one
/// pass, so that its compile time is the scheduler's on one long stage.
fn growth_machine() -> Machine {
    Machine {
        name: "wide".into(),
        registers_per_bank: 32,
        ..Machine::default()
    }
}

/// Compile time against the shader's length (issue 14, item 10): the [`long_shaders`]
/// of 500 to 8,000 instructions, whole compiles (lower, schedule, verify, emit). `few`
/// is one stage on [`growth_machine`]; `many` runs on the default machine, where its
/// constants outgrow the registers and the shader is split into passes (up to 2,000:
/// beyond, the splitter runs out of coordinate sets, and says so).
///
/// Measured (`docs/perf.md`, "The last quadratic loops", has the table and the
/// commands), `few`, one `texshade compile` each under callgrind, release build, Intel
/// Xeon with AVX-512:
///
/// | instructions | before  | after   | per doubling, after |
/// |-------------:|--------:|--------:|--------------------:|
/// | 500          | 0.72 G  | 0.67 G  |                     |
/// | 1,000        | 1.37 G  | 1.20 G  | 1.79x               |
/// | 2,000        | 3.46 G  | 2.64 G  | 2.21x               |
/// | 4,000        | 10.67 G | 6.47 G  | 2.45x               |
/// | 8,000        | 30.46 G | 13.48 G | 2.08x               |
///
/// 20x from 500 to 8,000 (2.1x per doubling on average; it was 42x, 1.9x to 3.1x per
/// doubling), every schedule unchanged. What grows faster than the stage is the II
/// search's count of placements (about two more per doubling: the doubling steps and the
/// bisection each take a logarithm) and the copies' `Plan::materialise`.
fn compile_growth(c: &mut Criterion) {
    let mut g = c.benchmark_group("compile_growth");
    g.sample_size(10);
    for kind in Kind::ALL {
        let machine = match kind {
            Kind::Few => growth_machine(),
            Kind::Many => Machine::default(),
        };
        let sizes = match kind {
            Kind::Few => &SIZES[..],
            Kind::Many => &SIZES[..3],
        };
        for &n in sizes {
            let p = parse(&long_shader(n, kind));
            g.throughput(Throughput::Elements(n as u64));
            g.bench_function(BenchmarkId::new(kind.name(), n), |b| {
                b.iter(|| compile(black_box(&p), &machine).is_ok())
            });
        }
    }
    g.finish();
}

criterion_group!(benches, compile_stages, execute, compile_growth);

fn main() {
    if let Ok(spec) = std::env::var("STAGES_PROFILE") {
        profile(&spec);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
