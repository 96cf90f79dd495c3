//! texshade-pipeline: a software OpenGL, as far as texture shaders need one.
//!
//! A frame's data flows from a scene file through [`load`] (the scene resolved, its
//! shadow maps baked) to [`render`](mod@render): the vertex stage per object, the
//! rasteriser handing batches of fragments to a shading engine (or a multipass plan), the
//! framebuffer.
//!
//! # Layers
//!
//! The modules are layered: each imports only modules below it, and within a layer only
//! those listed before it, so the import graph has no cycle. `tests/layers.rs` reads the
//! sources' imports and checks them against this order. From the bottom up:
//!
//! **Textures.**
//!
//! * [`file_limit`]: reading the files a scene names with a byte limit per kind of file
//!   (the largest texture included, since it bounds a PNG file).
//! * [`texture`]: formats, filtering, wrapping, mipmaps, PNG loading, procedurals, and the
//!   shapes sampled by direction (cube and dual-paraboloid environment maps).
//!
//! **Geometry.**
//!
//! * [`mesh`]: procedural meshes with normals and tangents (section 4.1 of the paper).
//! * [`tangent_space`]: the normals and tangents a loaded mesh lacks.
//! * [`obj`]: OBJ files loaded as meshes.
//!
//! **Vertex stage.**
//!
//! * [`needs`]: what the bound shader reads, derived from the static checks.
//! * [`vertex`]: transforms, per-light primary colours and texture coordinate generation
//!   (sections 4.2 and 4.3), only for what the shader reads.
//!
//! **Shading boundary.**
//!
//! * [`batch`]: the structure-of-arrays fragment batch handed to an engine.
//! * [`engine`]: the [`engine::ShadeEngine`] trait and the naive engine over the vm.
//! * [`batched`]: the compiled program on the batched VM (highp, bit-exact with the naive
//!   engine) and on the lowp VM, reading the batch's columns directly.
//!
//! **Rasterisation.**
//!
//! * [`framebuffer`]: RGBA8 (and optional f32) targets, atomic PNG writes.
//! * [`raster`]: clipping, watertight fixed-point rasterisation with OpenGL's conventions,
//!   perspective-correct interpolation, depth test, tiles in parallel.
//! * [`multipass`]: materials shaded by fixed-function multitexture pass plans
//!   ([`texshade_vm::multipass`]), the geometry rasterised once per pass and composited
//!   through off-screen buffers.
//!
//! **Exact shading.**
//!
//! * [`exact`]: the interface of a material's exact model ([`exact::ExactShading`]),
//!   shared by the effects that provide models and the reference that evaluates them.
//!
//! **Effects**, producing textures, coordinate sets and materials.
//!
//! * [`brdf`]: separable BRDF approximations: fits, encoded factor textures, generated
//!   shaders, `brdf` materials and their exact model.
//! * [`envmap`]: the analytic sky, environment maps (cube, dual paraboloid) prefiltered
//!   with Phong lobes by the exact lobe integral, and the exact glossy models.
//! * [`shadow`]: shadow maps: light views fitted to the casters, the depth-only pass,
//!   the maps baked into the materials that sample them.
//!
//! **Scene.**
//!
//! * [`scene`]: the TOML scene format, checked and resolved into a [`scene::Scene`].
//! * [`load`]: a scene file read and resolved, then its shadow maps baked
//!   ([`Scene::load`]).
//! * [`render`](mod@render): a resolved scene drawn, each material by an engine or by a
//!   multipass plan ([`Shading`], chosen before drawing).
//!
//! **Reference**, at the top: nothing imports it.
//!
//! * [`reference`](mod@reference): the exact f64 reference renderer (ray cast, analytic
//!   models per material) and the error metrics against it.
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
    engines, render, render_into, render_observed, render_with, Drawn, EngineKind, RenderError,
    RenderOptions, Rendered, Shading,
};
pub use scene::{Scene, SceneError};
