//! The front door: shader text in, a checked program, its schedule and a ready VM out.
//!
//! [`Shader::compile`] is the whole way an embedder needs: parse (either text form, see
//! [`crate::front`]), check against the machine's limits, compile ([`crate::compile()`]),
//! and load the bytecode into a [`Vm`]. Everything on the way stays reachable from the
//! [`Shader`] for those who want it (the program and its warnings, every stage's
//! schedule, the bytecode to save as a `.tsb` file).

use std::fmt;
use std::ops::Range;

use texshade_vm::bytecode::Bytecode;
use texshade_vm::exec::lowp::LowpVm;
use texshade_vm::exec::{BatchInputs, OutputTooShort, PerFragment, Vm};
use texshade_vm::{check, FragmentInputs, ParamId, Program, ProgramInfo, RunError, TexId, Value};

use crate::compile::{compile, CompileError, Compiled};
use crate::front::{self, Diagnostic};
use crate::lowp::{eligible, Ineligible, LowpBound};
use crate::machine::Machine;
use crate::sched::Schedule;

/// A compiled shader, ready to run: the checked [`Program`] (what the naive interpreter
/// runs), what the compiler made of it ([`Compiled`]: schedules and bytecode) and the
/// batched [`Vm`] loaded from that bytecode.
#[derive(Clone, Debug)]
pub struct Shader {
    program: Program,
    info: ProgramInfo,
    compiled: Compiled,
    vm: Vm,
}

/// Why [`Shader::compile`] refused a shader.
#[derive(Clone, Debug)]
pub enum ShaderError {
    /// The text does not parse or fails the static checks: every error found, each with
    /// its span in `source` ([`ShaderError::render`] shows them against it).
    Invalid {
        diagnostics: Vec<Diagnostic>,
        source: String,
    },
    /// A valid program the machine cannot run (no schedule, even split into passes).
    Compile(CompileError),
}

impl ShaderError {
    /// The errors shown against the source under the file name `name`, as the command
    /// line shows them (`error:`, `name:line:col`, the line and a caret).
    pub fn render(&self, name: &str) -> String {
        match self {
            ShaderError::Invalid {
                diagnostics,
                source,
            } => front::render(diagnostics, name, source),
            ShaderError::Compile(e) => format!("error: {name}: {e}\n"),
        }
    }
}

impl fmt::Display for ShaderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShaderError::Invalid {
                diagnostics,
                source,
            } => {
                let Some(first) = diagnostics.first() else {
                    return f.write_str("invalid shader");
                };
                let (line, col) = front::line_col(source, first.span.start as usize);
                write!(f, "{line}:{col}: {}", first.message)?;
                match diagnostics.len() {
                    1 => Ok(()),
                    n => write!(f, " (and {} more errors)", n - 1),
                }
            }
            ShaderError::Compile(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for ShaderError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ShaderError::Compile(e) => Some(e),
            ShaderError::Invalid { .. } => None,
        }
    }
}

/// The schedule of a whole program in the figures of SPEC section 4, summed over its
/// stages (which run one after the other) as `texshade compile --emit json` sums them;
/// `registers` is the peak of any stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Report {
    /// Cycles per fragment per processing element.
    pub ii: u32,
    pub ii_lower_bound: u32,
    /// Cycles of one fragment.
    pub length: u32,
    pub length_lower_bound: u32,
    /// Peak live scalars.
    pub registers: u32,
    pub passes: u32,
}

impl Shader {
    /// Parse `text` (the concise form or the paper's listing), check it against
    /// `machine`'s limits, compile it for `machine` and load it into a [`Vm`].
    pub fn compile(text: &str, machine: &Machine) -> Result<Shader, ShaderError> {
        let (program, info) =
            front::parse(text, &machine.limits()).map_err(|diagnostics| ShaderError::Invalid {
                diagnostics,
                source: text.to_string(),
            })?;
        Shader::build(program, info, machine)
    }

    /// As [`Shader::compile`] for a program built in Rust ([`crate::front::builder`]);
    /// the static checks run here. A diagnostic's span is in the builder's own numbering.
    pub fn from_program(program: Program, machine: &Machine) -> Result<Shader, ShaderError> {
        let info = check(&program, &machine.limits()).map_err(|errors| ShaderError::Invalid {
            diagnostics: errors.iter().map(Diagnostic::from).collect(),
            source: String::new(),
        })?;
        Shader::build(program, info, machine)
    }

    fn build(
        program: Program,
        info: ProgramInfo,
        machine: &Machine,
    ) -> Result<Shader, ShaderError> {
        let compiled = compile(&program, machine).map_err(ShaderError::Compile)?;
        let vm = Vm::new(&compiled.bytecode);
        Ok(Shader {
            program,
            info,
            compiled,
            vm,
        })
    }

    /// The checked stack program (texture and param names in [`Program::textures`] and
    /// [`Program::params`], whose positions are the indices the inputs receive).
    pub fn program(&self) -> &Program {
        &self.program
    }

    /// What the checks found: per-stage inputs and depths, and the warnings (valid,
    /// probably unintended; [`front::warnings`] turns them into diagnostics).
    pub fn info(&self) -> &ProgramInfo {
        &self.info
    }

    /// Everything the compiler produced.
    pub fn compiled(&self) -> &Compiled {
        &self.compiled
    }

    /// One schedule per compiled stage ([`Schedule::text`] is the timeline
    /// `texshade compile` prints).
    pub fn schedules(&self) -> &[Schedule] {
        &self.compiled.schedules
    }

    /// The whole program's schedule figures.
    pub fn report(&self) -> Report {
        let s = &self.compiled.schedules;
        let sum = |f: fn(&Schedule) -> u32| s.iter().map(f).sum();
        Report {
            ii: sum(|s| s.ii),
            ii_lower_bound: sum(|s| s.ii_lower_bound),
            length: sum(|s| s.length),
            length_lower_bound: sum(|s| s.length_lower_bound),
            registers: s.iter().map(|s| s.registers).max().unwrap_or(0),
            passes: sum(|s| s.passes),
        }
    }

    /// The bytecode ([`texshade_vm::bytecode::encode()`] writes it as a `.tsb` file, which
    /// [`Vm::from_bytes`] and `texshade eval` load).
    pub fn bytecode(&self) -> &Bytecode {
        &self.compiled.bytecode
    }

    /// The batched VM, loaded.
    pub fn vm(&self) -> &Vm {
        &self.vm
    }

    /// The index texture `name` is sampled under, if the shader samples it.
    pub fn texture(&self, name: &str) -> Option<TexId> {
        self.program.find_texture(name)
    }

    /// The index param `name` is read under, if the shader reads it.
    pub fn param(&self, name: &str) -> Option<ParamId> {
        self.program.find_param(name)
    }

    /// Shade fragments `frags` into `out` on the VM ([`Vm::run`]).
    pub fn run(
        &self,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) -> Result<(), OutputTooShort> {
        self.vm.run(inputs, frags, out)
    }

    /// The colours of fragments `0..n`, fragment `i`'s inputs being `fragment(i)`
    /// ([`PerFragment`]), on the VM.
    pub fn shade<F, I>(&self, n: usize, fragment: F) -> Vec<[f32; 4]>
    where
        F: Fn(usize) -> I + Sync,
        I: FragmentInputs,
    {
        let mut out = vec![[0.0; 4]; n];
        // `out` has exactly `n` entries: never short.
        let _ = self.vm.run(&PerFragment(fragment), 0..n, &mut out);
        out
    }

    /// One fragment on the naive stack interpreter, the oracle the VM agrees with bit
    /// for bit.
    pub fn interpret(&self, inputs: &dyn FragmentInputs) -> Result<Value, RunError> {
        texshade_vm::run(&self.program, inputs)
    }

    /// The Q2.13 fixed-point VM and the bound it keeps to the highp colour, or why the
    /// compiler cannot bound this program in lowp.
    pub fn lowp(&self) -> Result<(LowpVm, LowpBound), Ineligible> {
        let bound = eligible(&self.compiled.scalar)?;
        Ok((LowpVm::new(&self.compiled.bytecode), bound))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use texshade_vm::ConstantInputs;

    const LIT: &str = "shader lit\n  texture albedo 0\n  lighting 0\n  modulate\nend\n";

    #[test]
    fn an_invalid_shader_says_where_and_renders_against_its_source() {
        let e = Shader::compile(
            "shader s\n  texture a 0\n  modulat\nend\n",
            &Machine::default(),
        )
        .expect_err("an unknown instruction");
        assert!(matches!(e, ShaderError::Invalid { .. }));
        let shown = e.to_string();
        assert!(
            shown.starts_with("3:3: ") && shown.contains("modulat"),
            "{shown}"
        );
        assert!(
            e.render("s.tsh").contains("s.tsh:3:3"),
            "{}",
            e.render("s.tsh")
        );
    }

    #[test]
    fn the_front_door_gives_names_report_and_agreeing_engines() {
        let shader = Shader::compile(LIT, &Machine::default()).unwrap();
        assert_eq!(shader.texture("albedo"), Some(TexId(0)));
        assert_eq!(shader.texture("other"), None);
        let r = shader.report();
        assert_eq!(r.passes, 1);
        assert!(
            r.ii >= r.ii_lower_bound && r.length >= r.length_lower_bound,
            "{r:?}"
        );
        let inputs = ConstantInputs {
            textures: vec![[0.5, 0.25, 1.0, 1.0]],
            lights: vec![[0.5, 1.0, 0.5, 1.0]],
            ..ConstantInputs::default()
        };
        let mut out = [[0.0; 4]; 1];
        shader.run(&inputs, 0..1, &mut out).unwrap();
        assert_eq!(out[0], shader.interpret(&inputs).unwrap().0);
        assert_eq!(out[0], [0.25, 0.25, 0.5, 1.0]);
        let (lowp, bound) = shader.lowp().expect("a product of inputs has a lowp bound");
        let mut lo = [[0.0; 4]; 1];
        lowp.run(&inputs, 0..1, &mut lo).unwrap();
        assert!((0..4).all(|c| (lo[0][c] - out[0][c]).abs() <= bound.max_abs_error));
    }

    #[test]
    fn a_built_program_is_checked_at_the_door() {
        let (program, _) = front::parse(LIT, &Machine::default().limits()).unwrap();
        assert!(Shader::from_program(program, &Machine::default()).is_ok());
        // No stage: the checks refuse it.
        assert!(matches!(
            Shader::from_program(Program::default(), &Machine::default()),
            Err(ShaderError::Invalid { .. })
        ));
    }
}
