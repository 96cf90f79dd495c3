//! Per-vertex normals and tangents for meshes that do not carry them (OBJ files).
//!
//! # Invariants
//!
//! * Every vector returned is finite and of unit length, whatever the input: degenerate
//!   triangles (zero area, repeated or collinear vertices) contribute nothing, and a vertex
//!   left with nothing falls back to a defined vector, never NaN.
//! * A tangent is perpendicular to its vertex's normal (Gram-Schmidt), so the `t`, `b = n x t`,
//!   `n` frame of the paper's section 4.1 is orthonormal.
//!
//! Normals are area-weighted: each triangle adds its unnormalised geometric normal (twice
//! its area) to its three vertices. Tangents follow increasing u: each triangle with a
//! non-degenerate uv mapping adds `dP/du`, solved from its two edges and their uv
//! differences, weighted by its area.

use glam::{Vec2, Vec3};

/// Below this, a summed vector is taken as no direction at all.
const TINY: f32 = 1e-20;

/// Area-weighted vertex normals of `triangles` (indices must be valid); +z where a
/// vertex belongs to no triangle of non-zero area.
pub fn normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut sum = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let g = (b - a).cross(c - a);
        if g.is_finite() {
            for &i in t {
                sum[i as usize] += g;
            }
        }
    }
    sum.into_iter().map(|n| unit_or(n, Vec3::Z)).collect()
}

/// Unit tangents along increasing u, orthogonal to `normals` (unit, one per vertex), from
/// the uv mapping of `triangles`; where it gives nothing (no uvs, degenerate mapping) a
/// stable perpendicular of the normal ([`perpendicular`]).
pub fn tangents(
    positions: &[Vec3],
    normals: &[Vec3],
    uvs: &[Vec2],
    triangles: &[[u32; 3]],
) -> Vec<Vec3> {
    let mut sum = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let [ua, ub, uc] = t.map(|i| uvs.get(i as usize).copied().unwrap_or(Vec2::ZERO));
        let (e1, e2) = (b - a, c - a);
        let (d1, d2) = (ub - ua, uc - ua);
        let det = d1.x * d2.y - d2.x * d1.y;
        if det.abs() < TINY || !det.is_finite() {
            continue;
        }
        // dP/du of the affine map uv -> P; scaled by the triangle's area so that large
        // triangles dominate as they do for the normals.
        let dpdu = (e1 * d2.y - e2 * d1.y) / det;
        let w = e1.cross(e2).length();
        let contribution = dpdu.normalize_or_zero() * w;
        if contribution.is_finite() {
            for &i in t {
                sum[i as usize] += contribution;
            }
        }
    }
    sum.into_iter()
        .zip(normals)
        .map(|(t, &n)| {
            let n = unit_or(n, Vec3::Z);
            let t = t - n * n.dot(t);
            let fallback = perpendicular(n);
            unit_or(t, fallback)
        })
        .collect()
}

/// A unit vector perpendicular to the unit `n`, a continuous choice away from the poles:
/// x projected off `n`, or y when `n` is close to x.
pub fn perpendicular(n: Vec3) -> Vec3 {
    let axis = if n.x.abs() < 0.9 { Vec3::X } else { Vec3::Y };
    unit_or(axis - n * n.dot(axis), Vec3::X)
}

fn unit_or(v: Vec3, fallback: Vec3) -> Vec3 {
    let l2 = v.length_squared();
    if l2.is_finite() && l2 > TINY {
        let u = v / l2.sqrt();
        if u.is_finite() {
            return u;
        }
    }
    fallback
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-5
    }

    #[test]
    fn a_uv_mapped_quad_gets_the_u_direction() {
        // A quad in the xy plane, u along x, v along y, split into two triangles.
        let p = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let uv = [
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
        ];
        let tris = [[0, 1, 2], [0, 2, 3]];
        let n = normals(&p, &tris);
        assert!(n.iter().all(|&n| close(n, Vec3::Z)), "{n:?}");
        let t = tangents(&p, &n, &uv, &tris);
        assert!(t.iter().all(|&t| close(t, Vec3::X)), "{t:?}");
        // u running along -y instead: the tangent follows it.
        let uv2 = uv.map(|c| Vec2::new(1.0 - c.y, c.x));
        let t = tangents(&p, &n, &uv2, &tris);
        assert!(t.iter().all(|&t| close(t, -Vec3::Y)), "{t:?}");
    }

    #[test]
    fn tangents_are_orthonormalised_against_the_normals() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let uv = [Vec2::ZERO, Vec2::X, Vec2::Y];
        let n = [Vec3::new(0.0, 0.6, 0.8); 3];
        let t = tangents(&p, &n, &uv, &[[0, 1, 2]]);
        for t in t {
            assert!((t.length() - 1.0).abs() < 1e-6);
            assert!(t.dot(n[0]).abs() < 1e-6);
            assert!(close(t, Vec3::X));
        }
    }

    #[test]
    fn degenerate_input_falls_back_without_nan() {
        // Collinear and repeated vertices, zero uvs, a huge coordinate, an unused vertex.
        let p = [
            Vec3::ZERO,
            Vec3::X,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::splat(3e38),
            Vec3::ONE,
        ];
        let uv = [Vec2::ZERO; 5];
        let tris = [[0, 1, 2], [0, 0, 1], [3, 3, 0], [0, 1, 3]];
        let n = normals(&p, &tris);
        let t = tangents(&p, &n, &uv, &tris);
        for (n, t) in n.iter().zip(&t) {
            assert!(n.is_finite() && t.is_finite());
            assert!((n.length() - 1.0).abs() < 1e-5 && (t.length() - 1.0).abs() < 1e-5);
            assert!(n.dot(*t).abs() < 1e-5, "{n:?} {t:?}");
        }
        assert_eq!(n[4], Vec3::Z);
        // No uvs at all (shorter slice) behaves like zero uvs.
        let t2 = tangents(&p, &n, &[], &tris);
        assert_eq!(t, t2);
        for axis in [
            Vec3::X,
            Vec3::Y,
            Vec3::Z,
            -Vec3::X,
            Vec3::new(0.6, 0.8, 0.0),
        ] {
            let q = perpendicular(axis);
            assert!(q.dot(axis).abs() < 1e-6 && (q.length() - 1.0).abs() < 1e-6);
        }
    }
}
