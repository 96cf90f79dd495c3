//! texshade: texture shaders after McCool and Heidrich (1999), on a CPU.
//!
//! This crate is the command-line tool and a thin facade over the libraries:
//!
//! * [`vm`] (texshade-vm): values, the stack program, the naive interpreter.
//! * [`compiler`] (texshade-compiler): front ends, DAG, optimisation, VLIW scheduling.
//! * [`pipeline`] (texshade-pipeline): the CPU rendering pipeline.
//!
//! # Embedding
//!
//! [`Shader::compile`] takes shader text (the concise form or the paper's listing) and a
//! [`Machine`], and gives the checked program, its schedule ([`Shader::report`]) and a
//! loaded VM. A fragment's inputs are one [`FragmentInputs`] implementation: only
//! `sample` (texture `tex` is its position in [`vm::Program::textures`]: declared depth
//! textures first, then the others in order of first use; [`Shader::texture`] finds it by
//! name) and `coord_set` are required.
//! [`Shader::shade`] runs fragments on the batched VM, [`Shader::interpret`] one on the
//! naive interpreter, bit for bit the same. Figure 2 of the paper:
//!
//! ```
//! use texshade::{FragmentInputs, Machine, Shader, TexId};
//!
//! let fig2 = "shader fig2
//!   texture a 0
//!   texture b 1
//!   modulate
//!   texture c 0
//!   constant1 -0.5
//!   shift 1
//!   add
//!   shift 0
//!   texture d 1
//!   constant1 -0.5
//!   shift 1
//!   add
//!   shift 0
//!   modulate
//!   add
//!   lighting 0
//!   shift 3
//!   modulate
//! end
//! ";
//! let shader = Shader::compile(fig2, &Machine::default())?;
//! assert_eq!(shader.program().textures, ["a", "b", "c", "d"]);
//!
//! /// Fragment `i` of an 8 x 8 image: coordinate sets 0 and 1 vary over it, each
//! /// texture is a different mix of them, light 0 is dim.
//! struct Pixel(usize);
//!
//! impl FragmentInputs for Pixel {
//!     fn sample(&self, tex: TexId, c: [f32; 4]) -> [f32; 4] {
//!         let t = tex.0 as f32 / 4.0;
//!         [c[0] * t, c[1], 1.0 - t, 1.0]
//!     }
//!     fn coord_set(&self, set: u32) -> [f32; 4] {
//!         let (x, y) = ((self.0 % 8) as f32 / 8.0, (self.0 / 8) as f32 / 8.0);
//!         if set == 0 { [x, y, 0.0, 1.0] } else { [y, x, 0.0, 1.0] }
//!     }
//!     fn light(&self, _light: u32) -> [f32; 4] {
//!         [0.1, 0.1, 0.1, 1.0]
//!     }
//! }
//!
//! let image = shader.shade(64, Pixel);
//! for (i, colour) in image.iter().enumerate() {
//!     assert_eq!(*colour, shader.interpret(&Pixel(i))?.0);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! `examples/embed.rs` is the same from a shader file to an image
//! (`cargo run --example embed`).

pub use texshade_compiler as compiler;
pub use texshade_pipeline as pipeline;
pub use texshade_vm as vm;

pub use texshade_compiler::machine::Machine;
pub use texshade_compiler::{Report, Shader, ShaderError};
pub use texshade_vm::exec::{OutputTooShort, PerFragment};
pub use texshade_vm::{FragmentInputs, ParamId, TexId};

/// The command line, one module per subcommand (feature `cli`, on by default).
#[cfg(feature = "cli")]
pub mod cli;
