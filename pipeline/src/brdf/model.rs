//! Analytic BRDFs in the local tangent frame, in f64.
//!
//! A direction is given by its coordinates `(x, y, z) = (w·t, w·b, w·n)` in the surface's
//! tangent frame. (The paper's `b = t × n` makes that frame left-handed; every model here
//! is even in `y`, so the sign convention for `b` never changes a value.)
//!
//! # The domain rule
//!
//! [`Brdf::eval`] returns `f_R(w_O, w_I)` and is never NaN or infinite:
//!
//! * Both directions are normalised first; a direction with a non-finite component or a
//!   length below `1e-12` gives 0.
//! * A direction on or below the horizon (`z <= 0`) gives 0: light from behind the surface
//!   is not reflected and a viewer behind it sees nothing.
//! * `w_I = -w_O` (no half vector) is always caught by the horizon rule (one of the two has
//!   `z <= 0`); the half vector's normalisation is guarded on its own as well.
//! * The grazing singularities of the models (`1/sqrt(cos cos)` in Ward, `1/(cos cos)` in
//!   Cook-Torrance) are tamed by clamping each cosine below at [`MIN_COS`]; the value is
//!   then large but finite. [`crate::brdf::factor`] additionally caps what it tabulates.

use std::f64::consts::PI;
use std::fmt;

use glam::DVec3;

/// The smallest cosine a denominator sees: keeps grazing values finite.
pub const MIN_COS: f64 = 1e-3;

/// Ward's anisotropic Gaussian model (Ward 1992), with the usual
/// `1/(4 pi ax ay sqrt(cos_i cos_o))` normalisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ward {
    /// Roughness (slope standard deviation) along the tangent `t`.
    pub alpha_x: f64,
    /// Roughness along the bitangent `b`.
    pub alpha_y: f64,
    pub rho_s: f64,
    pub rho_d: f64,
}

/// Microfacet distribution of [`CookTorrance`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Distribution {
    Beckmann,
    Ggx,
}

/// An isotropic metal after Cook & Torrance (1982): `rho_d/pi + F D G / (4 cos_i cos_o)`
/// with Schlick's Fresnel `F0 + (1 - F0)(1 - w_I·h)^5`, the Beckmann or GGX distribution of
/// roughness `m`, and Torrance-Sparrow's V-groove geometry term
/// `min(1, 2 (n·h)(n·o)/(o·h), 2 (n·h)(n·i)/(o·h))`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CookTorrance {
    pub roughness: f64,
    pub f0: f64,
    pub rho_d: f64,
    pub distribution: Distribution,
}

/// Brushed metal as parallel microcylinders along the tangent `t`, in the spirit of
/// Poulin & Fournier (1990).
///
/// A cylinder along `t` mirrors light arriving at `w_I` into the cone of directions `w`
/// with `w·t = -(w_I·t)`. The specular lobe is a power of the cosine between `w_O` and the
/// nearest direction on that cone, `sqrt(1 - a²) sqrt(1 - b²) - a b` with `a = w_I·t`,
/// `b = w_O·t` (Banks 1994; Kajiya & Kay 1989). What is implemented of Poulin-Fournier is the
/// cylinder geometry and a shadowing/masking factor for closely packed cylinders: in the
/// plane across the cylinders only the fraction `|w·n| / sqrt(1 - (w·t)²)` of a cylinder is
/// seen (or lit) between its neighbours; we use the product of that factor for `w_I`
/// and `w_O`, divided by `max(cos_i, cos_o)` (Ashikhmin-Shirley's bound, which keeps the
/// lobe finite at grazing). Their exact height/spacing integration is not reproduced.
/// `rho_s` is the lobe's peak scale, not an energy-normalised albedo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Brushed {
    /// Exponent of the cone lobe (larger: a sharper highlight).
    pub exponent: f64,
    pub rho_s: f64,
    pub rho_d: f64,
}

/// One of the analytic models.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Brdf {
    Ward(Ward),
    CookTorrance(CookTorrance),
    Brushed(Brushed),
}

/// A model name or parameter the models do not accept.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamError(pub String);

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ParamError {}

/// A direction normalised, or `None` when it has no direction or lies on or below the
/// horizon (the domain rule).
fn upper(w: DVec3) -> Option<DVec3> {
    if !w.is_finite() {
        return None;
    }
    let len = w.length();
    if len.is_nan() || len < 1e-12 {
        return None;
    }
    let w = w / len;
    (w.z > 0.0).then_some(w)
}

fn half(wo: DVec3, wi: DVec3) -> Option<DVec3> {
    let h = wo + wi;
    let len = h.length();
    (len >= 1e-12).then(|| h / len)
}

impl Brdf {
    /// Ward with the paper-figure defaults (a visibly anisotropic highlight).
    pub fn default_ward() -> Brdf {
        Brdf::Ward(Ward {
            alpha_x: 0.15,
            alpha_y: 0.4,
            rho_s: 0.3,
            rho_d: 0.1,
        })
    }

    pub fn default_cook_torrance() -> Brdf {
        Brdf::CookTorrance(CookTorrance {
            roughness: 0.3,
            f0: 0.9,
            rho_d: 0.05,
            distribution: Distribution::Beckmann,
        })
    }

    pub fn default_brushed() -> Brdf {
        Brdf::Brushed(Brushed {
            exponent: 30.0,
            rho_s: 0.4,
            rho_d: 0.05,
        })
    }

    /// The model called `name` (`ward`, `cook-torrance`, `brushed`) with its defaults.
    pub fn by_name(name: &str) -> Result<Brdf, ParamError> {
        match name {
            "ward" => Ok(Brdf::default_ward()),
            "cook-torrance" | "cook_torrance" => Ok(Brdf::default_cook_torrance()),
            "brushed" => Ok(Brdf::default_brushed()),
            _ => Err(ParamError(format!(
                "unknown BRDF `{name}`: expected ward, cook-torrance or brushed"
            ))),
        }
    }

    /// A short file-name-friendly name.
    pub fn name(&self) -> &'static str {
        match self {
            Brdf::Ward(_) => "ward",
            Brdf::CookTorrance(_) => "cook-torrance",
            Brdf::Brushed(_) => "brushed",
        }
    }

    /// Set parameter `key` to `value` (text), checking its range.
    ///
    /// Ward: `alpha_x`, `alpha_y` in [0.01, 1]; Cook-Torrance: `roughness` in [0.01, 1],
    /// `f0` in [0, 1], `distribution` = `beckmann` | `ggx`; brushed: `exponent` in [1, 1000];
    /// all: `rho_s`/`f0`, `rho_d` in [0, 1] (`rho_s` in [0, 10] for Ward and brushed).
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), ParamError> {
        if let (Brdf::CookTorrance(c), "distribution") = (&mut *self, key) {
            c.distribution = match value {
                "beckmann" => Distribution::Beckmann,
                "ggx" => Distribution::Ggx,
                _ => {
                    return Err(ParamError(format!(
                        "distribution `{value}`: expected beckmann or ggx"
                    )))
                }
            };
            return Ok(());
        }
        let v: f64 = value
            .trim()
            .parse()
            .map_err(|_| ParamError(format!("{key}={value}: `{value}` is not a number")))?;
        let slot = match (&mut *self, key) {
            (Brdf::Ward(w), "alpha_x") => (&mut w.alpha_x, 0.01, 1.0),
            (Brdf::Ward(w), "alpha_y") => (&mut w.alpha_y, 0.01, 1.0),
            (Brdf::Ward(w), "rho_s") => (&mut w.rho_s, 0.0, 10.0),
            (Brdf::Ward(w), "rho_d") => (&mut w.rho_d, 0.0, 1.0),
            (Brdf::CookTorrance(c), "roughness") => (&mut c.roughness, 0.01, 1.0),
            (Brdf::CookTorrance(c), "f0") => (&mut c.f0, 0.0, 1.0),
            (Brdf::CookTorrance(c), "rho_d") => (&mut c.rho_d, 0.0, 1.0),
            (Brdf::Brushed(b), "exponent") => (&mut b.exponent, 1.0, 1000.0),
            (Brdf::Brushed(b), "rho_s") => (&mut b.rho_s, 0.0, 10.0),
            (Brdf::Brushed(b), "rho_d") => (&mut b.rho_d, 0.0, 1.0),
            (model, _) => {
                return Err(ParamError(format!(
                    "`{key}` is not a parameter of {}: expected one of {}",
                    model.name(),
                    model.param_names()
                )))
            }
        };
        let (field, lo, hi) = slot;
        if !(v >= lo && v <= hi) {
            return Err(ParamError(format!("{key}={value} is outside [{lo}, {hi}]")));
        }
        *field = v;
        Ok(())
    }

    /// Apply `key=value,key=value` (an empty string changes nothing).
    pub fn set_all(&mut self, params: &str) -> Result<(), ParamError> {
        for pair in params.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (k, v) = pair
                .split_once('=')
                .ok_or_else(|| ParamError(format!("`{pair}` is not KEY=VALUE")))?;
            self.set(k.trim(), v.trim())?;
        }
        Ok(())
    }

    fn param_names(&self) -> &'static str {
        match self {
            Brdf::Ward(_) => "alpha_x, alpha_y, rho_s, rho_d",
            Brdf::CookTorrance(_) => "roughness, f0, rho_d, distribution",
            Brdf::Brushed(_) => "exponent, rho_s, rho_d",
        }
    }

    /// The parameters as `key=value` pairs, for reports.
    pub fn describe(&self) -> String {
        match self {
            Brdf::Ward(w) => format!(
                "alpha_x={},alpha_y={},rho_s={},rho_d={}",
                w.alpha_x, w.alpha_y, w.rho_s, w.rho_d
            ),
            Brdf::CookTorrance(c) => format!(
                "roughness={},f0={},rho_d={},distribution={}",
                c.roughness,
                c.f0,
                c.rho_d,
                match c.distribution {
                    Distribution::Beckmann => "beckmann",
                    Distribution::Ggx => "ggx",
                }
            ),
            Brdf::Brushed(b) => format!(
                "exponent={},rho_s={},rho_d={}",
                b.exponent, b.rho_s, b.rho_d
            ),
        }
    }

    /// `f_R(w_O, w_I)` in the tangent frame; 0 outside the domain (see the module docs).
    pub fn eval(&self, wo: DVec3, wi: DVec3) -> f64 {
        let (Some(wo), Some(wi)) = (upper(wo), upper(wi)) else {
            return 0.0;
        };
        let Some(h) = half(wo, wi) else {
            return 0.0;
        };
        let f = match self {
            Brdf::Ward(m) => m.eval(wo, wi, h),
            Brdf::CookTorrance(m) => m.eval(wo, wi, h),
            Brdf::Brushed(m) => m.eval(wo, wi),
        };
        if f.is_finite() {
            f.max(0.0)
        } else {
            0.0
        }
    }
}

impl Ward {
    fn eval(&self, wo: DVec3, wi: DVec3, h: DVec3) -> f64 {
        let (ax, ay) = (self.alpha_x, self.alpha_y);
        let hz = h.z.max(MIN_COS);
        let exponent = -((h.x / ax).powi(2) + (h.y / ay).powi(2)) / (hz * hz);
        let norm = 4.0 * PI * ax * ay * (wi.z.max(MIN_COS) * wo.z.max(MIN_COS)).sqrt();
        self.rho_d / PI + self.rho_s * exponent.exp() / norm
    }
}

impl CookTorrance {
    fn eval(&self, wo: DVec3, wi: DVec3, h: DVec3) -> f64 {
        let m2 = self.roughness * self.roughness;
        let nh = h.z.max(MIN_COS);
        let nh2 = nh * nh;
        let d = match self.distribution {
            Distribution::Beckmann => {
                let tan2 = (1.0 - nh2) / nh2;
                (-tan2 / m2).exp() / (PI * m2 * nh2 * nh2)
            }
            Distribution::Ggx => {
                let k = nh2 * (m2 - 1.0) + 1.0;
                m2 / (PI * k * k)
            }
        };
        let ih = wi.dot(h).clamp(0.0, 1.0);
        let oh = wo.dot(h).max(MIN_COS);
        let fresnel = self.f0 + (1.0 - self.f0) * (1.0 - ih).powi(5);
        let (ci, co) = (wi.z.max(MIN_COS), wo.z.max(MIN_COS));
        let g = (2.0 * nh * co / oh).min(2.0 * nh * ci / oh).min(1.0);
        self.rho_d / PI + fresnel * d * g / (4.0 * ci * co)
    }
}

/// `|w·n| / sqrt(1 - (w·t)²)`: the cosine of `w` to the normal in the plane across the
/// cylinders, i.e. the unshadowed fraction of a cylinder seen from `w`.
fn cross_visibility(w: DVec3) -> f64 {
    let across = (1.0 - w.x * w.x).max(0.0).sqrt();
    if across < 1e-9 {
        0.0
    } else {
        (w.z / across).clamp(0.0, 1.0)
    }
}

impl Brushed {
    fn eval(&self, wo: DVec3, wi: DVec3) -> f64 {
        let (a, b) = (wi.x, wo.x);
        let cone = (1.0 - a * a).max(0.0).sqrt() * (1.0 - b * b).max(0.0).sqrt() - a * b;
        let lobe = cone.max(0.0).powf(self.exponent);
        let shadow = cross_visibility(wi) * cross_visibility(wo);
        let norm = (self.exponent + 1.0) / (2.0 * PI);
        self.rho_d / PI + self.rho_s * norm * lobe * shadow / wi.z.max(wo.z).max(MIN_COS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(theta: f64, phi: f64) -> DVec3 {
        DVec3::new(
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        )
    }

    #[test]
    fn reciprocity() {
        for brdf in [
            Brdf::default_ward(),
            Brdf::default_cook_torrance(),
            Brdf::default_brushed(),
        ] {
            let (a, b) = (dir(0.4, 0.3), dir(1.1, 2.5));
            let (x, y) = (brdf.eval(a, b), brdf.eval(b, a));
            assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0), "{}", brdf.name());
        }
    }

    #[test]
    fn ward_peaks_at_the_mirror_direction() {
        let brdf = Brdf::default_ward();
        let wi = dir(0.5, 0.0);
        let mirror = DVec3::new(-wi.x, -wi.y, wi.z);
        assert!(brdf.eval(mirror, wi) > brdf.eval(dir(0.5, 0.7), wi));
    }

    #[test]
    fn parameters_are_checked() {
        let mut b = Brdf::default_ward();
        assert!(b.set_all("alpha_x=0.2, rho_d=0.3").is_ok());
        assert!(b.set("alpha_x", "0").is_err());
        assert!(b.set("alpha_x", "NaN").is_err());
        assert!(b.set("exponent", "3").is_err());
        assert!(b.set_all("alpha_x").is_err());
        let mut c = Brdf::default_cook_torrance();
        assert!(c.set("distribution", "ggx").is_ok());
        assert!(c.set("distribution", "phong").is_err());
        assert!(Brdf::by_name("phong").is_err());
    }
}
