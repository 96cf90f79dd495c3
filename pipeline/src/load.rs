//! A scene file the whole way to a [`Scene`] ready to render: read and resolved
//! ([`crate::scene`]), then its shadow maps baked ([`crate::shadow::bake`]).
//!
//! Baking is a step of its own, after resolution, because it needs what resolution
//! produced (the lights, the casters' meshes, which materials are drawn) and because
//! shadow maps are an effect the scene names, not part of the scene format: the scene
//! layer knows the [`crate::shadow::ShadowSpec`] a light asks for, the shadow module knows
//! nothing of scenes.

use std::path::Path;

use crate::scene::{Scene, SceneDocument, SceneError, DEFAULT_SCENE};
use crate::shadow::{self, Caster, Receiver};

impl Scene {
    /// Read a scene file; shader and texture paths are relative to its directory.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        Scene::resolve_file(path).map(baked)
    }

    /// The embedded default scene.
    pub fn default_scene() -> Result<Scene, SceneError> {
        Scene::parse(DEFAULT_SCENE, Path::new("."), "<default scene>")
    }

    /// Parse scene text; `dir` resolves relative paths, `name` is used in messages.
    pub fn parse(text: &str, dir: &Path, name: &str) -> Result<Scene, SceneError> {
        Scene::resolve_text(text, dir, name).map(baked)
    }

    /// Resolve a parsed scene (its fields perhaps changed since, as a sweep does); `dir`
    /// resolves relative paths. An error points at its field in the document's text.
    pub fn from_document(doc: &SceneDocument, dir: &Path) -> Result<Scene, SceneError> {
        Scene::resolve_document(doc, dir).map(baked)
    }
}

fn baked(mut scene: Scene) -> Scene {
    bake_shadows(&mut scene);
    scene
}

/// Fit the resolved scene's shadowing lights to its casters (the objects with
/// `casts_shadow`), run the depth pass of each light whose map a drawn material binds, and
/// bind the maps and the map coordinates into the materials ([`Scene::shadows`] and
/// [`Scene::shadow_pass`] record the views and the time).
pub fn bake_shadows(scene: &mut Scene) {
    let Scene {
        lights,
        materials,
        objects,
        shadow_specs,
        ..
    } = scene;
    let casters: Vec<Caster> = objects
        .iter()
        .filter(|o| o.casts_shadow)
        .map(|o| Caster {
            mesh: &o.mesh,
            model: o.model,
        })
        .collect();
    let mut receivers: Vec<Receiver> = materials
        .iter_mut()
        .enumerate()
        .map(|(mi, m)| Receiver {
            drawn: objects.iter().any(|o| o.material == mi),
            shadow_maps: &m.shadow_maps,
            textures: &mut m.binding.textures,
            coords: &mut m.coords,
        })
        .collect();
    let (views, time) = shadow::bake(lights, shadow_specs, &mut receivers, &casters);
    scene.shadows = views;
    scene.shadow_pass = time;
}
