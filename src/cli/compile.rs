//! `texshade compile FILE [--machine FILE] [--emit schedule|json|dot|bytecode|asm] [-o FILE]`.

use std::fmt::Write;

use texshade_compiler::machine::Machine;
use texshade_compiler::{compile, dag, opt, Compiled};
use texshade_vm::bytecode;

use super::output::{self, Planned};
use super::source::Source;
use super::{CmdResult, Failure};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Emit {
    /// The human-readable schedule: summary, cycle x slot timeline, resource pressure.
    Schedule,
    /// The schedule as JSON.
    Json,
    /// The optimised DAG in Graphviz dot.
    Dot,
    /// Binary bytecode (to -o FILE; without -o its disassembly is printed).
    Bytecode,
    /// The bytecode's text form (disassembly).
    Asm,
    /// An OpenGL fragment shader (GLSL 3.30, or 4.00 with `precise`) with the exact
    /// semantics; its interface in the header comment (docs/gpu.md).
    Glsl,
    /// A WGSL fragment shader with the exact semantics (docs/gpu.md).
    Wgsl,
}

#[derive(clap::Args, Debug)]
pub struct CompileArgs {
    /// Shader file (concise form or the paper's listing); `-` for standard input.
    pub file: String,
    /// Machine description (TOML); default: the paper's 8-bank machine of section 6.5.
    #[arg(long)]
    pub machine: Option<String>,
    /// What to write.
    #[arg(long, value_enum, default_value = "schedule")]
    pub emit: Emit,
    /// Output file (default, or `-`: standard output).
    #[arg(short = 'o', long = "output")]
    pub output: Option<String>,
    /// Print what each optimisation pass removed, to standard error.
    #[arg(long)]
    pub stats: bool,
    /// Print the time of each compiler phase, to standard error.
    #[arg(long)]
    pub timing: bool,
    /// `vliw` (the single-pass machine), or the fixed-function multitexture fallback,
    /// printing the pass plan (text, or `--emit json`): `multipass` (1999 hardware, 8-bit
    /// buffers), `multipass-float` (signed f32 buffers) or `multipass=FILE` (a target TOML).
    #[arg(long, default_value = "vliw")]
    pub target: String,
    /// For `--target multipass`: a texture that samples signed values (stored biased on
    /// 8-bit targets); repeatable. Other textures are taken as unsigned. For `--emit
    /// glsl|wgsl`: a texture stored biased in UNORM, which the shader maps by 2x - 1.
    #[arg(long = "signed-texture")]
    pub signed_textures: Vec<String>,
    /// Search for the optimal II, then the optimal length at that II (a branch and
    /// bound over copy-free schedules, the heuristic schedule as fallback), reporting
    /// the best found and the gap when the time limit passes.
    #[arg(long)]
    pub exact: bool,
    /// With `--exact`: seconds of search per stage (default 10).
    #[arg(long = "time-limit", value_name = "S")]
    pub time_limit: Option<f64>,
    /// For `--emit glsl|wgsl`: a stencil texture, bound as one channel s that the shader
    /// samples as (1, 1, 1, s); repeatable.
    #[arg(long = "stencil-texture")]
    pub stencil_textures: Vec<String>,
}

/// Which multitexture target `--target multipass...` names.
enum MultipassTarget<'a> {
    Embedded1999,
    EmbeddedFloat,
    File(&'a str),
}

/// `--target multipass[=FILE]` or `multipass-float`: plan the shader as multitexture
/// passes and write the plan as text (`--emit schedule`, the default) or JSON.
fn run_multipass(args: &CompileArgs, which: MultipassTarget, out: Planned) -> CmdResult {
    use texshade_compiler::multipass::{self, Assumptions, Target};
    if !matches!(args.emit, Emit::Schedule | Emit::Json) {
        return Err(Failure::Usage(format!(
            "error: --emit {} does not apply to --target multipass: a pass plan has a text form (the default) and json",
            clap::ValueEnum::to_possible_value(&args.emit).map_or("?".into(), |v| v.get_name().to_string())
        )));
    }
    let target = match which {
        MultipassTarget::Embedded1999 => Target::multitexture_1999(),
        MultipassTarget::EmbeddedFloat => Target::multitexture_float(),
        MultipassTarget::File(p) => {
            let text = super::source::read_description(p)?;
            Target::from_toml(&text).map_err(|e| Failure::Error(format!("error: {p}: {e}")))?
        }
    };
    let source = Source::read(&args.file)?;
    let (program, _info) = source.program(&Machine::default().limits())?;
    if let Some(name) = args
        .signed_textures
        .iter()
        .find(|n| !program.textures.contains(n))
    {
        return Err(Failure::Usage(format!(
            "error: --signed-texture {name}: {} samples no texture of that name (it has: {})",
            source.name,
            if program.textures.is_empty() {
                "none".to_string()
            } else {
                program.textures.join(", ")
            }
        )));
    }
    let assume = Assumptions {
        signed_textures: args.signed_textures.clone(),
    };
    let plan = multipass::plan_program(&program, &target, &assume).map_err(|e| {
        Failure::Error(format!(
            "error: {}: no multipass implementation on `{}`: {e}",
            source.name, target.name
        ))
    })?;
    let view = plan.view(&program.textures, &program.params);
    let bytes = match args.emit {
        Emit::Json => {
            let mut s = serde_json::to_string_pretty(&view)
                .map_err(|e| Failure::Error(format!("error: {e}")))?;
            s.push('\n');
            s
        }
        _ => view.text(),
    };
    out.write(bytes.as_bytes())
}

/// Load `--machine FILE` or the embedded default.
pub fn machine(path: Option<&str>) -> Result<Machine, Failure> {
    match path {
        None => Ok(Machine::default()),
        Some(p) => {
            let text = super::source::read_description(p)?;
            Machine::from_toml(&text).map_err(|e| Failure::Error(format!("error: {p}: {e}")))
        }
    }
}

/// Parse, check and compile `file` for `machine`.
pub fn compile_file(
    file: &str,
    machine: &Machine,
) -> Result<(Source, Compiled, texshade_vm::Program), Failure> {
    let source = Source::read(file)?;
    let (program, _info) = source.program(&machine.limits())?;
    let compiled = compile(&program, machine)
        .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?;
    Ok((source, compiled, program))
}

pub fn run(args: &CompileArgs) -> CmdResult {
    let out = output::plan(args.output.as_deref().unwrap_or("-"))?;
    let target_file = args.target.strip_prefix("multipass=");
    let inputs: Vec<&str> = [
        Some(args.file.as_str()),
        args.machine.as_deref(),
        target_file,
    ]
    .into_iter()
    .flatten()
    .collect();
    Planned::distinct(&[&out], &inputs)?;
    super::compile_exact::check_target(args.exact, args.time_limit, &args.target)?;
    match args.target.split_once('=') {
        _ if args.target == "vliw" => {}
        None if args.target == "multipass" => {
            return run_multipass(args, MultipassTarget::Embedded1999, out)
        }
        None if args.target == "multipass-float" => {
            return run_multipass(args, MultipassTarget::EmbeddedFloat, out)
        }
        Some(("multipass", file)) if !file.is_empty() => {
            return run_multipass(args, MultipassTarget::File(file), out)
        }
        _ => {
            return Err(Failure::Usage(format!(
                "error: --target `{}`: expected `vliw`, `multipass`, `multipass-float` or `multipass=FILE`",
                args.target
            )))
        }
    }
    let machine = machine(args.machine.as_deref())?;
    let exact = super::compile_exact::options(args.exact, args.time_limit)?;
    if let Some(lang) = gpu_lang(args.emit) {
        if exact.is_some() {
            return Err(Failure::Usage(
                "error: --exact schedules for the VLIW machine; it does not apply to --emit glsl|wgsl"
                    .into(),
            ));
        }
        let (signed, stencil) = (&args.signed_textures, &args.stencil_textures);
        return super::compile_gpu::run(&args.file, lang, signed, stencil, &machine, out);
    }
    let (source, compiled, program, reports) = match exact {
        None => {
            let (s, c, p) = compile_file(&args.file, &machine)?;
            (s, c, p, None)
        }
        Some(opts) => super::compile_exact::compile_file(&args.file, &machine, opts)?,
    };
    if args.stats {
        eprint!("{}", stats_text(&compiled));
    }
    if args.timing {
        let t = compiled.timing;
        eprintln!(
            "timing: lower {:?}, schedule {:?}, verify {:?}, emit {:?}",
            t.lower, t.schedule, t.verify, t.emit
        );
    }
    let bytes: Vec<u8> = match args.emit {
        Emit::Schedule => {
            let mut s = schedule_text(&compiled);
            if let Some(r) = &reports {
                s.push_str(&super::compile_exact::text(r));
            }
            s.into_bytes()
        }
        Emit::Json => {
            let mut v = json(&compiled);
            if let Some(r) = &reports {
                super::compile_exact::add_json(&mut v, r);
            }
            if let Some(o) = v.as_object_mut() {
                let gpu = super::compile_gpu::options(
                    &source.name,
                    &args.signed_textures,
                    &args.stencil_textures,
                );
                o.insert(
                    "interface".into(),
                    super::compile_gpu::interface_json(&program, &gpu),
                );
            }
            let mut s = v.to_string();
            s.push('\n');
            s.into_bytes()
        }
        Emit::Dot => {
            let dag = dag::build(&program)
                .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?;
            let (dag, _) = opt::optimise(&dag);
            dag.to_dot().into_bytes()
        }
        // Binary where the user named the output (`-o -` too); its text on a bare stdout.
        Emit::Bytecode if args.output.is_some() => bytecode::encode(&compiled.bytecode),
        Emit::Bytecode | Emit::Asm => bytecode::text::disassemble(&compiled.bytecode).into_bytes(),
        // Returned above without the schedule; the same text here.
        Emit::Glsl | Emit::Wgsl => {
            let gpu = super::compile_gpu::options(
                &source.name,
                &args.signed_textures,
                &args.stencil_textures,
            );
            let lang = gpu_lang(args.emit).unwrap_or(super::compile_gpu::Lang::Glsl);
            super::compile_gpu::emit(&program, &gpu, lang)
                .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?
                .into_bytes()
        }
    };
    out.write(&bytes)
}

/// The GPU back end `--emit` names, if it names one.
fn gpu_lang(emit: Emit) -> Option<super::compile_gpu::Lang> {
    match emit {
        Emit::Glsl => Some(super::compile_gpu::Lang::Glsl),
        Emit::Wgsl => Some(super::compile_gpu::Lang::Wgsl),
        _ => None,
    }
}

/// Every stage's schedule, the output stage marked when there are several.
pub fn schedule_text(c: &Compiled) -> String {
    let mut out = String::new();
    if let Some(split) = &c.split {
        let _ = writeln!(
            out,
            "split into {} passes: a stage did not fit the machine in one pass",
            c.schedules.len()
        );
        for k in &split.carried {
            let _ = writeln!(
                out,
                "  `{}` ({} instructions) carries {} value(s) to `{}` as coordinate sets {}..={} (texgen)",
                k.from,
                k.instructions,
                k.count,
                k.to,
                k.set,
                k.set + k.count - 1
            );
        }
        out.push('\n');
    }
    let several = c.schedules.len() > 1;
    for (i, s) in c.schedules.iter().enumerate() {
        if several {
            let role = if i == c.scalar.output {
                "output stage"
            } else {
                "feeds texgen"
            };
            let _ = writeln!(
                out,
                "== stage {} of {}: `{}` ({role})",
                i + 1,
                c.schedules.len(),
                s.stage
            );
        }
        out.push_str(&s.text());
        if several && i + 1 < c.schedules.len() {
            out.push('\n');
        }
    }
    out
}

/// The SPEC fields for the whole program (sums over stages, which run one after the
/// other on a processing element; registers is the peak of any stage), every bundle
/// tagged with its stage, and each stage's full schedule.
pub fn json(c: &Compiled) -> serde_json::Value {
    let sum = |f: &dyn Fn(&texshade_compiler::sched::Schedule) -> u32| -> u32 {
        c.schedules.iter().map(f).sum()
    };
    let mut bundles = Vec::new();
    let mut stages = Vec::new();
    for (i, s) in c.schedules.iter().enumerate() {
        let v: serde_json::Value = serde_json::to_value(s).unwrap_or(serde_json::Value::Null);
        if let Some(bs) = v.get("bundles").and_then(|b| b.as_array()) {
            for b in bs {
                let mut b = b.clone();
                if let Some(o) = b.as_object_mut() {
                    o.insert("stage".into(), serde_json::json!(i));
                }
                bundles.push(b);
            }
        }
        stages.push(v);
    }
    serde_json::json!({
        "ii": sum(&|s| s.ii),
        "ii_lower_bound": sum(&|s| s.ii_lower_bound),
        "length": sum(&|s| s.length),
        "length_lower_bound": sum(&|s| s.length_lower_bound),
        "registers": c.schedules.iter().map(|s| s.registers).max().unwrap_or(0),
        "registers_used": c.schedules.iter().map(|s| s.registers_used).max().unwrap_or(0),
        "passes": sum(&|s| s.passes),
        "carried": c.split.as_ref().map_or(serde_json::json!([]), |s| {
            serde_json::to_value(&s.carried).unwrap_or(serde_json::Value::Null)
        }),
        "ops": c.scalar.stages.iter().map(|s| s.op_count()).sum::<usize>(),
        "bundles": bundles,
        "stages": stages,
    })
}

fn stats_text(c: &Compiled) -> String {
    let mut out = String::from("optimisation passes:\n");
    for p in &c.stats {
        let _ = writeln!(
            out,
            "  {:<16} removed {:>4} in {} run{}{}",
            p.pass,
            p.removed,
            p.runs,
            if p.runs == 1 { "" } else { "s" },
            if p.lanes > 0 {
                format!(", {} dead lanes", p.lanes)
            } else {
                String::new()
            }
        );
    }
    for s in &c.scalar.stages {
        let _ = writeln!(
            out,
            "  stage {}: {} scalar ops, {} inputs, {} constants",
            s.name,
            s.op_count(),
            s.inputs.len(),
            s.consts.len()
        );
    }
    out
}
