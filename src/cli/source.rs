//! Reading a shader file and turning its errors into rendered diagnostics; the warnings of
//! a scene's material shaders shown the same way.

use std::collections::BTreeSet;
use std::io::Read;
use std::path::Path;

use texshade_compiler::front;
use texshade_pipeline::file_limit::{self, MAX_DESCRIPTION_BYTES, MAX_SHADER_BYTES};
use texshade_pipeline::Scene;
use texshade_vm::bytecode::{self, Bytecode};
use texshade_vm::{Limits, Program, ProgramInfo};

use super::Failure;

/// A machine (`--machine`) or multitexture target (`--target`, `--engine multipass=`)
/// description, read with the same byte limit as every file the pipeline reads, so a
/// device or an endless file is an error rather than an allocation as large as memory.
pub fn read_description(path: &str) -> Result<String, Failure> {
    file_limit::read_text(Path::new(path), MAX_DESCRIPTION_BYTES)
        .map_err(|e| Failure::Error(format!("error: cannot read `{path}`: {e}")))
}

/// A shader source read from a file (or standard input for `-`), at most
/// [`MAX_SHADER_BYTES`] long.
pub struct Source {
    pub name: String,
    pub text: String,
}

/// A file named on the command line, at most [`MAX_SHADER_BYTES`] long: its name as shown
/// in messages (`<stdin>` for `-`) and its bytes.
fn read_bytes(path: &str) -> Result<(String, Vec<u8>), Failure> {
    if path == "-" {
        let mut bytes = Vec::new();
        std::io::stdin()
            .take(MAX_SHADER_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| Failure::Error(format!("error: cannot read standard input: {e}")))?;
        if bytes.len() as u64 > MAX_SHADER_BYTES {
            return Err(Failure::Error(format!(
                "error: standard input is longer than the shader limit of {MAX_SHADER_BYTES} bytes"
            )));
        }
        return Ok(("<stdin>".to_string(), bytes));
    }
    let bytes = file_limit::read(Path::new(path), MAX_SHADER_BYTES)
        .map_err(|e| Failure::Error(format!("error: cannot read `{path}`: {e}")))?;
    Ok((path.to_string(), bytes))
}

impl Source {
    pub fn read(path: &str) -> Result<Source, Failure> {
        let (name, bytes) = read_bytes(path)?;
        Source::from_bytes(name, bytes)
    }

    /// The text of a file, which must be UTF-8.
    fn from_bytes(name: String, bytes: Vec<u8>) -> Result<Source, Failure> {
        let text = String::from_utf8(bytes).map_err(|e| {
            let at = e.utf8_error().valid_up_to();
            let valid = std::str::from_utf8(&e.as_bytes()[..at]).unwrap_or("");
            let (line, col) = front::line_col(valid, at);
            Failure::Error(format!(
                "error: {name}:{line}:{col}: not UTF-8 text (invalid byte at offset {at})"
            ))
        })?;
        Ok(Source { name, text })
    }

    /// Parse and check; on failure the diagnostics rendered against the source. The
    /// warnings of a valid program go to standard error in the same form, and change
    /// nothing else (the exit status stays 0).
    pub fn program(&self, limits: &Limits) -> Result<(Program, ProgramInfo), Failure> {
        let checked = front::parse(&self.text, limits);
        if let Ok((_, info)) = &checked {
            let warnings = front::warnings(info);
            if !warnings.is_empty() {
                eprint!(
                    "{}",
                    front::render_warnings(&warnings, &self.name, &self.text)
                );
            }
        }
        checked.map_err(|diags| {
            let mut out = front::render(&diags, &self.name, &self.text);
            let n = diags.len();
            out.push_str(&format!(
                "error: `{}` has {n} error{}",
                self.name,
                if n == 1 { "" } else { "s" }
            ));
            Failure::Error(out)
        })
    }
}

/// What `eval` and `bench` run: shader text, or bytecode (`texshade compile --emit
/// bytecode`), told apart by the bytecode's magic number at the start of the file, whatever
/// the file is called.
pub enum ShaderFile {
    Text(Source),
    Bytecode { name: String, bytecode: Bytecode },
}

impl ShaderFile {
    /// Read `path` (`-` for standard input); bytecode is decoded here, and a decoding error
    /// names the file and the byte offset.
    pub fn read(path: &str) -> Result<ShaderFile, Failure> {
        let (name, bytes) = read_bytes(path)?;
        if !bytes.starts_with(bytecode::MAGIC) {
            return Source::from_bytes(name, bytes).map(ShaderFile::Text);
        }
        match bytecode::decode(&bytes) {
            Ok(bytecode) => Ok(ShaderFile::Bytecode { name, bytecode }),
            Err(e) => Err(Failure::Error(format!("error: {name}: {e}"))),
        }
    }
}

/// Print the warnings of every material shader of `scene` on standard error, in the form
/// [`Source::program`] prints a shader file's, under the name the scene resolved it by (the
/// file path, `materials.NAME.source` or `materials.NAME (generated)`). A shader shared by
/// several materials is shown once. Like a shader file's warnings they change nothing else,
/// and `--quiet` (which hides progress) leaves them.
pub fn print_material_warnings(scene: &Scene) {
    let mut shown = BTreeSet::new();
    for m in &scene.materials {
        if m.info.warnings.is_empty() || !shown.insert((&m.shader_name, &m.shader_text)) {
            continue;
        }
        eprint!(
            "{}",
            front::render_warnings(&front::warnings(&m.info), &m.shader_name, &m.shader_text)
        );
    }
}

/// Load the scene at `path` after checking that none of `outputs` is the scene file,
/// one of the files it names (textures, shaders, meshes) or one of `inputs`: the scene's
/// text is read and parsed first, the files it names listed, and only then is it
/// resolved (which may fit BRDFs and bake shadow maps for seconds).
pub fn load_scene_apart_from(
    path: &str,
    outputs: &[&super::output::Planned],
    inputs: &[&str],
) -> Result<Scene, Failure> {
    let file = Path::new(path);
    let doc = texshade_pipeline::scene::SceneDocument::load(file).map_err(|e| Failure::from(&e))?;
    let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
    let named: Vec<String> = doc
        .file
        .files(&dir)
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let mut all: Vec<&str> = vec![path];
    all.extend(inputs);
    all.extend(named.iter().map(String::as_str));
    super::output::Planned::distinct(outputs, &all)?;
    Scene::from_document(&doc, &dir).map_err(|e| Failure::from(&e))
}
