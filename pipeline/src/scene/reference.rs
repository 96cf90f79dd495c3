//! `reference = { .. }`: the exact model a shader material approximates, for
//! [`crate::reference`] to measure it against.

use std::sync::Arc;

use super::file::{BumpsDef, ReferenceDef};
use super::{choice, err, SceneError};
use crate::envmap::{Sky, SKY_NAMES};
use crate::exact::MaterialReference;

/// A shader material's declared exact model ([`crate::envmap::reference`]).
pub(super) fn resolve_reference(
    at: &str,
    r: &ReferenceDef,
    lights: usize,
) -> Result<MaterialReference, SceneError> {
    use crate::envmap::reference::{GlossyBlend, GlossyReference, Weight};
    if r.glossy.is_empty()
        || r.glossy.len() > 3
        || r.glossy
            .iter()
            .any(|e| !(e.is_finite() && (0.0..=1e6).contains(e)))
    {
        return err(
            format!("{at}.glossy"),
            "needs 1 to 3 Phong exponents from 0 to 1e6, sharpest first",
        );
    }
    let default = match r.glossy.len() {
        1 => "none",
        2 => "sum",
        _ => "half-sum",
    };
    let weight = choice(
        &format!("{at}.weight"),
        Some(r.weight.as_deref().unwrap_or(default)),
        Weight::None,
        &[
            ("none", Weight::None),
            ("sum", Weight::Sum),
            ("half-sum", Weight::HalfSum),
        ],
    )?;
    let sky_name = r.sky.as_deref().unwrap_or("day");
    let Some(sky) = Sky::named(sky_name) else {
        return err(
            format!("{at}.sky"),
            format!("`{sky_name}` is not one of {}", SKY_NAMES.join(", ")),
        );
    };
    if r.tint.is_some() && r.bumps.is_none() {
        return err(
            format!("{at}.tint"),
            "only a `bumps` reference takes a tint",
        );
    }
    if let Some(b) = &r.bumps {
        return bump_reference(at, r, b, sky);
    }
    let light = r.light.unwrap_or(0);
    if weight != Weight::None && light as usize >= lights {
        return err(
            format!("{at}.light"),
            format!("light {light} does not exist (the scene has {lights})"),
        );
    }
    Ok(MaterialReference::Exact(Arc::new(GlossyReference {
        blend: GlossyBlend {
            exponents: r.glossy.clone(),
            weight,
        },
        sky,
        light,
    })))
}

/// `reference = { glossy = [e], bumps = {...}, tint = [...] }`: the bump-mapped mirror
/// ([`crate::envmap::bump`]); `e` is the env map's prefiltering exponent.
pub(super) fn bump_reference(
    at: &str,
    r: &ReferenceDef,
    b: &BumpsDef,
    sky: Sky,
) -> Result<MaterialReference, SceneError> {
    use crate::envmap::bump::{BumpReflection, Bumps};
    if r.glossy.len() != 1 || r.weight.is_some() || r.light.is_some() {
        return err(
            format!("{at}.glossy"),
            "a `bumps` reference takes one exponent (the map's) and no weight or light",
        );
    }
    if !(b.amplitude.is_finite() && (0.0..=1.0).contains(&b.amplitude)) {
        return err(
            format!("{at}.bumps.amplitude"),
            format!("{} is not in [0, 1]", b.amplitude),
        );
    }
    let tint = r.tint.unwrap_or([1.0; 3]);
    if !tint.iter().all(|c| c.is_finite()) {
        return err(format!("{at}.tint"), "needs finite components");
    }
    Ok(MaterialReference::Exact(Arc::new(BumpReflection {
        sky,
        exponent: Some(r.glossy[0]),
        bumps: Bumps {
            cells: b.cells,
            amplitude: b.amplitude,
        },
        tint,
    })))
}
