//! `texshade compile FILE --emit glsl|wgsl`: the shader as a GPU fragment shader with
//! texshade's exact semantics (texshade_compiler::gpu, docs/gpu.md), and the interface
//! object that `--emit json` carries.

use std::path::Path;

use texshade_compiler::gpu::{self, GpuOptions};
use texshade_compiler::machine::Machine;
use texshade_vm::Program;

use super::output::Planned;
use super::source::Source;
use super::{CmdResult, Failure};

/// Which back end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lang {
    Glsl,
    Wgsl,
}

/// The GPU options from the command line (`--signed-texture`, `--stencil-texture`), for a
/// shader read from `name`.
pub fn options(name: &str, signed: &[String], stencil: &[String]) -> GpuOptions {
    GpuOptions {
        source_name: display_name(name),
        signed_textures: signed.to_vec(),
        stencil_textures: stencil.to_vec(),
    }
}

/// A file's name as the header shows it: as given, with `\` as `/`.
fn display_name(name: &str) -> String {
    Path::new(name).to_string_lossy().replace('\\', "/")
}

/// `--emit glsl` or `--emit wgsl` of `file` to `out`.
pub fn run(
    file: &str,
    lang: Lang,
    signed: &[String],
    stencil: &[String],
    machine: &Machine,
    out: Planned,
) -> CmdResult {
    let source = Source::read(file)?;
    let (program, _info) = source.program(&machine.limits())?;
    let text = emit(&program, &options(&source.name, signed, stencil), lang)
        .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?;
    out.write(text.as_bytes())
}

/// The GLSL or WGSL text of `program`.
pub fn emit(program: &Program, options: &GpuOptions, lang: Lang) -> Result<String, String> {
    let lowered = gpu::lower(program, options).map_err(|e| {
        format!(
            "no exact {} form: {e}",
            if lang == Lang::Wgsl { "WGSL" } else { "GLSL" }
        )
    })?;
    for n in &lowered.interface.notes {
        eprintln!("warning: {n}");
    }
    Ok(match lang {
        Lang::Wgsl => gpu::wgsl::emit(&lowered),
        Lang::Glsl => gpu::glsl::emit(&lowered, gpu::glsl::Dialect::OpenGl),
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
