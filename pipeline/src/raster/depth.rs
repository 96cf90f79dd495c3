//! The depth-only pass of shadow maps: the rasteriser's clipping, snapping, fill rule and
//! depth plane, with a polygon offset and no attributes or shading.

use glam::Vec4;
use rayon::prelude::*;

use super::setup::{clip_polygon, setup, ClipVertex, Tri};
use super::TILE;

/// Polygon offset of a depth-only pass: each triangle's depth is pushed away from the
/// viewer by `constant + slope * max(|dz/dx|, |dz/dy|)` (window depth units, derivatives
/// per pixel), OpenGL's `glPolygonOffset` with the constant in depth units.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct DepthOffset {
    pub constant: f32,
    pub slope: f32,
}

/// A depth-only pass (shadow maps, [`crate::shadow`]): rasterise `meshes` (clip positions
/// and triangles; no attributes, no shading) into a `width` x `height` map of window
/// depth, row 0 = window y 0, cleared to `+inf` (nothing there). Same clipping, snapping,
/// fill rule and depth plane as [`super::draw`]; the depth test keeps the smallest offset depth.
/// Bands of [`TILE`] rows run in parallel; the result does not depend on the thread count
/// (each texel is the minimum over the triangles covering it).
pub fn depth_map(
    width: u32,
    height: u32,
    meshes: &[(&[Vec4], &[[u32; 3]])],
    offset: DepthOffset,
) -> Vec<f32> {
    let mut tris: Vec<(Tri, f32)> = Vec::new();
    for &(clip, triangles) in meshes {
        let vertex = |i: u32| ClipVertex {
            pos: clip[i as usize],
            vary: Vec::new(),
        };
        for t in triangles {
            if t.iter().any(|&i| i as usize >= clip.len()) {
                continue;
            }
            let poly = clip_polygon(t.map(vertex).to_vec());
            for k in 1..poly.len().saturating_sub(1) {
                if let Some(tri) = setup([&poly[0], &poly[k], &poly[k + 1]], width, height, 0) {
                    let slope = tri.zplane.dx.abs().max(tri.zplane.dy.abs()) as f32;
                    let o = offset.constant + offset.slope * slope;
                    tris.push((tri, if o.is_finite() { o } else { 0.0 }));
                }
            }
        }
    }
    let mut map = vec![f32::INFINITY; width as usize * height as usize];
    let band_len = (TILE * width) as usize;
    map.par_chunks_mut(band_len)
        .enumerate()
        .for_each(|(band, rows)| {
            let (y_lo, y_hi) = (band as u32 * TILE, (band as u32 + 1) * TILE - 1);
            for (t, o) in &tris {
                let (y0, y1) = (t.bbox[1].max(y_lo), t.bbox[3].min(y_hi));
                let (x0, x1) = (t.bbox[0], t.bbox[2]);
                let step = t.edge_steps();
                for y in y0..=y1 {
                    let Some((a, b)) = t.row_span(t.edges(x0, y), step, x1 - x0) else {
                        continue;
                    };
                    let (z0, dz) = t.zplane.at(t.origin, x0, y);
                    let row = ((y - y_lo) * width + x0) as usize;
                    for j in a..=b {
                        let z = (z0 + dz * j as f32).clamp(0.0, 1.0) + o;
                        if let Some(d) = rows.get_mut(row + j as usize) {
                            if z < *d {
                                *d = z;
                            }
                        }
                    }
                }
            }
        });
    map
}
