//! The engines `texshade bench` compares, on one compiled shader: each run on a range
//! of fragments from live, recorded or replayed inputs ([`super::bench_tape`]), and timed
//! on one thread (its CPU time) or on several (the wall clock, contiguous chunks).

use std::ops::Range;
use std::time::{Duration, Instant};

use texshade_compiler::{lowp, Compiled};
use texshade_vm::bytecode::Bytecode;
use texshade_vm::exec::lowp::LowpVm;
use texshade_vm::exec::{BatchInputs, Vm, BATCH};
use texshade_vm::Program;

use super::bench_inputs::Procedural;
use super::bench_tape::{FragmentTape, Recorder, Tape, WINDOW};
use super::clock::thread_cpu_time;
use super::{CmdResult, Failure};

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

/// A compiled shader and the engines that can run it.
pub(super) struct Engines {
    /// The stack program for the naive interpreter (`None` for bytecode, which has none).
    program: Option<Program>,
    vm: Vm,
    /// The lowp engine and its proven bound, or why the program has none.
    pub(super) lowp: Result<(LowpVm, f32), String>,
}

/// Where one engine's inputs come from in one call.
#[derive(Clone, Copy)]
enum Feed<'a> {
    Live,
    Record(&'a Recorder),
    Replay(&'a Tape),
}

/// The fragments of each thread's chunk: a multiple of BATCH, so every thread runs
/// whole batches.
fn chunk_len(n: usize, threads: usize) -> usize {
    n.div_ceil(threads.max(1)).div_ceil(BATCH).max(1) * BATCH
}

impl Engines {
    /// Every engine for `program`, compiled as `compiled`; lowp only where the compiler
    /// proves its bound.
    pub(super) fn new(program: Program, compiled: &Compiled) -> Engines {
        Engines {
            vm: Vm::new(&compiled.bytecode),
            lowp: lowp::eligible(&compiled.scalar)
                .map(|b| (LowpVm::new(&compiled.bytecode), b.max_abs_error))
                .map_err(|e| e.to_string()),
            program: Some(program),
        }
    }

    /// The engines that run bytecode: the vm (lowp has no proven bound without the
    /// compiler's form of the program).
    pub(super) fn of_bytecode(bytecode: &Bytecode) -> Engines {
        Engines {
            vm: Vm::new(bytecode),
            lowp: Err(super::eval::LOWP_ON_BYTECODE.to_string()),
            program: None,
        }
    }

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
                let Some(program) = &self.program else {
                    return Err("bytecode holds no stack program for the naive interpreter".into());
                };
                for (px, i) in out.iter_mut().zip(frags) {
                    let f = Procedural::fragment(i);
                    let v = match feed {
                        Feed::Live => texshade_vm::run(program, &f),
                        Feed::Record(r) => texshade_vm::run(program, &FragmentTape::Record(f, r)),
                        Feed::Replay(t) => texshade_vm::run(program, &FragmentTape::Replay(f, t)),
                    }
                    .map_err(|e| e.to_string())?;
                    *px = v.0;
                }
            }
            BenchEngine::Vm => self
                .vm
                .run(batched, frags, out)
                .map_err(|e| e.to_string())?,
            BenchEngine::Lowp => match &self.lowp {
                Ok((vm, _)) => vm.run(batched, frags, out).map_err(|e| e.to_string())?,
                Err(why) => return Err(why.clone()),
            },
        }
        Ok(())
    }

    /// Record the inputs engine `e` reads for the first [`WINDOW`] fragments of each
    /// thread's chunk of `0..out.len()`, one tape per chunk (untimed).
    pub(super) fn record(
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
    pub(super) fn timed(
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

/// highp engines bit for bit; lowp within its bound of the highp result.
pub(super) fn check_agreement(
    engines: &Engines,
    outputs: &[(BenchEngine, Vec<[f32; 4]>)],
) -> CmdResult {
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

#[cfg(test)]
mod tests {
    use super::*;
    use texshade_compiler::compile;
    use texshade_compiler::machine::Machine;
    use texshade_vm::Limits;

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
        let engines = Engines::new(program, &compiled);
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
