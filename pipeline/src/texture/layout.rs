//! Where a direction lands in an environment map, and back.
//!
//! Both layouts store square faces of `n` x `n` texels; face coordinates `(s, t)` are in
//! [0, 1] with texel `(i, j)` centred at `((i + 0.5) / n, (j + 0.5) / n)`.
//!
//! * **Cube** (OpenGL's face order and orientation: +x, -x, +y, -y, +z, -z): the face of
//!   the major axis `m`, `s = (sc / |m| + 1) / 2`, `t = (tc / |m| + 1) / 2` with `(sc, tc)`
//!   from OpenGL's table (`+x`: `(-z, -y)`, `-x`: `(z, -y)`, `+y`: `(x, z)`, `-y`: `(x, -z)`,
//!   `+z`: `(x, -y)`, `-z`: `(-x, -y)`).
//! * **Dual paraboloid** (Heidrich and Seidel, axis z): face 0 holds `w_z >= 0`, face 1
//!   `w_z < 0`; `(x, y) = (w_x, w_y) / (1 + |w_z|)`, `s = (x + 1) / 2`, `t = (y + 1) / 2`.
//!   Both faces put a horizon direction (`w_z = 0`) at the same `(s, t)`, so the seam is
//!   continuous. A face point with `x^2 + y^2 > 1` (outside the disc) is the direction
//!   `(2x, 2y, +-(1 - rho^2)) / (1 + rho^2)` of the *other* hemisphere; the maps store it
//!   there too, so bilinear filtering at the rim mixes correct values.
//!
//! Lookups are f32 (the sampler); directions from face points are f64 (map building).

use glam::{DVec3, Vec3};

pub const CUBE_FACES: u32 = 6;
pub const PARABOLOID_FACES: u32 = 2;

/// The unit direction of `w`, or +z where `w` is zero or not finite.
pub fn unit(w: Vec3) -> Vec3 {
    let len = w.length();
    if len.is_finite() && len > 1e-30 {
        w / len
    } else {
        Vec3::Z
    }
}

/// `(face, s, t)` of direction `w` (unit or not) in a cube map.
pub fn cube_lookup(w: Vec3) -> (u32, f32, f32) {
    let w = unit(w);
    let (ax, ay, az) = (w.x.abs(), w.y.abs(), w.z.abs());
    let (face, sc, tc, m) = if ax >= ay && ax >= az {
        if w.x >= 0.0 {
            (0, -w.z, -w.y, ax)
        } else {
            (1, w.z, -w.y, ax)
        }
    } else if ay >= az {
        if w.y >= 0.0 {
            (2, w.x, w.z, ay)
        } else {
            (3, w.x, -w.z, ay)
        }
    } else if w.z >= 0.0 {
        (4, w.x, -w.y, az)
    } else {
        (5, -w.x, -w.y, az)
    };
    // m >= 1/sqrt(3) for a unit vector: no division by zero.
    let st = |c: f32| ((c / m + 1.0) * 0.5).clamp(0.0, 1.0);
    (face, st(sc), st(tc))
}

/// The unit direction at face point `(s, t)` of cube face `face` (any `s`, `t`: points
/// past the face edge extend the face plane).
pub fn cube_direction(face: u32, s: f64, t: f64) -> DVec3 {
    let (sc, tc) = (2.0 * s - 1.0, 2.0 * t - 1.0);
    let d = match face {
        0 => DVec3::new(1.0, -tc, -sc),
        1 => DVec3::new(-1.0, -tc, sc),
        2 => DVec3::new(sc, 1.0, tc),
        3 => DVec3::new(sc, -1.0, -tc),
        4 => DVec3::new(sc, -tc, 1.0),
        _ => DVec3::new(-sc, -tc, -1.0),
    };
    d.normalize()
}

/// `(face, s, t)` of direction `w` (unit or not) in a dual-paraboloid map.
pub fn paraboloid_lookup(w: Vec3) -> (u32, f32, f32) {
    let w = unit(w);
    let face = u32::from(w.z < 0.0);
    // 1 + |w_z| >= 1: no division by zero.
    let k = 1.0 / (1.0 + w.z.abs());
    let st = |c: f32| ((c * k + 1.0) * 0.5).clamp(0.0, 1.0);
    (face, st(w.x), st(w.y))
}

/// The unit direction at face point `(s, t)` of paraboloid face `face` (0: front, +z).
pub fn paraboloid_direction(face: u32, s: f64, t: f64) -> DVec3 {
    let (x, y) = (2.0 * s - 1.0, 2.0 * t - 1.0);
    let rho2 = x * x + y * y;
    let z = (1.0 - rho2) / (1.0 + rho2);
    let z = if face == 0 { z } else { -z };
    DVec3::new(2.0 * x / (1.0 + rho2), 2.0 * y / (1.0 + rho2), z).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dirs() -> Vec<Vec3> {
        let mut v = Vec::new();
        for i in 0..24 {
            for j in 0..12 {
                let phi = i as f32 / 24.0 * std::f32::consts::TAU + 0.01;
                let theta = (j as f32 + 0.5) / 12.0 * std::f32::consts::PI;
                v.push(Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.cos(),
                    theta.sin() * phi.sin(),
                ));
            }
        }
        v.extend([Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z]);
        v
    }

    #[test]
    fn lookups_invert_the_face_directions() {
        for w in dirs() {
            let (f, s, t) = cube_lookup(w);
            let back = cube_direction(f, s as f64, t as f64).as_vec3();
            assert!(
                (back - w).length() < 1e-5,
                "cube {w}: face {f} ({s}, {t}) -> {back}"
            );
            let (f, s, t) = paraboloid_lookup(w);
            let back = paraboloid_direction(f, s as f64, t as f64).as_vec3();
            assert!(
                (back - w).length() < 1e-5,
                "paraboloid {w}: face {f} ({s}, {t}) -> {back}"
            );
        }
    }

    #[test]
    fn hand_computed_cases() {
        // Face centres.
        assert_eq!(cube_lookup(Vec3::X), (0, 0.5, 0.5));
        assert_eq!(cube_lookup(-Vec3::Z), (5, 0.5, 0.5));
        // (1, 0.5, 0) lies on +x at sc = 0, tc = -0.5: t = 0.25.
        assert_eq!(cube_lookup(Vec3::new(1.0, 0.5, 0.0)), (0, 0.5, 0.25));
        // +y face, (0.5, 1, -0.5): s = 0.75, t = 0.25.
        assert_eq!(cube_lookup(Vec3::new(0.5, 1.0, -0.5)), (2, 0.75, 0.25));
        // Paraboloid: +z is the front centre, -z the back centre, +x on the rim at s = 1.
        assert_eq!(paraboloid_lookup(Vec3::Z), (0, 0.5, 0.5));
        assert_eq!(paraboloid_lookup(-Vec3::Z), (1, 0.5, 0.5));
        assert_eq!(paraboloid_lookup(Vec3::X), (0, 1.0, 0.5));
        // (0, 0.6, 0.8): y / (1 + z) = 1/3, t = 2/3.
        let (f, s, t) = paraboloid_lookup(Vec3::new(0.0, 0.6, 0.8));
        assert_eq!((f, s), (0, 0.5));
        assert!((t - 2.0 / 3.0).abs() < 1e-6);
        // Degenerate directions look up +z.
        assert_eq!(cube_lookup(Vec3::ZERO), (4, 0.5, 0.5));
        assert_eq!(paraboloid_lookup(Vec3::splat(f32::NAN)), (0, 0.5, 0.5));
    }

    #[test]
    fn outside_the_disc_is_the_other_hemisphere() {
        let d = paraboloid_direction(0, 1.2, 0.5);
        assert!(d.z < 0.0);
        let (f, s, t) = paraboloid_lookup(d.as_vec3());
        assert_eq!(f, 1);
        let back = paraboloid_direction(f, s as f64, t as f64);
        assert!((back - d).length() < 1e-6);
    }
}
