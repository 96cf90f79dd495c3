//! Shading engines: whatever turns a [`FragmentBatch`] into fragment colours.
//!
//! The pipeline binds a shader once per material ([`Binding`]: the checked program, its
//! textures by [`TexId`], its params by [`ParamId`]) and then calls
//! [`ShadeEngine::shade`] with batches of up to one tile's fragments. The naive engine
//! runs [`texshade_vm::run`] per row; a batched engine implements the same trait over the
//! columns.

use std::fmt;
use std::sync::Arc;

use texshade_compiler::lowp::Ineligible;
use texshade_compiler::multipass::Refusal;
use texshade_compiler::CompileError;
use texshade_vm::{FragmentInputs, ParamId, Program, RunError, TexId};

use crate::batch::FragmentBatch;
use crate::texture::{Precision, Texture, Unorm8Texture};

/// Why an engine cannot be made for a binding, or a batch cannot be shaded.
#[derive(Clone, Debug)]
pub enum ShadeError {
    /// The stack interpreter stopped ([`texshade_vm::run`]).
    Run(RunError),
    /// The bound program does not compile for the batched VM.
    Compile(CompileError),
    /// The program may not run in lowp.
    Lowp(Ineligible),
    /// The program has no multipass implementation on the target named `target`.
    Multipass { target: String, refusal: Refusal },
    /// An engine was given `room` output entries for `fragments` fragments.
    Output { room: usize, fragments: usize },
    /// The rasteriser gathered a batch of `fragments`, more than its `most`.
    Batch { fragments: usize, most: usize },
    /// [`crate::multipass::draw`] was given `plans` plans for `materials` materials.
    Plans { plans: usize, materials: usize },
    /// A multipass material was asked to shade per fragment.
    ByPasses,
}

impl fmt::Display for ShadeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShadeError::Run(e) => write!(f, "{e}"),
            ShadeError::Compile(e) => write!(f, "cannot compile the shader: {e}"),
            ShadeError::Lowp(e) => write!(f, "the shader cannot run in lowp: {e}"),
            ShadeError::Multipass { target, refusal } => {
                write!(f, "no multipass implementation on `{target}`: {refusal}")
            }
            ShadeError::Output { room, fragments } => {
                write!(f, "output has {room} entries for {fragments} fragments")
            }
            ShadeError::Batch { fragments, most } => {
                write!(f, "a batch of {fragments} fragments (at most {most})")
            }
            ShadeError::Plans { plans, materials } => {
                write!(f, "{plans} multipass plans for {materials} materials")
            }
            ShadeError::ByPasses => f.write_str("a multipass material is shaded by its passes"),
        }
    }
}

/// A VM refused an output shorter than its fragments: the same refusal as
/// [`ShadeError::Output`].
impl From<texshade_vm::exec::OutputTooShort> for ShadeError {
    fn from(e: texshade_vm::exec::OutputTooShort) -> ShadeError {
        ShadeError::Output {
            room: e.room,
            fragments: e.fragments,
        }
    }
}

impl std::error::Error for ShadeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ShadeError::Run(e) => Some(e),
            ShadeError::Compile(e) => Some(e),
            _ => None,
        }
    }
}

/// Shades batches. `out` has `batch.len` entries; entry `i` receives the fragment colour
/// of row `i`, each component in [0, 1].
pub trait ShadeEngine: Sync + Send {
    fn shade(&self, batch: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError>;

    /// Whether `shade` reads the batch's window position columns (`x`, `y`, `depth`);
    /// when not, the rasteriser leaves them empty. Shaders read neither, so the shader
    /// engines say no; an engine that places its results by pixel says yes.
    fn reads_window(&self) -> bool {
        true
    }
}

/// A shader bound to its resources.
#[derive(Clone, Debug)]
pub struct Binding {
    pub program: Program,
    /// Indexed by [`TexId`]: every texture the program names.
    pub textures: Vec<Arc<Texture>>,
    /// Indexed by [`ParamId`].
    pub params: Vec<[f32; 4]>,
    /// How the textures are filtered ([`Binding::set_sampler`]); every engine but the
    /// multipass one (which has its own 8-bit model) reads it.
    pub sampler: Sampler,
}

/// A binding's sampler precision and, under [`Precision::Unorm8`], the fixed-point view
/// of each texture that has one ([`Unorm8Texture::new`]), made once when the precision is
/// set. A view is used only while its texture is still the one bound (a texture replaced
/// since, such as a baked shadow map, samples exactly until the precision is set again).
#[derive(Clone, Debug, Default)]
pub struct Sampler {
    precision: Precision,
    views: Vec<Option<(Arc<Texture>, Arc<Unorm8Texture>)>>,
}

impl Binding {
    /// Sample this binding's textures at precision `p`.
    pub fn set_sampler(&mut self, p: Precision) {
        let views = match p {
            Precision::Exact => Vec::new(),
            Precision::Unorm8 => self
                .textures
                .iter()
                .map(|t| Unorm8Texture::new(t).map(|u| (t.clone(), Arc::new(u))))
                .collect(),
        };
        self.sampler = Sampler {
            precision: p,
            views,
        };
    }

    /// The sampler precision set.
    pub fn sampler(&self) -> Precision {
        self.sampler.precision
    }

    /// Texture `tex`'s fixed-point view, when the precision is `unorm8` and it has one.
    #[inline]
    pub fn unorm8(&self, tex: usize) -> Option<&Unorm8Texture> {
        let (src, view) = self.sampler.views.get(tex)?.as_ref()?;
        let now = self.textures.get(tex)?;
        Arc::ptr_eq(src, now).then_some(view.as_ref())
    }
}

/// The oracle: one [`texshade_vm::run`] per fragment.
#[derive(Clone, Debug)]
pub struct NaiveEngine {
    pub binding: Binding,
}

/// Row `i` of a batch as the vm's fragment inputs (textures through `binding`).
pub(crate) struct Row<'a> {
    pub(crate) batch: &'a FragmentBatch,
    pub(crate) binding: &'a Binding,
    pub(crate) i: usize,
}

impl FragmentInputs for Row<'_> {
    fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
        let t = tex.0 as usize;
        let lod = || self.batch.texture_lod(t, self.i);
        if let Some(u) = self.binding.unorm8(t) {
            return u.sample(coord, lod());
        }
        match self.binding.textures.get(t) {
            Some(x) => x.sample(coord, lod()),
            None => [0.0; 4],
        }
    }
    fn sample_depth(&self, tex: TexId, coord: [f32; 4]) -> f32 {
        match self.binding.textures.get(tex.0 as usize) {
            Some(t) => t.sample_depth(coord),
            None => 0.0,
        }
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        self.batch.coord(set, self.i)
    }
    fn light(&self, light: u32) -> [f32; 4] {
        self.batch.light(light, self.i)
    }
    fn color(&self) -> [f32; 4] {
        self.batch.vertex_color(self.i)
    }
    fn param(&self, param: ParamId) -> [f32; 4] {
        self.binding
            .params
            .get(param.0 as usize)
            .copied()
            .unwrap_or([0.0; 4])
    }
}

impl ShadeEngine for NaiveEngine {
    fn shade(&self, batch: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
        for (i, o) in out.iter_mut().enumerate().take(batch.len) {
            let row = Row {
                batch,
                binding: &self.binding,
                i,
            };
            let v = texshade_vm::run(&self.binding.program, &row).map_err(ShadeError::Run)?;
            *o = v.0;
        }
        Ok(())
    }

    fn reads_window(&self) -> bool {
        false
    }
}
