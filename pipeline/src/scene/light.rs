//! `[[lights]]`: each light and its optional shadow map.

use glam::{Vec3, Vec4};

use super::file::LightDef;
use super::{err, finite, SceneError};
use crate::shadow::{ShadowSpec, MAX_MAP};
use crate::vertex::{Light, LightKind};

pub(super) fn resolve_light(at: &str, l: &LightDef) -> Result<Light, SceneError> {
    let kind = match l.kind.as_deref().unwrap_or("point") {
        "point" => match l.position {
            Some(p) => LightKind::Point(Vec3::from(finite(&format!("{at}.position"), p)?)),
            None => return err(at, "a point light needs `position`"),
        },
        "directional" => match l.direction {
            Some(d) => LightKind::Directional(Vec3::from(finite(&format!("{at}.direction"), d)?)),
            None => return err(at, "a directional light needs `direction`"),
        },
        "constant" => LightKind::Constant,
        k => {
            return err(
                format!("{at}.kind"),
                format!("`{k}` is not a light kind (point, directional, constant)"),
            )
        }
    };
    let attenuation = finite(
        &format!("{at}.attenuation"),
        l.attenuation.unwrap_or([1.0, 0.0, 0.0]),
    )?;
    if attenuation.iter().any(|&k| k < 0.0) || attenuation.iter().all(|&k| k == 0.0) {
        return err(
            format!("{at}.attenuation"),
            "k0, k1, k2 must be >= 0 and not all 0",
        );
    }
    Ok(Light {
        kind,
        intensity: Vec4::from(finite(&format!("{at}.color"), l.color)?),
        attenuation,
    })
}

pub(super) fn resolve_shadow(
    at: &str,
    def: &LightDef,
    light: &Light,
) -> Result<Option<ShadowSpec>, SceneError> {
    let Some(d) = &def.shadow else {
        return Ok(None);
    };
    if light.kind == LightKind::Constant {
        return err(
            at,
            "a constant light has no position or direction to cast from",
        );
    }
    let dflt = ShadowSpec::default();
    let size = d.size.unwrap_or(dflt.size);
    if !(1..=MAX_MAP).contains(&size) {
        return err(
            format!("{at}.size"),
            format!("{size} is not in 1..={MAX_MAP}"),
        );
    }
    let mut spec = ShadowSpec { size, ..dflt };
    for (field, v, slot) in [
        ("bias", d.bias, &mut spec.bias),
        ("slope_bias", d.slope_bias, &mut spec.slope_bias),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v.abs() <= 1e3) {
                return err(
                    format!("{at}.{field}"),
                    format!("{v} must be finite, |x| <= 1000"),
                );
            }
            *slot = v;
        }
    }
    Ok(Some(spec))
}
