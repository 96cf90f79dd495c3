//! `texshade compile FILE --emit glsl|wgsl`: the shader as a GPU fragment shader with
//! texshade's exact semantics (texshade_compiler::gpu, docs/gpu.md), and the interface
//! object that `--emit json` carries.

use std::path::Path;

use texshade_compiler::gpu::{self, GpuOptions};
use texshade_compiler::machine::Machine;
use texshade_vm::Program;

use super::compile::{CompileArgs, Emit};
use super::output;
use super::source::Source;
use super::{CmdResult, Failure};

/// The GPU options from the command line, for `program` read from `name`.
pub fn options(args: &CompileArgs, name: &str) -> GpuOptions {
    GpuOptions {
        source_name: display_name(name),
        signed_textures: args.signed_textures.clone(),
        stencil_textures: args.stencil_textures.clone(),
    }
}

/// A file's name as the header shows it: as given, with `\` as `/`.
fn display_name(name: &str) -> String {
    Path::new(name).to_string_lossy().replace('\\', "/")
}

/// `--emit glsl` or `--emit wgsl`.
pub fn run(args: &CompileArgs, machine: &Machine) -> CmdResult {
    let out = output::plan(args.output.as_deref().unwrap_or("-"))?;
    let source = Source::read(&args.file)?;
    let (program, _info) = source.program(&machine.limits())?;
    let text = emit(&program, &options(args, &source.name), args.emit)
        .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?;
    out.write(text.as_bytes())
}

/// The GLSL or WGSL text of `program`.
pub fn emit(program: &Program, options: &GpuOptions, emit: Emit) -> Result<String, String> {
    let lowered = gpu::lower(program, options).map_err(|e| {
        format!(
            "no exact {} form: {e}",
            if emit == Emit::Wgsl { "WGSL" } else { "GLSL" }
        )
    })?;
    for n in &lowered.interface.notes {
        eprintln!("warning: {n}");
    }
    Ok(match emit {
        Emit::Wgsl => gpu::wgsl::emit(&lowered),
        _ => gpu::glsl::emit(&lowered, gpu::glsl::Dialect::OpenGl),
    })
}

/// `--emit json`'s `"interface"`: the GPU interface of the program, with the GLSL version
/// it needs, or `{"error": reason}` where the back ends refuse it.
pub fn interface_json(program: &Program, options: &GpuOptions) -> serde_json::Value {
    match gpu::lower(program, options) {
        Ok(l) => {
            let mut v = serde_json::to_value(&l.interface).unwrap_or(serde_json::Value::Null);
            if let Some(o) = v.as_object_mut() {
                o.insert(
                    "glsl_version".into(),
                    serde_json::json!(gpu::glsl::version(&l)),
                );
                o.insert("wgsl_entry_point".into(), serde_json::json!("ts_main"));
            }
            v
        }
        Err(e) => serde_json::json!({ "error": e.to_string() }),
    }
}
