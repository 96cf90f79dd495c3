//! `[materials.NAME]`: a shader material (a file or inline source, its textures, params
//! and coordinate sets) or a generated `brdf` material, resolved into a [`Material`].

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use texshade_vm::ProgramInfo;

use super::bind::bind_material;
use super::coords::resolve_coords;
use super::file::MaterialDef;
use super::reference::resolve_reference;
use super::{err, SceneError, SceneErrorKind};
use crate::engine::Binding;
use crate::exact::MaterialReference;
use crate::needs::{Layout, Needs};
use crate::shadow::ShadowSpec;
use crate::texture::Texture;
use crate::vertex::CoordSet;

/// A material: a checked shader bound to textures and params, and its coordinate sets.
#[derive(Clone, Debug)]
pub struct Material {
    pub name: String,
    pub binding: Binding,
    /// The checked program's facts; `info.warnings` are rendered against `shader_text`.
    pub info: ProgramInfo,
    /// The shader's name in diagnostics: its file path as the scene resolves it,
    /// `materials.NAME.source` or `materials.NAME (generated)`.
    pub shader_name: String,
    /// The shader's text, kept so a caller can show its warnings against the source.
    pub shader_text: String,
    pub needs: Needs,
    pub layout: Layout,
    pub coords: Vec<CoordSet>,
    /// (tex id, coordinate set, width, height) of the mipmapped textures.
    pub lod_textures: Vec<(usize, u32, u32, u32)>,
    /// The exact model [`crate::reference`] evaluates for this material.
    pub reference: MaterialReference,
    /// The fits of a `brdf` material (empty otherwise).
    pub brdf_fits: Vec<crate::brdf::material::FitSummary>,
    /// (tex id, light) of the textures bound to a light's shadow map (`"light:L"`).
    pub shadow_maps: Vec<(usize, u32)>,
}

pub(super) fn resolve_material(
    at: &str,
    name: &str,
    m: &MaterialDef,
    dir: &Path,
    textures: &BTreeMap<String, Arc<Texture>>,
    shadows: &[Option<ShadowSpec>],
) -> Result<Material, SceneError> {
    let lights = shadows.len();
    if let Some(def) = &m.brdf {
        if m.shader.is_some()
            || m.source.is_some()
            || m.reference.is_some()
            || !m.textures.is_empty()
            || !m.params.is_empty()
            || !m.coords.is_empty()
        {
            return err(
                at,
                "a `brdf` material generates its shader, textures and coords: give none of \
                 `shader`, `source`, `textures`, `params`, `coords`, `reference`",
            );
        }
        let shadowed: Vec<bool> = shadows.iter().map(Option::is_some).collect();
        let built = crate::brdf::material::build(at, def, textures, lights, &shadowed)
            .map_err(|e| SceneError::new(e.field, SceneErrorKind::Brdf(Box::new(e.reason))))?;
        let mut bindings: BTreeMap<String, String> = built
            .textures
            .keys()
            .map(|k| (k.clone(), k.clone()))
            .collect();
        for l in &built.shadow_lights {
            bindings.insert(format!("shadow{l}"), format!("light:{l}"));
        }
        let mut material = bind_material(
            at,
            &format!("{at}.brdf"),
            name,
            &built.text,
            &format!("{at} (generated)"),
            &bindings,
            &BTreeMap::new(),
            &built.textures,
            shadows,
        )?;
        material.coords = built.coords;
        check_coords(at, &material)?;
        material.reference = built.reference;
        material.brdf_fits = built.fits;
        return Ok(material);
    }
    let (text, shown, field) = match (&m.shader, &m.source) {
        (Some(file), None) => {
            let path = dir.join(file);
            let field = format!("{at}.shader");
            let text = crate::file_limit::read_text(&path, crate::file_limit::MAX_SHADER_BYTES)
                .map_err(|error| {
                    SceneError::new(
                        &field,
                        SceneErrorKind::Read {
                            path: path.clone(),
                            error,
                        },
                    )
                })?;
            (text, path.display().to_string(), field)
        }
        (None, Some(src)) => (src.clone(), format!("{at}.source"), format!("{at}.source")),
        _ => {
            return err(
                at,
                "give exactly one of `shader` (a file) and `source` (inline text)",
            )
        }
    };
    let mut material = bind_material(
        at,
        &field,
        name,
        &text,
        &shown,
        &m.textures,
        &m.params,
        textures,
        shadows,
    )?;
    material.coords = m
        .coords
        .iter()
        .enumerate()
        .map(|(i, c)| resolve_coords(&format!("{at}.coords[{i}]"), c, shadows))
        .collect::<Result<Vec<_>, _>>()?;
    check_coords(at, &material)?;
    if let Some(r) = &m.reference {
        material.reference = resolve_reference(&format!("{at}.reference"), r, lights)?;
    }
    Ok(material)
}

/// The shader's coordinate sets all defined.
fn check_coords(at: &str, m: &Material) -> Result<(), SceneError> {
    if let Some(&set) = m
        .needs
        .coord_sets
        .iter()
        .find(|&&s| s as usize >= m.coords.len())
    {
        return err(
            format!("{at}.coords"),
            format!(
                "the shader reads coordinate set {set} but only {} are defined",
                m.coords.len()
            ),
        );
    }
    Ok(())
}
