//! The `texshade` command. Exit status: 0 on success, 2 on a usage error, 1 otherwise.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use texshade::cli::{self, args, eval::Engine};

/// The allocator of the command. It is the binary's choice, not the library's: a crate that
/// embeds texshade keeps its own. The scheduler's search makes and drops many small
/// vectors; under glibc's malloc the allocator was a sixth of its instructions
/// (callgrind, `schedule` of shadow4).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "texshade",
    version,
    about = "Texture shaders (McCool & Heidrich 1999): stack programs compiled to an 8-bank VLIW machine"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a shader and print its stage, input and instruction counts.
    Check {
        /// Shader file (concise form or the paper's listing); `-` for standard input.
        file: String,
        /// Machine description (TOML) whose stack depth limits the program.
        #[arg(long)]
        machine: Option<String>,
    },
    /// Run a shader on one fragment and print the fragment colour.
    Eval {
        /// Shader file (concise form or the paper's listing) or bytecode (`compile --emit
        /// bytecode`, recognised by its header); `-` for standard input.
        file: String,
        /// Which engine runs the fragment [default: naive for a shader, vm for bytecode].
        #[arg(long, value_enum)]
        engine: Option<Engine>,
        /// The sample texture NAME returns (a bare NAME samples as 0,0,0,0).
        #[arg(long = "texture", value_name = "NAME=r,g,b,a", value_parser = args::texture)]
        textures: Vec<(String, [f32; 4])>,
        /// The primary colour (irradiance) of light L.
        #[arg(long = "light", value_name = "L=r,g,b,a", value_parser = args::indexed)]
        lights: Vec<(u32, [f32; 4])>,
        /// Coordinate set K.
        #[arg(long = "texcoord", value_name = "K=s,t,r,q", value_parser = args::indexed)]
        texcoords: Vec<(u32, [f32; 4])>,
        /// A host-set param.
        #[arg(long = "param", value_name = "NAME=r,g,b,a", value_parser = args::param)]
        params: Vec<(String, [f32; 4])>,
        /// The interpolated vertex colour.
        #[arg(long, value_name = "r,g,b,a", value_parser = args::parse_rgba, allow_hyphen_values = true)]
        color: Option<[f32; 4]>,
        /// Print `{"rgba":[r,g,b,a]}` instead of four numbers.
        #[arg(long)]
        json: bool,
        /// Machine description (TOML) for the vm engine and the stack depth limit.
        #[arg(long)]
        machine: Option<String>,
        /// Run every fragment of a batch file (JSON of f32 bit patterns: per-fragment
        /// coordinate sets, lights, params, colour, and textures with texels) and print
        /// each fragment's colour bits as JSON (src/cli/eval_batch.rs, docs/gpu.md).
        #[arg(long, value_name = "INPUTS.json", conflicts_with_all = ["textures", "lights", "texcoords", "params", "color", "json"])]
        batch: Option<String>,
    },
    /// Compile a shader for the VLIW machine and show its schedule (or JSON, dot, bytecode).
    Compile(cli::compile::CompileArgs),
    /// Render a scene to PNG (with no SCENE, the embedded default scene).
    Render(cli::render::RenderArgs),
    /// Factor an analytic BRDF into separable texture terms and write them with their shaders.
    Factor(cli::factor::FactorArgs),
    /// Render a scene's exact f64 reference and measure an engine or image against it.
    Reference(cli::reference::ReferenceArgs),
    /// Sweep methods on a scene: time per frame against error vs the reference, with a chart.
    Tradeoff(cli::tradeoff::TradeoffArgs),
    /// Sweep machine parameters over a set of shaders: throughput against hardware cost,
    /// the Pareto front and each machine's binding resource (table and chart).
    Explore(cli::explore::ExploreArgs),
    /// Time the engines on one shader over procedural fragments, and check they agree.
    Bench(cli::bench::BenchArgs),
}

fn main() -> ExitCode {
    // An interrupted command leaves no temporary output behind.
    cli::output::guard_signals();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help and version to stdout with status 0, usage errors with 2.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    // A copy forced by `TEXSHADE_ISA` that is no copy, or one the CPU lacks, is a usage
    // error before anything runs (the library would quietly take the widest).
    if let Err(e) = texshade_vm::exec::Isa::forced() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let result = match cli.command {
        Command::Check { file, machine } => cli::compile::machine(machine.as_deref())
            .and_then(|m| cli::check::run(&file, &m.limits())),
        Command::Eval {
            file,
            engine,
            textures,
            lights,
            texcoords,
            params,
            color,
            json,
            machine,
            batch,
        } => {
            let bindings = cli::eval::Bindings {
                textures,
                lights,
                texcoords,
                params,
                color,
            };
            let named = machine.is_some();
            cli::compile::machine(machine.as_deref()).and_then(|m| match &batch {
                Some(b) => cli::eval_batch::run(&file, b, engine, &m),
                None => cli::eval::run(&file, engine, &bindings, json, &m, named),
            })
        }
        Command::Compile(args) => cli::compile::run(&args),
        Command::Render(args) => cli::render::run(&args),
        Command::Factor(args) => cli::factor::run(&args),
        Command::Reference(args) => cli::reference::run(&args),
        Command::Tradeoff(args) => cli::tradeoff::run(&args),
        Command::Explore(args) => cli::explore::run(&args),
        Command::Bench(args) => cli::bench::run(&args, &texshade_vm::Limits::default()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("{failure}");
            ExitCode::from(failure.exit_code() as u8)
        }
    }
}
