//! `texshade eval FILE`: run a shader on one fragment with inputs from the command line.

use std::collections::BTreeSet;

use texshade_compiler::machine::Machine;
use texshade_vm::exec::lowp::LowpVm;
use texshade_vm::exec::Vm;
use texshade_vm::program::Item;
use texshade_vm::{ConstantInputs, Input, Program, ProgramInfo, Value};

use super::source::Source;
use super::{CmdResult, Failure};

/// The engine that runs the fragment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// The naive stack interpreter (the oracle).
    Naive,
    /// The compiled bytecode VM, on a batch of one.
    Vm,
    /// The compiled bytecode on the Q2.13 fixed-point VM (refused, with the reason, for a
    /// program the compiler cannot bound in lowp).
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
    engine: Engine,
    bindings: &Bindings,
    json: bool,
    machine: &Machine,
) -> CmdResult {
    bindings.check_repeats()?;
    let source = Source::read(file)?;
    let (program, info) = source.program(&machine.limits())?;
    let inputs = constant_inputs(&program, &info, bindings);
    let failed = |e: &dyn std::fmt::Display| Failure::Error(format!("error: {}: {e}", source.name));
    let rgba = match engine {
        Engine::Naive => texshade_vm::run(&program, &inputs).map_err(|e| failed(&e))?,
        Engine::Vm | Engine::Lowp => {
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

/// The lights and the interpolated coordinate sets the program reads from its inputs: a
/// set rebound by `texgen` before a stage reads it comes from that `texgen`, not from the
/// command line.
fn read_from_inputs(program: &Program, info: &ProgramInfo) -> (BTreeSet<u32>, BTreeSet<u32>) {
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
                        Input::Texture { set, .. } | Input::TexCoord(set) | Input::Depth(set) => {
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
    (lights, sets)
}

/// Map names on the command line to the program's interned ids. A texture, param, light
/// or coordinate set the program does not read is reported on standard error and
/// otherwise ignored.
pub fn constant_inputs(program: &Program, info: &ProgramInfo, b: &Bindings) -> ConstantInputs {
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
    let (lights, sets) = read_from_inputs(program, info);
    for (i, v) in &b.lights {
        if !lights.contains(i) {
            eprintln!("warning: the shader reads no light {i}");
        }
        put(&mut inputs.lights, *i, *v);
    }
    for (k, v) in &b.texcoords {
        if !sets.contains(k) {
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
