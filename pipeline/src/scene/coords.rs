//! `[[materials.NAME.coords]]`: a material's texture coordinate sets (the mesh's uv,
//! a texgen of dot products, or a light's shadow-map coordinates) and their matrix.

use glam::Mat4;

use super::file::CoordDef;
use super::{err, finite, SceneError};
use crate::shadow::ShadowSpec;
use crate::vertex::{Component, CoordSet, CoordSource, Vector};

pub(super) fn parse_component(at: &str, s: &str) -> Result<Component, SceneError> {
    if let Ok(k) = s.trim().parse::<f32>() {
        if k.is_finite() {
            return Ok(Component::Constant(k));
        }
    }
    let parsed = s.split_once('.').and_then(|(a, b)| {
        Some(Component::Dot(
            Vector::parse(a.trim())?,
            Vector::parse(b.trim())?,
        ))
    });
    parsed.map_or_else(
        || err(at, format!("`{s}` is neither a number nor a dot product `A.B` of xv yv zv xo yo zo xw yw zw wo wiL t n r b hL")),
        Ok,
    )
}

pub(super) fn resolve_coords(
    at: &str,
    c: &CoordDef,
    shadows: &[Option<ShadowSpec>],
) -> Result<CoordSet, SceneError> {
    let lights = shadows.len();
    if c.offset.is_some() && c.shadow.is_none() {
        return err(
            format!("{at}.offset"),
            "only `shadow = L` coordinates take an offset",
        );
    }
    let source = match (c.uv, &c.texgen, c.shadow) {
        (Some(true), None, None) => CoordSource::Uv,
        (None, None, Some(l)) => {
            if shadows.get(l as usize).is_none_or(Option::is_none) {
                return err(
                    format!("{at}.shadow"),
                    format!("light {l} does not exist or has no `shadow = {{ .. }}`"),
                );
            }
            let offset = finite(&format!("{at}.offset"), c.offset.unwrap_or([0.0; 2]))?;
            CoordSource::Shadow {
                light: l,
                offset,
                to_map: Mat4::IDENTITY,
            }
        }
        (None, Some(tg), None) => {
            if tg.is_empty() || tg.len() > 4 {
                return err(
                    format!("{at}.texgen"),
                    format!("needs 1 to 4 components, got {}", tg.len()),
                );
            }
            let mut comps = [
                Component::Constant(0.0),
                Component::Constant(0.0),
                Component::Constant(0.0),
                Component::Constant(1.0),
            ];
            for (i, s) in tg.iter().enumerate() {
                let comp = parse_component(&format!("{at}.texgen[{i}]"), s)?;
                if let Component::Dot(a, b) = comp {
                    for l in [a.light(), b.light()].into_iter().flatten() {
                        if l as usize >= lights {
                            return err(
                                format!("{at}.texgen[{i}]"),
                                format!("light {l} does not exist (the scene has {lights})"),
                            );
                        }
                    }
                }
                comps[i] = comp;
            }
            CoordSource::TexGen(comps)
        }
        _ => {
            return err(
                at,
                "give exactly one of `uv = true`, `texgen` and `shadow = L`",
            )
        }
    };
    let matrix = match c.matrix {
        Some(rows) => {
            for (i, r) in rows.iter().enumerate() {
                finite(&format!("{at}.matrix[{i}]"), *r)?;
            }
            Mat4::from_cols_array_2d(&rows).transpose()
        }
        None => Mat4::IDENTITY,
    };
    Ok(CoordSet { source, matrix })
}
