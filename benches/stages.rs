//! Benchmarks per stage of the data's way: parse, lower, schedule, emit (compile time of
//! the paper's shaders) and execute (fragments per second of every engine).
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
//! `cargo bench --bench stages -- execute` for the engines only.

// The native shaders index several lane arrays by lane, as a hand-written kernel would.
#![allow(clippy::needless_range_loop)]

use std::hint::black_box;
use std::ops::Range;
use std::path::Path;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use texshade::cli::bench::Procedural;
use texshade::compiler::emit::emit;
use texshade::compiler::front;
use texshade::compiler::machine::Machine;
use texshade::compiler::scalarise::lower;
use texshade::compiler::sched::schedule;
use texshade::compiler::{compile, lowp};
use texshade::vm::exec::lowp::LowpVm;
use texshade::vm::exec::{BatchInputs, Lanes4, Vm, BATCH};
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
// Native versions: what a programmer would write for each shader by hand.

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
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 was just detected on this CPU.
            unsafe { self.run_avx2(inputs, frags, out) };
            return;
        }
        self.run_lanes(inputs, frags, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(&self, inputs: &dyn BatchInputs, frags: Range<usize>, out: &mut [[f32; 4]]) {
        self.run_lanes(inputs, frags, out)
    }

    #[inline(always)]
    fn run_lanes(&self, inputs: &dyn BatchInputs, frags: Range<usize>, out: &mut [[f32; 4]]) {
        let mut done = 0;
        let n = frags.len().min(out.len());
        let mut s = Buffers::default();
        while done < n {
            let m = (n - done).min(BATCH);
            let start = frags.start + done;
            let res = self.batch(inputs, start..start + m, &mut s);
            for (i, px) in out[done..done + m].iter_mut().enumerate() {
                for c in 0..4 {
                    px[c] = fragment_component(res[c][i]);
                }
            }
            done += m;
        }
    }

    #[inline(always)]
    fn batch(&self, inputs: &dyn BatchInputs, f: Range<usize>, s: &mut Buffers) -> Lanes4 {
        let mut r = [[0.0f32; BATCH]; 4];
        match self {
            Native::Fig2 { a, b, c, d } => {
                let set0 = coords(inputs, 0, &f);
                let set1 = coords(inputs, 1, &f);
                let ta = sample(inputs, *a, &set0, &f);
                let tb = sample(inputs, *b, &set1, &f);
                let tc = sample(inputs, *c, &set0, &f);
                let td = sample(inputs, *d, &set1, &f);
                let e = light(inputs, 0, &f);
                for k in 0..4 {
                    for i in 0..BATCH {
                        let ab = clamp(ta[k][i] * tb[k][i]);
                        let c2 = clamp((tc[k][i] + -0.5) * 2.0);
                        let d2 = clamp((td[k][i] + -0.5) * 2.0);
                        let sum = clamp(ab + clamp(c2 * d2));
                        r[k][i] = clamp(sum * e[k][i] * 8.0);
                    }
                }
            }
            Native::Brdf(terms) => {
                let set0 = coords(inputs, 0, &f);
                let set1 = coords(inputs, 1, &f);
                for (t, &(g, h)) in terms.iter().enumerate() {
                    let tg = sample(inputs, g, &set0, &f);
                    let th = sample(inputs, h, &set1, &f);
                    for k in 0..4 {
                        for i in 0..BATCH {
                            let gh = clamp(tg[k][i] * th[k][i]);
                            s.acc[k][i] = if t == 0 { gh } else { clamp(s.acc[k][i] + gh) };
                        }
                    }
                }
                let e = light(inputs, 0, &f);
                for k in 0..4 {
                    for i in 0..BATCH {
                        r[k][i] = clamp(s.acc[k][i] * e[k][i] * 4.0);
                    }
                }
            }
            Native::Shadow { g, h, maps } => {
                for (l, &map) in maps.iter().enumerate() {
                    let l = l as u32;
                    let tg = sample(inputs, *g, &coords(inputs, 2 * l, &f), &f);
                    let th = sample(inputs, *h, &coords(inputs, 2 * l + 1, &f), &f);
                    let sc = coords(inputs, 8 + l, &f);
                    let mut stored: Lane = [0.0; BATCH];
                    inputs.sample_depth(map, &sc, f.clone(), &mut stored);
                    let e = light(inputs, l, &f);
                    let mut lit: Lane = [0.0; BATCH];
                    for i in 0..BATCH {
                        let depth = sc[2][i] / sc[3][i];
                        lit[i] = if depth <= stored[i] { 1.0 } else { 0.0 };
                    }
                    for k in 0..4 {
                        for i in 0..BATCH {
                            let fr = clamp(tg[k][i] * th[k][i]);
                            let term = clamp(clamp(fr * lit[i]) * e[k][i]);
                            s.acc[k][i] = if l == 0 {
                                term
                            } else {
                                clamp(s.acc[k][i] + term)
                            };
                        }
                    }
                }
                for k in 0..4 {
                    for i in 0..BATCH {
                        r[k][i] = clamp(s.acc[k][i] * 0.5 * 4.0);
                    }
                }
            }
            Native::Glossy { mirror, glossy } => {
                let set0 = coords(inputs, 0, &f);
                let tm = sample(inputs, *mirror, &set0, &f);
                let tg = sample(inputs, *glossy, &set0, &f);
                let mut t1 = coords(inputs, 1, &f);
                t1.iter_mut().flatten().for_each(|x| *x = clamp(*x));
                for k in 0..4 {
                    for i in 0..BATCH {
                        let wi = clamp(max(t1[0][i], 0.0));
                        let wo = clamp(max(t1[1][i], 0.0));
                        let t = clamp(wi + wo);
                        r[k][i] = clamp(tm[k][i] * (1.0 - t) + tg[k][i] * t);
                    }
                }
            }
        }
        r
    }
}

struct Buffers {
    acc: Lanes4,
}

impl Default for Buffers {
    fn default() -> Buffers {
        Buffers {
            acc: [[0.0; BATCH]; 4],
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

#[inline(always)]
fn coords(inputs: &dyn BatchInputs, set: u32, f: &Range<usize>) -> Lanes4 {
    let mut c = [[0.0; BATCH]; 4];
    inputs.coord_set(set, f.clone(), &mut c);
    c
}

#[inline(always)]
fn sample(inputs: &dyn BatchInputs, t: u16, c: &Lanes4, f: &Range<usize>) -> Lanes4 {
    let mut v = [[0.0; BATCH]; 4];
    inputs.sample(t, c, f.clone(), &mut v);
    v.iter_mut().flatten().for_each(|x| *x = clamp(*x));
    v
}

#[inline(always)]
fn light(inputs: &dyn BatchInputs, l: u32, f: &Range<usize>) -> Lanes4 {
    let mut v = [[0.0; BATCH]; 4];
    inputs.light(l, f.clone(), &mut v);
    v.iter_mut().flatten().for_each(|x| *x = clamp(*x));
    v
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
        vm.run(&inputs, 0..NAIVE_FRAGMENTS, &mut got);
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
            b.iter(|| vm.run_with(&mut scratch, &inputs, 0..FRAGMENTS, black_box(&mut out)))
        });
        group.bench_function(BenchmarkId::new("vm-par", name), |b| {
            b.iter(|| vm.run_parallel(&inputs, black_box(&mut out)))
        });
        if lowp::eligible(&compiled.scalar).is_ok() {
            let lvm = LowpVm::new(&compiled.bytecode);
            group.bench_function(BenchmarkId::new("lowp", name), |b| {
                b.iter(|| lvm.run(&inputs, 0..FRAGMENTS, black_box(&mut out)))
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
    let names = ["fig2", "brdf3", "brdf5", "shadow4", "glossy"];
    let sources: Vec<(&str, String)> = names.iter().map(|&n| (n, source(n))).collect();

    let mut g = c.benchmark_group("parse");
    for (name, src) in &sources {
        g.bench_function(*name, |b| {
            b.iter(|| front::parse(black_box(src), &Limits::default()).is_ok())
        });
    }
    g.finish();

    let programs: Vec<(&str, Program)> = sources.iter().map(|(n, s)| (*n, parse(s))).collect();
    let mut g = c.benchmark_group("lower");
    for (name, p) in &programs {
        g.bench_function(*name, |b| b.iter(|| lower(black_box(p)).is_ok()));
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

criterion_group!(benches, compile_stages, execute);
criterion_main!(benches);
