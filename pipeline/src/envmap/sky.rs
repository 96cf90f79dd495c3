//! The analytic environment and its exact integral against a Phong lobe, in f64.
//!
//! A [`Sky`] is a radiance function on the sphere of directions built from pieces whose
//! lobe integral is known exactly or reduces to one smooth 1D integral:
//!
//! * a constant `A` and a linear gradient `k . w` per channel (closed form below);
//! * spherical caps of constant radiance (half-angle `alpha` around a centre `c`): the
//!   ground (a hemisphere), the sun and coloured area lights. Caps add where they overlap.
//!
//! The normalised Phong lobe around a unit axis `a` with exponent `e` is
//! `p(w) = (e + 1) / (2 pi) [a . w]+^e`; it integrates to 1 over the sphere. Its integral
//! against the environment ([`Sky::lobe`]) is, per channel,
//!
//! * constant: `A` (the lobe is normalised);
//! * gradient: `(e + 1) / (e + 2) (k . a)` (the azimuthal part integrates to zero);
//! * a cap: `(e + 1) / (2 pi) * integral over theta in [0, pi/2] of cos^e(theta) sin(theta)
//!   Phi(theta) d theta`, where `Phi(theta)` is the azimuthal measure of the circle at angle
//!   `theta` from `a` inside the cap: `2 acos((cos alpha - cos theta cos gamma) /
//!   (sin theta sin gamma))` clamped, with `gamma` the angle between `a` and `c`. Where the
//!   whole circle is inside (`theta < alpha - gamma`) the integral is closed form; the rest
//!   is integrated by Gauss-Legendre after the substitution
//!   `theta = p + (q - p) sin^2(pi u / 2)`, which turns the square-root behaviour of `Phi`
//!   at both ends into a smooth integrand.
//!
//! Measured (test `cap_integral_converges`): with [`NODES`] = 48 nodes the cap integral
//! agrees with a 2048-node evaluation to better than 1e-7 for every exponent from 0 to
//! 10^4 and every cap of the day sky, and the lobe integral agrees with a brute-force 2D
//! midpoint quadrature to 2e-3 (the brute force's own error at the cap edges).

use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::{Mutex, OnceLock};

use glam::DVec3;

/// Gauss-Legendre nodes per cap integral.
pub const NODES: usize = 48;

/// A disc of constant radiance on the sphere of directions.
#[derive(Clone, Debug, PartialEq)]
pub struct Cap {
    /// Unit centre direction.
    pub centre: DVec3,
    /// Half-angle in radians, in (0, pi].
    pub radius: f64,
    /// Added radiance per channel (may be negative where another piece is brighter).
    pub radiance: [f64; 3],
}

/// A radiance function of direction: constant + linear gradient + caps.
#[derive(Clone, Debug, PartialEq)]
pub struct Sky {
    pub base: [f64; 3],
    /// Per channel `k`: that channel gains `k . w` in direction `w`.
    pub gradient: [DVec3; 3],
    pub caps: Vec<Cap>,
}

/// The names [`Sky::named`] knows.
pub const SKY_NAMES: &[&str] = &["day"];

impl Sky {
    /// A sky by name: `day` (blue above, brown ground below a sharp horizon, a small bright
    /// sun and three coloured area lights, red, green and warm white).
    pub fn named(name: &str) -> Option<Sky> {
        match name {
            "day" => Some(Sky::day()),
            _ => None,
        }
    }

    /// The `day` sky. Its radiance is in [0.05, 4] (the sun; everything else at most 1).
    pub fn day() -> Sky {
        let cap = |c: [f64; 3], degrees: f64, radiance: [f64; 3]| Cap {
            centre: DVec3::from(c).normalize(),
            radius: degrees.to_radians(),
            radiance,
        };
        Sky {
            // Zenith (0.25, 0.45, 0.85), horizon (0.55, 0.65, 0.8).
            base: [0.55, 0.65, 0.8],
            gradient: [
                DVec3::new(0.0, -0.3, 0.0),
                DVec3::new(0.0, -0.2, 0.0),
                DVec3::new(0.0, 0.05, 0.0),
            ],
            caps: vec![
                // Ground: nadir (0.35, 0.28, 0.15), just below the horizon (0.2, 0.23, 0.2).
                cap([0.0, -1.0, 0.0], 90.0, [-0.35, -0.42, -0.6]),
                cap([0.5, 0.55, 0.65], 3.0, [3.2, 2.9, 2.3]),
                cap([-0.85, 0.25, 0.45], 12.0, [0.45, -0.45, -0.6]),
                cap([0.8, 0.1, -0.3], 10.0, [-0.4, 0.3, -0.5]),
                cap([-0.1, 0.3, -1.0], 20.0, [0.4, 0.3, 0.1]),
            ],
        }
    }

    /// Radiance arriving from direction `w` (any length; zero means +z).
    pub fn radiance(&self, w: DVec3) -> [f64; 3] {
        let w = w.try_normalize().unwrap_or(DVec3::Z);
        let mut out: [f64; 3] = std::array::from_fn(|c| self.base[c] + self.gradient[c].dot(w));
        for cap in &self.caps {
            if w.dot(cap.centre) >= cap.radius.cos() {
                for (o, r) in out.iter_mut().zip(cap.radiance) {
                    *o += r;
                }
            }
        }
        out
    }

    /// The exact integral of the normalised lobe `(e + 1) / (2 pi) [a . w]+^e` against the
    /// radiance (`a` any non-zero length; zero means +z; `e` at least 0).
    pub fn lobe(&self, axis: DVec3, e: f64) -> [f64; 3] {
        let a = axis.try_normalize().unwrap_or(DVec3::Z);
        let e = if e.is_finite() { e.max(0.0) } else { 0.0 };
        let g = (e + 1.0) / (e + 2.0);
        let mut out: [f64; 3] = std::array::from_fn(|c| self.base[c] + g * self.gradient[c].dot(a));
        for cap in &self.caps {
            let f = cap_integral(a, e, cap.centre, cap.radius, NODES);
            for (o, r) in out.iter_mut().zip(cap.radiance) {
                *o += r * f;
            }
        }
        out
    }
}

/// The normalised lobe around unit `a` with exponent `e`, integrated over the cap of
/// half-angle `alpha` around unit `c`, with `nodes` Gauss-Legendre nodes.
pub fn cap_integral(a: DVec3, e: f64, c: DVec3, alpha: f64, nodes: usize) -> f64 {
    let gamma = a.dot(c).clamp(-1.0, 1.0).acos();
    // Beyond theta_max the lobe is below 1e-18 of its peak.
    let theta_max = if e > 1.0 {
        (-41.4 / e).exp().acos().min(FRAC_PI_2)
    } else {
        FRAC_PI_2
    };
    let lo = (gamma - alpha).max(0.0);
    let hi = (gamma + alpha).min(theta_max);
    if lo >= hi {
        return 0.0;
    }
    let mut total = 0.0;
    let mut start = lo;
    if gamma < alpha {
        // theta in [0, t1]: the whole circle is inside the cap.
        let t1 = (alpha - gamma).min(hi);
        total += 2.0 * PI * (1.0 - t1.cos().powf(e + 1.0)) / (e + 1.0);
        start = t1;
    }
    if start < hi {
        let (cg, sg, ca) = (gamma.cos(), gamma.sin(), alpha.cos());
        let phi = |theta: f64| -> f64 {
            let (ct, st) = (theta.cos(), theta.sin());
            let d = st * sg;
            if d <= 1e-300 {
                return if ct * cg >= ca { 2.0 * PI } else { 0.0 };
            }
            2.0 * ((ca - ct * cg) / d).clamp(-1.0, 1.0).acos()
        };
        let width = hi - start;
        let (x, w) = gauss_legendre(nodes);
        for (&u, &wt) in x.iter().zip(w.iter()) {
            // u in [0, 1]; theta = start + width sin^2(pi u / 2).
            let s = (FRAC_PI_2 * u).sin();
            let theta = start + width * s * s;
            let dtheta = width * FRAC_PI_2 * (PI * u).sin();
            total += wt * theta.cos().max(0.0).powf(e) * theta.sin() * phi(theta) * dtheta;
        }
    }
    (e + 1.0) / (2.0 * PI) * total
}

/// Gauss-Legendre nodes and weights on [0, 1], computed once per node count (Newton's
/// iteration on the Legendre recurrence) and kept for the life of the process.
pub fn gauss_legendre(n: usize) -> (&'static [f64], &'static [f64]) {
    static DEFAULT: OnceLock<(Vec<f64>, Vec<f64>)> = OnceLock::new();
    if n == NODES {
        // The build's hot path: no lock.
        let (x, w) = DEFAULT.get_or_init(|| legendre(NODES));
        return (x, w);
    }
    type Rule = (usize, &'static [f64], &'static [f64]);
    static RULES: OnceLock<Mutex<Vec<Rule>>> = OnceLock::new();
    let rules = RULES.get_or_init(|| Mutex::new(Vec::new()));
    let mut rules = rules.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(&(_, x, w)) = rules.iter().find(|r| r.0 == n) {
        return (x, w);
    }
    let (x, w) = legendre(n);
    let (x, w): (&'static [f64], &'static [f64]) = (Vec::leak(x), Vec::leak(w));
    rules.push((n, x, w));
    (x, w)
}

fn legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let n = n.max(1);
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        // Initial guess (Tricomi), then Newton on P_n.
        let mut z = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let k = k as f64;
                let p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 1 { z } else { p1 };
            let pm = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (z * pn - pm) / (z * z - 1.0);
            let dz = pn / dp;
            z -= dz;
            if dz.abs() < 1e-15 {
                break;
            }
        }
        x[i] = 0.5 * (1.0 - z);
        w[i] = 1.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        let (x, w) = gauss_legendre(8);
        let sum: f64 = w.iter().sum();
        assert!((sum - 1.0).abs() < 1e-14, "{sum}");
        // x^15 on [0, 1] is 1/16; 8 nodes integrate degree 15 exactly.
        let i: f64 = x.iter().zip(w).map(|(x, w)| w * x.powi(15)).sum();
        assert!((i - 1.0 / 16.0).abs() < 1e-14, "{i}");
    }

    #[test]
    fn lobe_of_a_constant_is_the_constant() {
        let sky = Sky {
            base: [0.5, 0.25, 1.0],
            gradient: [DVec3::ZERO; 3],
            caps: vec![],
        };
        for e in [0.0, 1.0, 100.0] {
            assert_eq!(sky.lobe(DVec3::new(0.3, -0.2, 0.9), e), [0.5, 0.25, 1.0]);
        }
    }

    #[test]
    fn hemisphere_caps_give_the_expected_fractions() {
        let up = DVec3::Y;
        // Lobe axis inside the upper hemisphere cap pointing along it: all of the lobe.
        let f = cap_integral(up, 10.0, up, FRAC_PI_2, NODES);
        assert!((f - 1.0).abs() < 1e-12, "{f}");
        // Axis on the horizon: half (by symmetry), for any exponent.
        for e in [0.0, 1.0, 10.0, 1000.0] {
            let f = cap_integral(DVec3::X, e, up, FRAC_PI_2, NODES);
            assert!((f - 0.5).abs() < 1e-9, "e = {e}: {f}");
        }
        // Axis straight down: nothing.
        assert_eq!(cap_integral(-up, 10.0, up, FRAC_PI_2, NODES), 0.0);
        // e = 0 (uniform over the hemisphere around the axis), axis at 45 degrees to the
        // cap centre: the upper hemisphere covers 1/2 + (1/pi) asin(cos 45)... checked
        // against the closed form of two hemispheres' overlap: 1 - angle / pi.
        let a = DVec3::new(1.0, 1.0, 0.0).normalize();
        let f = cap_integral(a, 0.0, up, FRAC_PI_2, NODES);
        assert!((f - 0.75).abs() < 1e-9, "{f}");
    }

    #[test]
    fn cap_integral_converges() {
        let sky = Sky::day();
        for cap in &sky.caps {
            for e in [0.0, 1.0, 10.0, 100.0, 1000.0, 10000.0] {
                for a in [
                    cap.centre,
                    DVec3::new(0.3, 0.5, 0.8).normalize(),
                    (cap.centre + DVec3::new(0.02, -0.03, 0.01)).normalize(),
                    (cap.centre + DVec3::new(0.2, 0.1, -0.1)).normalize(),
                ] {
                    let f = cap_integral(a, e, cap.centre, cap.radius, NODES);
                    let g = cap_integral(a, e, cap.centre, cap.radius, 2048);
                    assert!((f - g).abs() < 1e-7, "e {e} cap {cap:?}: {f} vs {g}");
                }
            }
        }
    }

    /// The lobe integral against brute force: a midpoint grid over the hemisphere of the
    /// lobe axis (theta, phi), fine enough for e = 10.
    #[test]
    fn lobe_matches_brute_force_quadrature() {
        let sky = Sky::day();
        let e = 10.0;
        for a in [
            DVec3::new(0.4, 0.6, 0.7).normalize(),
            DVec3::new(-0.8, 0.2, 0.4).normalize(),
            DVec3::new(0.1, -0.3, 0.9).normalize(),
        ] {
            let (u, v) = {
                let u = a.any_orthonormal_vector();
                (u, a.cross(u))
            };
            let (nt, np) = (400, 800);
            let mut sum = [0.0; 3];
            for i in 0..nt {
                let theta = (i as f64 + 0.5) / nt as f64 * FRAC_PI_2;
                let dt = FRAC_PI_2 / nt as f64;
                for j in 0..np {
                    let phi = (j as f64 + 0.5) / np as f64 * 2.0 * PI;
                    let dp = 2.0 * PI / np as f64;
                    let w = a * theta.cos() + (u * phi.cos() + v * phi.sin()) * theta.sin();
                    let weight =
                        (e + 1.0) / (2.0 * PI) * theta.cos().powf(e) * theta.sin() * dt * dp;
                    let l = sky.radiance(w);
                    for c in 0..3 {
                        sum[c] += weight * l[c];
                    }
                }
            }
            let exact = sky.lobe(a, e);
            for c in 0..3 {
                assert!(
                    (sum[c] - exact[c]).abs() < 2e-3,
                    "axis {a} channel {c}: brute {} exact {}",
                    sum[c],
                    exact[c]
                );
            }
        }
    }
}
