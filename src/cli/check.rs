//! `texshade check FILE`: validate a shader and summarise it.

use std::fmt::Write;

use texshade_vm::{Input, Limits, Program, ProgramInfo};

use super::source::Source;
use super::CmdResult;

pub fn run(file: &str, limits: &Limits) -> CmdResult {
    let source = Source::read(file)?;
    let (program, info) = source.program(limits)?;
    super::output::emit(None, summary(&source.name, &program, &info).as_bytes())
}

/// `NAME: ok` followed by the program's stage, input and instruction counts.
pub fn summary(name: &str, program: &Program, info: &ProgramInfo) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{name}: ok: {} stage{}, {} input{}, {} instruction{}",
        program.stages.len(),
        plural(program.stages.len()),
        info.input_count(),
        plural(info.input_count()),
        program.instruction_count(),
        plural(program.instruction_count()),
    );
    let output = program.output_stage();
    for (i, (stage, si)) in program.stages.iter().zip(&info.stages).enumerate() {
        let inputs: Vec<String> = si.inputs.iter().map(|inp| describe(program, inp)).collect();
        let marker = if output.map(|o| o.0 as usize) == Some(i) {
            " (output)"
        } else {
            ""
        };
        let _ = writeln!(
            out,
            "  stage {}{marker}: {} instruction{}, max stack depth {}, inputs: {}",
            stage.name,
            si.instructions,
            plural(si.instructions),
            si.max_depth,
            if inputs.is_empty() {
                "none".to_string()
            } else {
                inputs.join(", ")
            }
        );
    }
    out
}

fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

/// An input the way the infix language writes it: `a(0)`, `t1`, `E0`, `depth(2)`, `color`.
pub fn describe(program: &Program, input: &Input) -> String {
    match *input {
        Input::Texture { tex, set } => {
            let name = program.textures.get(tex.0 as usize).map_or("?", |s| s);
            format!("{name}({set})")
        }
        Input::TexCoord(k) => format!("t{k}"),
        Input::Depth(k) => format!("depth({k})"),
        Input::Lighting(l) => format!("E{l}"),
        Input::Color => "color".to_string(),
    }
}
