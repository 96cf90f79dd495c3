//! How a texture's texels map to lookups: flat, or an environment map sampled by
//! direction (the maps themselves are built by [`crate::envmap`]).
//!
//! A texture of shape [`Shape::Cube`] or [`Shape::DualParaboloid`] is looked up by
//! direction: `texture NAME K` reads the first three components `(s, t, r)` of coordinate
//! set `K` as a direction (any length, `q` ignored), picks the face, and filters within
//! it (`nearest`, otherwise bilinear; no mipmaps). A zero or non-finite direction looks up
//! +z. This is the per-fragment face selection of a cube map, done in the sampler; both
//! engines call the same function, so they agree bit for bit.

use glam::{DVec3, Vec3};

use super::layout;
use super::{Filter, Texture};

/// How a texture's texels map to lookups.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Shape {
    /// An ordinary 2D texture, sampled at `(s/q, t/q)`.
    #[default]
    Flat,
    /// Six bordered faces, sampled by direction.
    Cube,
    /// Two bordered paraboloid faces (+z, -z), sampled by direction.
    DualParaboloid,
}

/// Sample an environment texture (shape [`Shape::Cube`] or [`Shape::DualParaboloid`]) in
/// direction `(coord[0], coord[1], coord[2])`; see the module docs. A flat texture gives 0.
pub fn sample(tex: &Texture, coord: [f32; 4]) -> [f32; 4] {
    let w = Vec3::new(coord[0], coord[1], coord[2]);
    let (face, s, t) = match tex.shape {
        Shape::Cube => layout::cube_lookup(w),
        Shape::DualParaboloid => layout::paraboloid_lookup(w),
        Shape::Flat => return [0.0; 4],
    };
    let level = &tex.levels[0];
    let side = level.width as usize;
    if side < 3 {
        return [0.0; 4];
    }
    let n = (side - 2) as f32;
    let base = face as usize * side;
    let fetch = |i: usize, j: usize| -> [f32; 4] {
        let (i, j) = (i.min(side - 1), j.min(side - 1));
        level
            .texels
            .get((base + j) * side + i)
            .copied()
            .unwrap_or([0.0; 4])
    };
    if tex.filter == Filter::Nearest {
        let i = ((s * n) as usize).min(side - 3) + 1;
        let j = ((t * n) as usize).min(side - 3) + 1;
        return fetch(i, j);
    }
    // Bordered texel space: face texel i is stored at i + 1, centred at s n - 0.5 + 1.
    let x = (s * n + 0.5).clamp(0.0, n + 1.0);
    let y = (t * n + 0.5).clamp(0.0, n + 1.0);
    let (fx, fy) = (x.floor(), y.floor());
    let (i, j) = (fx as usize, fy as usize);
    let (ax, ay) = (x - fx, y - fy);
    let (t00, t10, t01, t11) = (
        fetch(i, j),
        fetch(i + 1, j),
        fetch(i, j + 1),
        fetch(i + 1, j + 1),
    );
    std::array::from_fn(|c| {
        let bottom = t00[c] * (1.0 - ax) + t10[c] * ax;
        let top = t01[c] * (1.0 - ax) + t11[c] * ax;
        bottom * (1.0 - ay) + top * ay
    })
}

/// [`sample`] at an f64 direction (for measurements against `Sky::lobe`).
pub fn sample_direction(tex: &Texture, d: DVec3) -> [f32; 4] {
    let d = d.as_vec3();
    sample(tex, [d.x, d.y, d.z, 1.0])
}
