//! A shader's text compiled and bound: its textures (scene textures or lights' shadow
//! maps) and params matched by name, and what the program needs from the rasteriser.

use std::collections::BTreeMap;
use std::sync::Arc;

use texshade_vm::check::Input;
use texshade_vm::{Limits, TextureKind};

use super::{err, finite, Material, SceneError, SceneErrorKind, ShaderErrors};
use crate::engine::Binding;
use crate::exact::MaterialReference;
use crate::needs::Needs;
use crate::shadow::ShadowSpec;
use crate::texture::{Filter, Format, Shape, Texture};

/// Parse and check shader `text` and bind its textures (`bindings`: shader name -> key of
/// `textures`) and params; the coordinate sets are left empty for the caller. A shader
/// that does not compile is an error of `shader_field` (where the scene names it).
#[allow(clippy::too_many_arguments)]
pub(super) fn bind_material(
    at: &str,
    shader_field: &str,
    name: &str,
    text: &str,
    shown: &str,
    bindings: &BTreeMap<String, String>,
    param_values: &BTreeMap<String, [f32; 4]>,
    textures: &BTreeMap<String, Arc<Texture>>,
    shadows: &[Option<ShadowSpec>],
) -> Result<Material, SceneError> {
    let lights = shadows.len();
    let (program, info) =
        texshade_compiler::front::parse(text, &Limits::default()).map_err(|diagnostics| {
            SceneError::new(
                shader_field,
                SceneErrorKind::Shader(Box::new(ShaderErrors {
                    name: shown.to_string(),
                    text: text.to_string(),
                    diagnostics,
                })),
            )
        })?;
    let mut bound = Vec::with_capacity(program.textures.len());
    let mut shadow_maps = Vec::new();
    // A light's shadow map until the depth pass has run: nothing casts.
    let far = Arc::new(crate::shadow::far_texture());
    for (i, tname) in program.textures.iter().enumerate() {
        let Some(scene_name) = bindings.get(tname) else {
            return err(
                format!("{at}.textures"),
                format!("the shader samples `{tname}` but no texture is bound to it"),
            );
        };
        let light_map = scene_name
            .strip_prefix("light:")
            .map(|l| l.trim().parse::<u32>());
        let tex = match light_map {
            Some(Ok(l)) if shadows.get(l as usize).is_some_and(Option::is_some) => {
                shadow_maps.push((i, l));
                Some(&far)
            }
            Some(_) => {
                return err(
                    format!("{at}.textures.{tname}"),
                    format!("`{scene_name}`: no light of that number has `shadow = {{ .. }}`"),
                )
            }
            None => textures.get(scene_name),
        };
        let Some(tex) = tex else {
            return err(
                format!("{at}.textures.{tname}"),
                format!("no texture named `{scene_name}`"),
            );
        };
        let depth = program.texture_kinds.get(i) == Some(&TextureKind::Depth);
        if depth != (tex.format == Format::Depth) {
            return err(
                format!("{at}.textures.{tname}"),
                if depth {
                    "the shader declares a depth texture: bind a texture of format depth"
                } else {
                    "a depth texture can only be bound to a `depth_texture` of the shader"
                },
            );
        }
        bound.push(Arc::clone(tex));
    }
    if let Some(extra) = bindings.keys().find(|k| program.find_texture(k).is_none()) {
        return err(
            format!("{at}.textures.{extra}"),
            "the shader samples no texture of that name",
        );
    }
    let mut params = vec![[0.0; 4]; program.params.len()];
    for (pname, v) in param_values {
        let Some(id) = program.find_param(pname) else {
            return err(
                format!("{at}.params.{pname}"),
                "the shader reads no param of that name",
            );
        };
        params[id.0 as usize] = finite(&format!("{at}.params.{pname}"), *v)?;
    }
    if let Some(missing) = program
        .params
        .iter()
        .find(|p| !param_values.contains_key(*p))
    {
        return err(
            format!("{at}.params"),
            format!("the shader reads `param {missing}` but no value is given"),
        );
    }
    let mut needs = Needs::of(&program, &info, |t| {
        bound
            .get(t.0 as usize)
            .is_some_and(|x| x.filter == Filter::Trilinear)
    });
    // An environment map reads (s, t, r) as a direction: the sets it samples keep `r`.
    for input in info.stages.iter().flat_map(|s| &s.inputs) {
        if let Input::Texture { tex, set } = *input {
            if bound
                .get(tex.0 as usize)
                .is_some_and(|x| x.shape != Shape::Flat)
            {
                needs.r_unread.retain(|&s| s != set);
            }
        }
    }
    // The components the compiled program reads; a program that does not lower keeps
    // every component (its engine reports why it cannot run).
    if let Ok((scalar, _)) = texshade_compiler::scalarise::lower(&program) {
        needs.read_components(&scalar, |t| {
            bound
                .get(t.0 as usize)
                .is_some_and(|x| x.shape != Shape::Flat)
        });
    }
    if let Some(&l) = needs.lights.iter().find(|&&l| l as usize >= lights) {
        return err(
            at,
            format!("the shader reads `lighting {l}` but the scene has {lights} light(s)"),
        );
    }
    let lod_textures = needs
        .lod
        .iter()
        .map(|&(t, set)| {
            let tex = &bound[t.0 as usize];
            (t.0 as usize, set, tex.width(), tex.height())
        })
        .collect();
    let layout = needs.layout();
    Ok(Material {
        name: name.to_string(),
        binding: Binding {
            program,
            textures: bound,
            params,
            sampler: Default::default(),
        },
        info,
        shader_name: shown.to_string(),
        shader_text: text.to_string(),
        needs,
        layout,
        coords: Vec::new(),
        lod_textures,
        reference: MaterialReference::default(),
        brdf_fits: Vec::new(),
        shadow_maps,
    })
}
