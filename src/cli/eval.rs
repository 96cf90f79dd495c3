//! `texshade eval FILE`: run a shader on one fragment with inputs from the command line.

use texshade_compiler::machine::Machine;
use texshade_vm::exec::Vm;
use texshade_vm::{ConstantInputs, Program, Value};

use super::source::Source;
use super::{CmdResult, Failure};

/// The engine that runs the fragment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// The naive stack interpreter (the oracle).
    Naive,
    /// The compiled bytecode VM, on a batch of one.
    Vm,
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
    engine: Engine,
    bindings: &Bindings,
    json: bool,
    machine: &Machine,
) -> CmdResult {
    let source = Source::read(file)?;
    let (program, _info) = source.program(&machine.limits())?;
    let inputs = constant_inputs(&program, bindings);
    let rgba = match engine {
        Engine::Naive => texshade_vm::run(&program, &inputs)
            .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?,
        Engine::Vm => {
            let compiled = texshade_compiler::compile(&program, machine)
                .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?;
            let vm = Vm::new(&compiled.bytecode);
            let mut out = [[0.0f32; 4]; 1];
            vm.run(&inputs, 0..1, &mut out);
            Value(out[0])
        }
    };
    let mut line = format_rgba(rgba, json);
    line.push('\n');
    super::output::emit(None, line.as_bytes())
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

/// Map names on the command line to the program's interned ids. A name the program does
/// not use is reported on standard error and otherwise ignored.
pub fn constant_inputs(program: &Program, b: &Bindings) -> ConstantInputs {
    let mut inputs = ConstantInputs {
        textures: vec![[0.0; 4]; program.textures.len()],
        params: vec![[0.0; 4]; program.params.len()],
        color: b.color.unwrap_or([0.0; 4]),
        ..ConstantInputs::default()
    };
    for (name, v) in &b.textures {
        match program.find_texture(name) {
            Some(t) => inputs.textures[t.0 as usize] = *v,
            None => eprintln!("warning: the shader samples no texture named `{name}`"),
        }
    }
    for (name, v) in &b.params {
        match program.find_param(name) {
            Some(p) => inputs.params[p.0 as usize] = *v,
            None => eprintln!("warning: the shader reads no param named `{name}`"),
        }
    }
    for (i, v) in &b.lights {
        put(&mut inputs.lights, *i, *v);
    }
    for (k, v) in &b.texcoords {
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
