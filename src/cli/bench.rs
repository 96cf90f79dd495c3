//! `texshade bench FILE`: the engines side by side on the same fragments.
//!
//! Every engine shades fragments `0..N` of [`Procedural`] inputs (textures are cheap
//! functions of the coordinates, coordinates vary per fragment) in one process, timed after
//! one warm-up pass (one thread: the thread's CPU time, so that other processes holding the
//! core are not counted; more threads: the wall clock): `ROUNDS` (5) rounds that take the
//! engines in turn, each engine's fastest round reported (a shared machine only ever slows
//! a round down; one round per engine, as before, gave lowp/vm anywhere from 1.3x to 2.2x
//! on Figure 2 under a load of 10 on 2 cores). Before any number is printed the results are
//! compared: the highp VM must equal the naive interpreter bit for bit, and lowp must stay
//! within the error bound the compiler proved for the program.
//!
//! FILE may be bytecode (`texshade compile --emit bytecode`), recognised by its header:
//! it runs on the vm alone (no stack program for the naive interpreter, no lowp bound
//! without the compiler's form of the program), so nothing is compared.
//!
//! The inputs are in [`super::bench_inputs`], the engines and their timed runs in
//! [`super::bench_engines`], the recorded inputs of `--inputs precomputed` in
//! [`super::bench_tape`], scene files in [`super::bench_scene`].

use std::time::Duration;

use texshade_compiler::compile;
use texshade_compiler::machine::Machine;
use texshade_vm::Limits;

pub use super::bench_engines::BenchEngine;
use super::bench_engines::{check_agreement, Engines};
use super::bench_tape::Tape;
use super::source::ShaderFile;
use super::{CmdResult, Failure};

pub use super::bench_inputs::{Procedural, ProceduralFragment};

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

/// The options of `texshade bench`. A shader takes the engine options, a scene file the
/// scene options; an option of the other form is refused, naming the right one.
#[derive(Clone, Debug, clap::Args)]
pub struct BenchArgs {
    /// Shader file (concise form or the paper's listing), or bytecode (`compile --emit
    /// bytecode`, recognised by its header); `-` for standard input; or a scene file
    /// (`.toml`).
    pub file: String,
    /// Shaders: engines to run, comma-separated: naive, vm, lowp (default all three; lowp
    /// is skipped, with a note, for a program it cannot run within a proven bound).
    /// Bytecode runs on vm only: naive is refused and lowp skipped, each with the reason.
    #[arg(long, value_name = "LIST", value_parser = engine_list)]
    pub engines: Option<EngineList>,
    /// Shaders: fragments to shade per engine, 1 to 2^25 (default 2^20).
    #[arg(long, value_name = "N", value_parser = super::args::count(super::args::MAX_FRAGMENTS))]
    pub fragments: Option<usize>,
    /// Shaders: threads per engine, contiguous chunks of the fragments, 1 to 256 (default 1).
    #[arg(long, value_name = "T", value_parser = super::args::count(super::args::MAX_THREADS))]
    pub threads: Option<usize>,
    /// Print `{"fragments": N, "threads": T, "engines": {NAME: {"mfrag_per_s": X}}}`.
    #[arg(long)]
    pub json: bool,
    /// Shaders: inputs computed in the timed region (`live`, the default), or recorded per
    /// engine beforehand and replayed from memory (`precomputed`: the engines' own speed).
    #[arg(long, value_enum, value_name = "MODE")]
    pub inputs: Option<InputMode>,
    /// For a scene file (`.toml`): --size, --frames, --engine.
    #[command(flatten)]
    pub scene: super::bench_scene::SceneArgs,
}

/// What `bench SHADER` runs, with the defaults filled in.
struct ShaderBench<'a> {
    file: &'a str,
    engines: EngineList,
    fragments: usize,
    threads: usize,
    inputs: InputMode,
    json: bool,
}

impl BenchArgs {
    fn is_scene(&self) -> bool {
        self.file.ends_with(".toml")
    }

    /// The first option given that belongs to the other form of the command.
    fn misplaced(&self) -> Option<&'static str> {
        let given: &[(&'static str, bool)] = if self.is_scene() {
            &[
                ("--engines", self.engines.is_some()),
                ("--fragments", self.fragments.is_some()),
                ("--threads", self.threads.is_some()),
                ("--inputs", self.inputs.is_some()),
            ]
        } else {
            &[
                ("--size", self.scene.size.is_some()),
                ("--frames", self.scene.frames.is_some()),
                ("--engine", self.scene.engine.is_some()),
            ]
        };
        given.iter().find_map(|&(name, is)| is.then_some(name))
    }

    /// The shader form with its defaults: every engine, or for bytecode (`bytecode`)
    /// those that can run it.
    fn shader(&self, bytecode: bool) -> ShaderBench<'_> {
        let all = if bytecode {
            vec![BenchEngine::Vm, BenchEngine::Lowp]
        } else {
            vec![BenchEngine::Naive, BenchEngine::Vm, BenchEngine::Lowp]
        };
        ShaderBench {
            file: &self.file,
            engines: self.engines.clone().unwrap_or(EngineList(all)),
            fragments: self.fragments.unwrap_or(1 << 20),
            threads: self.threads.unwrap_or(1),
            inputs: self.inputs.unwrap_or(InputMode::Live),
            json: self.json,
        }
    }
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
    if let Some(option) = args.misplaced() {
        return Err(Failure::Usage(if args.is_scene() {
            format!("error: {option} is for a shader; a scene file takes `bench SCENE.toml [--size WxH] [--frames K] [--engine E]`")
        } else {
            format!("error: {option} is for a scene file; a shader takes `bench SHADER [--engines LIST] [--fragments N] [--threads T] [--inputs live|precomputed]`")
        }));
    }
    if args.is_scene() {
        return super::bench_scene::run(&args.file, &args.scene, args.json);
    }
    if args.engines.as_ref().is_some_and(|e| e.0.is_empty()) {
        return Err(Failure::Usage("error: --engines names no engine".into()));
    }
    let (args, engines) = match ShaderFile::read(&args.file)? {
        ShaderFile::Text(source) => {
            let (program, _) = source.program(limits)?;
            let compiled = compile(&program, &Machine::default())
                .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?;
            (args.shader(false), Engines::new(program, &compiled))
        }
        ShaderFile::Bytecode { name, bytecode } => {
            let args = args.shader(true);
            if args.engines.0.contains(&BenchEngine::Naive) {
                return Err(Failure::Usage(format!(
                    "error: {name} is bytecode, which holds no stack program for the naive \
                     interpreter: leave naive out of --engines, or bench the shader's source"
                )));
            }
            (args, Engines::of_bytecode(&bytecode))
        }
    };
    let args = &args;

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

fn print_report(args: &ShaderBench, measured: &[Measured]) {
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
}
