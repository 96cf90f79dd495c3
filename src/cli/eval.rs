//! `texshade eval FILE`: run a shader on one fragment with inputs from the command line.
//!
//! FILE is shader text or bytecode (`texshade compile --emit bytecode`), recognised by the
//! bytecode's magic number, not by the name. Bytecode runs on the vm (its default engine);
//! it holds no stack program for the naive interpreter, and no proof of a lowp bound, so
//! those engines refuse it with the reason. Names bind through the bytecode's own texture
//! and param tables.

use std::collections::BTreeSet;

use texshade_compiler::machine::Machine;
use texshade_vm::bytecode::{Bytecode, Coords, InputSource};
use texshade_vm::exec::lowp::LowpVm;
use texshade_vm::exec::Vm;
use texshade_vm::program::Item;
use texshade_vm::{ConstantInputs, Input, Program, ProgramInfo, Value};

use super::source::{ShaderFile, Source};
use super::{CmdResult, Failure};

/// The engine that runs the fragment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// The naive stack interpreter (the oracle; not for bytecode, which has no stack
    /// program).
    Naive,
    /// The compiled bytecode VM, on a batch of one.
    Vm,
    /// The compiled bytecode on the Q2.13 fixed-point VM (refused, with the reason, for a
    /// program the compiler cannot bound in lowp, and for a bytecode file, whose bound
    /// cannot be proven without the compiler's form of the program).
    Lowp,
}

/// The fragment's inputs as given on the command line.
#[derive(Clone, Debug, Default)]
pub struct Bindings {
    pub textures: Vec<(String, [f32; 4])>,
    pub lights: Vec<(u32, [f32; 4])>,
    pub texcoords: Vec<(u32, [f32; 4])>,
    pub params: Vec<(String, [f32; 4])>,
    pub color: Option<[f32; 4]>,
}

pub fn run(
    file: &str,
    engine: Option<Engine>,
    bindings: &Bindings,
    json: bool,
    machine: &Machine,
    machine_named: bool,
) -> CmdResult {
    bindings.check_repeats()?;
    let rgba = match ShaderFile::read(file)? {
        ShaderFile::Text(source) => run_source(&source, engine, bindings, machine)?,
        ShaderFile::Bytecode { name, bytecode } => {
            if machine_named {
                // The schedule was fixed when the file was compiled; say so rather than
                // let the option look as if it had been applied.
                eprintln!(
                    "warning: --machine does not apply to {name}: bytecode carries the \
                     schedule it was compiled with"
                );
            }
            run_bytecode(&name, &bytecode, engine, bindings)?
        }
    };
    let mut line = format_rgba(rgba, json);
    line.push('\n');
    super::output::emit(None, line.as_bytes())
}

/// A shader's text on any engine (the naive interpreter by default).
fn run_source(
    source: &Source,
    engine: Option<Engine>,
    bindings: &Bindings,
    machine: &Machine,
) -> Result<Value, Failure> {
    let (program, info) = source.program(&machine.limits())?;
    let inputs = constant_inputs(&Reads::of_program(&program, &info), bindings);
    let failed = |e: &dyn std::fmt::Display| Failure::Error(format!("error: {}: {e}", source.name));
    let engine = engine.unwrap_or(Engine::Naive);
    if engine == Engine::Naive {
        return texshade_vm::run(&program, &inputs).map_err(|e| failed(&e));
    }
    let compiled = texshade_compiler::compile(&program, machine).map_err(|e| failed(&e))?;
    let mut out = [[0.0f32; 4]; 1];
    if engine == Engine::Vm {
        Vm::new(&compiled.bytecode)
            .run(&inputs, 0..1, &mut out)
            .map_err(|e| failed(&e))?;
    } else {
        texshade_compiler::lowp::eligible(&compiled.scalar)
            .map_err(|e| failed(&format_args!("lowp cannot run it: {e}")))?;
        LowpVm::new(&compiled.bytecode)
            .run(&inputs, 0..1, &mut out)
            .map_err(|e| failed(&e))?;
    }
    Ok(Value(out[0]))
}

/// Why lowp does not run a bytecode file (in `eval` and in `bench`).
pub const LOWP_ON_BYTECODE: &str = "lowp cannot run bytecode: its error bound is proven on \
    the compiler's scalar form of the program, which a bytecode file does not hold (run lowp \
    on the shader's source)";

/// Bytecode on the VM (the default, and the only engine that runs it).
fn run_bytecode(
    name: &str,
    bytecode: &Bytecode,
    engine: Option<Engine>,
    bindings: &Bindings,
) -> Result<Value, Failure> {
    match engine.unwrap_or(Engine::Vm) {
        Engine::Naive => Err(Failure::Usage(format!(
            "error: {name} is bytecode, which holds no stack program for the naive \
             interpreter: use --engine vm, or eval the shader's source"
        ))),
        Engine::Lowp => Err(Failure::Error(format!("error: {name}: {LOWP_ON_BYTECODE}"))),
        Engine::Vm => {
            let vm = Vm::new(bytecode);
            let inputs = constant_inputs(&Reads::of_bytecode(bytecode), bindings);
            let mut out = [[0.0f32; 4]; 1];
            vm.run(&inputs, 0..1, &mut out)
                .map_err(|e| Failure::Error(format!("error: {name}: {e}")))?;
            Ok(Value(out[0]))
        }
    }
}

/// Four numbers with six decimals, or `{"rgba":[r,g,b,a]}` with every digit needed to
/// read the f32 back exactly.
pub fn format_rgba(v: Value, json: bool) -> String {
    let [r, g, b, a] = v.0;
    if json {
        serde_json::json!({ "rgba": [r, g, b, a] }).to_string()
    } else {
        format!("{r:.6} {g:.6} {b:.6} {a:.6}")
    }
}

impl Bindings {
    /// The same texture, param, light or coordinate set given twice is a usage error: which
    /// value was meant cannot be known.
    fn check_repeats(&self) -> Result<(), Failure> {
        fn first_repeat<K: Ord + Clone>(keys: impl Iterator<Item = K>) -> Option<K> {
            let mut seen = BTreeSet::new();
            keys.into_iter().find(|k| !seen.insert(k.clone()))
        }
        let repeat = first_repeat(self.textures.iter().map(|t| &t.0))
            .map(|n| format!("--texture {n}"))
            .or_else(|| {
                first_repeat(self.params.iter().map(|p| &p.0)).map(|n| format!("--param {n}"))
            })
            .or_else(|| {
                first_repeat(self.lights.iter().map(|l| l.0)).map(|l| format!("--light {l}"))
            })
            .or_else(|| {
                first_repeat(self.texcoords.iter().map(|c| c.0)).map(|k| format!("--texcoord {k}"))
            });
        match repeat {
            Some(what) => Err(Failure::Usage(format!(
                "error: {what} is given more than once"
            ))),
            None => Ok(()),
        }
    }
}

/// What a shader reads from outside: its texture and param names (in the order of their
/// indices), the lights, and the interpolated coordinate sets (a set rebound by `texgen`
/// before a stage reads it comes from that `texgen`, not from the command line).
pub struct Reads<'a> {
    pub textures: Vec<&'a str>,
    pub params: Vec<&'a str>,
    pub lights: BTreeSet<u32>,
    pub sets: BTreeSet<u32>,
}

impl<'a> Reads<'a> {
    pub fn of_program(program: &'a Program, info: &ProgramInfo) -> Reads<'a> {
        let (mut lights, mut sets) = (BTreeSet::new(), BTreeSet::new());
        let mut rebound = BTreeSet::new();
        for item in &program.items {
            match item {
                Item::Stage(id) => {
                    let Some(stage) = info.stages.get(id.0 as usize) else {
                        continue;
                    };
                    for input in &stage.inputs {
                        match *input {
                            Input::Lighting(l) => {
                                lights.insert(l);
                            }
                            Input::Texture { set, .. }
                            | Input::TexCoord(set)
                            | Input::Depth(set) => {
                                if !rebound.contains(&set) {
                                    sets.insert(set);
                                }
                            }
                            Input::Color => {}
                        }
                    }
                }
                Item::TexGen(tg) => rebound.extend((0..tg.count).map(|i| tg.set.saturating_add(i))),
            }
        }
        Reads {
            textures: program.textures.iter().map(String::as_str).collect(),
            params: program.params.iter().map(String::as_str).collect(),
            lights,
            sets,
        }
    }

    /// The same from bytecode: its texture and param tables, and its stages' inputs (a set
    /// bound by `texgen` is read there as an earlier stage's result, not as a set).
    pub fn of_bytecode(bc: &'a Bytecode) -> Reads<'a> {
        let (mut lights, mut sets) = (BTreeSet::new(), BTreeSet::new());
        for input in bc.stages.iter().flat_map(|s| &s.inputs) {
            match input.source {
                InputSource::Lighting(l) => {
                    lights.insert(l);
                }
                InputSource::Texture {
                    coords: Coords::Set(k),
                    ..
                }
                | InputSource::TexCoord(Coords::Set(k))
                | InputSource::Depth(Coords::Set(k)) => {
                    sets.insert(k);
                }
                _ => {}
            }
        }
        Reads {
            textures: bc.textures.iter().map(|(n, _)| n.as_str()).collect(),
            params: bc.params.iter().map(String::as_str).collect(),
            lights,
            sets,
        }
    }
}

/// Map names on the command line to the shader's indices. A texture, param, light or
/// coordinate set the shader does not read is reported on standard error and otherwise
/// ignored.
pub fn constant_inputs(reads: &Reads, b: &Bindings) -> ConstantInputs {
    let mut inputs = ConstantInputs {
        textures: vec![[0.0; 4]; reads.textures.len()],
        params: vec![[0.0; 4]; reads.params.len()],
        color: b.color.unwrap_or([0.0; 4]),
        ..ConstantInputs::default()
    };
    for (name, v) in &b.textures {
        match reads.textures.iter().position(|t| t == name) {
            Some(t) => inputs.textures[t] = *v,
            None => eprintln!("warning: the shader samples no texture named `{name}`"),
        }
    }
    for (name, v) in &b.params {
        match reads.params.iter().position(|p| p == name) {
            Some(p) => inputs.params[p] = *v,
            None => eprintln!("warning: the shader reads no param named `{name}`"),
        }
    }
    for (i, v) in &b.lights {
        if !reads.lights.contains(i) {
            eprintln!("warning: the shader reads no light {i}");
        }
        put(&mut inputs.lights, *i, *v);
    }
    for (k, v) in &b.texcoords {
        if !reads.sets.contains(k) {
            eprintln!("warning: the shader reads no interpolated coordinate set {k}");
        }
        put(&mut inputs.coord_sets, *k, *v);
    }
    inputs
}

fn put(v: &mut Vec<[f32; 4]>, i: u32, value: [f32; 4]) {
    let i = i as usize;
    if v.len() <= i {
        v.resize(i + 1, [0.0; 4]);
    }
    v[i] = value;
}
