//! texshade-pipeline: a software OpenGL, as far as texture shaders need one.
//!
//! The data flows through the modules in this order:
//!
//! * [`scene`]: the TOML scene format, checked and resolved into a [`scene::Scene`]; the
//!   files it names are read with a byte limit per kind ([`file_limit`]).
//! * [`mesh`]: procedural meshes with normals and tangents (section 4.1 of the paper);
//!   [`obj`] loads OBJ files, [`tangent_space`] generates the normals and tangents they lack.
//! * [`needs`]: what the bound shader reads, derived from the static checks.
//! * [`vertex`]: transforms, per-light primary colours and texture coordinate generation
//!   (sections 4.2 and 4.3), only for what the shader reads.
//! * [`raster`]: clipping, watertight fixed-point rasterisation with OpenGL's conventions,
//!   perspective-correct interpolation, depth test, tiles in parallel.
//! * [`batch`]: the structure-of-arrays fragment batch handed to an engine.
//! * [`engine`]: the [`engine::ShadeEngine`] trait and the naive engine over the vm.
//! * [`batched`]: the compiled program on the batched VM (highp, bit-exact with the naive
//!   engine) and on the lowp VM, reading the batch's columns directly.
//! * [`multipass`]: a material shaded by a fixed-function multitexture pass plan, the
//!   geometry rasterised once per pass and composited through off-screen buffers.
//! * [`texture`]: formats, filtering, wrapping, mipmaps, PNG loading, procedurals.
//! * [`envmap`]: the analytic sky, environment maps (cube, dual paraboloid) prefiltered
//!   with Phong lobes by the exact lobe integral, sampled by direction.
//! * [`framebuffer`]: RGBA8 (and optional f32) targets, atomic PNG writes.
//! * [`reference`](mod@reference): the exact f64 reference renderer (ray cast, analytic models per
//!   material) and the error metrics against it.
//! * [`shadow`]: shadow maps: light views fitted to the casters, the depth-only pass.
//!
//! # Invariants
//!
//! * No NaN reaches a pixel: degenerate triangles are dropped at setup, vertex vectors that
//!   cannot be normalised fall back to defined ones, samplers never index out of range.
//! * The output does not depend on the number of threads: tiles are independent and each
//!   shades its fragments in triangle submission order.

pub mod batch;
pub mod batched;
pub mod brdf;
pub mod engine;
pub mod envmap;
pub mod exact;
pub mod file_limit;
pub mod framebuffer;
pub mod load;
pub mod mesh;
pub mod multipass;
pub mod needs;
pub mod obj;
pub mod raster;
pub mod reference;
pub mod render;
pub mod scene;
pub mod shadow;
pub mod tangent_space;
pub mod texture;
pub mod vertex;

pub use render::{
    engines, render, render_observed, render_with, EngineKind, RenderError, RenderOptions,
    Rendered, Shading,
};
pub use scene::{Scene, SceneError};
