//! The reparameterisation `P(w_O, w_I) -> (s, t, u, v)` of equation 5.
//!
//! We use the half vector and the light direction seen from the half vector (Kautz &
//! McCool 1999; McCool, Ang & Ahmad 2001):
//!
//! * `h = norm(w_I + w_O)` in the tangent frame `(t, b, n)`;
//! * `d = w_I` in the *half-vector frame* `(t_h, b_h, h)`, where `t_h` is the tangent `t`
//!   made orthogonal to `h` (Gram-Schmidt, `t_h = norm(t - (t·h) h)`) and `b_h = h × t_h`.
//!
//! This frame is continuous over the whole open upper hemisphere of `h` (Gram-Schmidt only
//! fails at `h = ±t`, on the horizon), unlike Rusinkiewicz's `(theta_h, phi_h)` rotation
//! which is undefined at `h = n`. Both `h` and `d` lie in their upper hemispheres
//! (`d·h = |w_I + w_O| / 2 >= 0`), so each is stored with the parabolic map
//! `(x, y, z) -> (1/2 + x / (2 (1 + z)), 1/2 + y / (2 (1 + z)))`, which sends the
//! hemisphere onto the disk inscribed in `[0, 1]^2`: `(s, t)` from `h`, `(u, v)` from `d`.
//! Texels outside the disk are unused (they hold 0).
//!
//! The map is invertible: [`unproject`] recovers `(w_O, w_I)` from `(s, t, u, v)`, which is
//! how the tabulation visits the grid.

use glam::DVec3;

/// `(s, t)` in `[0, 1]^2` of a direction with `z >= 0` (parabolic map).
pub fn parabolic(w: DVec3) -> [f64; 2] {
    let k = 0.5 / (1.0 + w.z.max(0.0));
    [0.5 + w.x * k, 0.5 + w.y * k]
}

/// The direction at parabolic coordinate `p`, or `None` outside the disk (or on its rim,
/// which is the horizon).
pub fn unparabolic(p: [f64; 2]) -> Option<DVec3> {
    let (x, y) = (2.0 * p[0] - 1.0, 2.0 * p[1] - 1.0);
    let r2 = x * x + y * y;
    if r2.is_nan() || r2 >= 1.0 {
        return None;
    }
    let k = 1.0 / (1.0 + r2);
    Some(DVec3::new(2.0 * x * k, 2.0 * y * k, (1.0 - r2) * k))
}

/// The half-vector frame `(t_h, b_h)` for a unit `h` with `h.z > 0`.
fn half_frame(h: DVec3) -> (DVec3, DVec3) {
    let t = DVec3::X - h.x * h;
    // |t|^2 = 1 - h.x^2 > 0 whenever h.z > 0.
    let t = t / t.length().max(1e-300);
    (t, h.cross(t))
}

/// `P(w_O, w_I)`: `[s, t, u, v]`, or `None` when a direction is on or below the horizon or
/// the pair has no half vector (the BRDF is 0 there by the domain rule).
pub fn project(wo: DVec3, wi: DVec3) -> Option<[f64; 4]> {
    if !(wo.is_finite() && wi.is_finite()) {
        return None;
    }
    let (wo, wi) = (wo.try_normalize()?, wi.try_normalize()?);
    if wo.z <= 0.0 || wi.z <= 0.0 {
        return None;
    }
    let h = (wo + wi).try_normalize()?;
    let (th, bh) = half_frame(h);
    let d = DVec3::new(wi.dot(th), wi.dot(bh), wi.dot(h));
    let [s, t] = parabolic(h);
    let [u, v] = parabolic(d);
    Some([s, t, u, v])
}

/// The inverse of [`project`]: `(w_O, w_I)` at `(s, t, u, v)`, or `None` when either pair
/// is outside its disk. The directions may lie below the horizon (a `(h, d)` pair that no
/// real configuration produces); callers apply the domain rule.
pub fn unproject(c: [f64; 4]) -> Option<(DVec3, DVec3)> {
    let h = unparabolic([c[0], c[1]])?;
    let d = unparabolic([c[2], c[3]])?;
    let (th, bh) = half_frame(h);
    let wi = d.x * th + d.y * bh + d.z * h;
    let wo = 2.0 * wi.dot(h) * h - wi;
    Some((wo, wi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_angle_sets_are_the_parabolic_maps_at_a_vertex() {
        use crate::vertex::{half_angle, HalfSide};
        use glam::Vec3;
        let t = Vec3::new(0.6, 0.0, -0.8);
        let n = Vec3::new(0.8, 0.0, 0.6);
        let b = n.cross(t);
        let wo = Vec3::new(0.2, 0.5, 0.9).normalize();
        let wi = Vec3::new(0.7, -0.3, 0.4).normalize();
        let tangent = |w: Vec3| DVec3::new(w.dot(t) as f64, w.dot(b) as f64, w.dot(n) as f64);
        let want = project(tangent(wo), tangent(wi)).unwrap();
        let st = half_angle(t, n, wo, wi, HalfSide::Half);
        let uv = half_angle(t, n, wo, wi, HalfSide::Difference);
        let got = [st.x / st.w, st.y / st.w, uv.x / uv.w, uv.y / uv.w];
        for (g, w) in got.iter().zip(want) {
            assert!((*g as f64 - w).abs() < 1e-6, "{got:?} vs {want:?}");
        }
        // Opposite light and view, and degenerate frames: defined, never NaN.
        for (t, wi) in [(t, -wo), (Vec3::ZERO, wi), (n, wi), (Vec3::NAN, wi)] {
            for side in [HalfSide::Half, HalfSide::Difference] {
                let c = half_angle(t, n, wo, wi, side);
                assert!(c.is_finite() && c.w >= 2.0, "{c:?}");
            }
        }
    }

    #[test]
    fn project_and_unproject_are_inverse() {
        let wo = DVec3::new(0.3, -0.2, 0.9).normalize();
        let wi = DVec3::new(-0.5, 0.4, 0.5).normalize();
        let c = project(wo, wi).unwrap();
        assert!(c.iter().all(|x| (0.0..=1.0).contains(x)));
        let (o, i) = unproject(c).unwrap();
        assert!((o - wo).length() < 1e-12 && (i - wi).length() < 1e-12);
    }

    #[test]
    fn the_normal_maps_to_the_centre() {
        assert_eq!(parabolic(DVec3::Z), [0.5, 0.5]);
        let n = unparabolic([0.5, 0.5]).unwrap();
        assert!((n - DVec3::Z).length() < 1e-15);
        assert!(unparabolic([0.0, 0.0]).is_none());
        assert!(unparabolic([f64::NAN, 0.5]).is_none());
    }

    #[test]
    fn degenerate_pairs_have_no_coordinates() {
        let w = DVec3::new(0.3, 0.1, 0.8);
        assert!(project(w, -w).is_none());
        assert!(project(w, DVec3::new(0.0, 1.0, 0.0)).is_none());
        assert!(project(DVec3::ZERO, w).is_none());
        assert!(project(w, DVec3::new(f64::INFINITY, 0.0, 1.0)).is_none());
    }
}
