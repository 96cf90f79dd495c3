//! The scene's triangles in world space (f64) and a bounding volume hierarchy for rays.
//!
//! Every object's triangles are transformed by its model matrix (converted from the
//! scene's f32 exactly), with normals by the inverse transpose and tangents by the matrix,
//! so a hit can interpolate the same per-vertex data the vertex stage reads. Triangles with
//! zero area are kept out of the hierarchy (the rasteriser drops them too).
//!
//! The hierarchy splits at the median centroid along the longest axis of the node's
//! centroid bounds, down to [`LEAF`] triangles; traversal is front-to-back by the near
//! slab distance, with an explicit stack (no recursion on deep trees). Intersection is
//! Möller-Trumbore in f64, both faces (the rasteriser does not cull).

use glam::{DMat3, DMat4, DVec2, DVec3, DVec4};

use crate::scene::Scene;

/// Triangles per leaf.
pub const LEAF: usize = 4;

/// One world-space triangle with its vertices' attributes.
#[derive(Clone, Debug)]
pub struct Triangle {
    pub p: [DVec3; 3],
    pub n: [DVec3; 3],
    pub t: [DVec3; 3],
    pub uv: [DVec2; 3],
    pub color: [DVec4; 3],
    pub object: usize,
}

/// A ray hit: the triangle, the distance along the ray and the barycentrics of vertices
/// 1 and 2 (vertex 0 has `1 - b1 - b2`).
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub triangle: usize,
    pub distance: f64,
    pub b1: f64,
    pub b2: f64,
}

#[derive(Clone, Copy, Debug)]
struct Bounds {
    lo: DVec3,
    hi: DVec3,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        lo: DVec3::splat(f64::INFINITY),
        hi: DVec3::splat(f64::NEG_INFINITY),
    };

    fn grow(&mut self, p: DVec3) {
        self.lo = self.lo.min(p);
        self.hi = self.hi.max(p);
    }

    /// Entry distance of the ray into the box if it enters within `(0, far)`.
    fn enter(&self, origin: DVec3, inv: DVec3, far: f64) -> Option<f64> {
        let a = (self.lo - origin) * inv;
        let b = (self.hi - origin) * inv;
        // NaN (0 * inf on a slab plane) is ignored by min/max, which keeps the test
        // conservative.
        let t0 = a.min(b).max_element().max(0.0);
        let t1 = a.max(b).min_element().min(far);
        (t0 <= t1).then_some(t0)
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Bounds,
    /// Leaf: `first..first + count` of `order`; inner: children `first` and `first + 1`.
    first: usize,
    count: usize,
}

/// The scene's triangles and their hierarchy.
#[derive(Clone, Debug)]
pub struct World {
    pub triangles: Vec<Triangle>,
    /// Per object: whether it occludes shadow rays (`casts_shadow`, as in the shadow maps).
    casters: Vec<bool>,
    order: Vec<usize>,
    nodes: Vec<Node>,
}

fn dvec3(v: glam::Vec3) -> DVec3 {
    v.as_dvec3()
}

impl World {
    /// World-space triangles of every object of `scene`.
    pub fn new(scene: &Scene) -> World {
        let mut triangles = Vec::new();
        for (object, o) in scene.objects.iter().enumerate() {
            let model: DMat4 = o.model.as_dmat4();
            let linear = DMat3::from_mat4(model);
            let normal_matrix = linear.inverse().transpose();
            let mesh = &o.mesh;
            let color = |i: usize| mesh.colors.as_ref().map_or(o.color, |c| c[i]).as_dvec4();
            for tri in &mesh.triangles {
                let idx = tri.map(|i| i as usize);
                let p = idx.map(|i| model.transform_point3(dvec3(mesh.positions[i])));
                let area2 = (p[1] - p[0]).cross(p[2] - p[0]).length_squared();
                if !(area2 > 0.0 && area2.is_finite()) {
                    continue;
                }
                triangles.push(Triangle {
                    p,
                    n: idx.map(|i| normal_matrix * dvec3(mesh.normals[i])),
                    t: idx.map(|i| linear * dvec3(mesh.tangents[i])),
                    uv: idx.map(|i| mesh.uvs[i].as_dvec2()),
                    color: idx.map(color),
                    object,
                });
            }
        }
        let mut world = World {
            order: (0..triangles.len()).collect(),
            triangles,
            casters: scene.objects.iter().map(|o| o.casts_shadow).collect(),
            nodes: Vec::new(),
        };
        world.build();
        world
    }

    fn centroid(&self, i: usize) -> DVec3 {
        let p = &self.triangles[i].p;
        (p[0] + p[1] + p[2]) / 3.0
    }

    fn build(&mut self) {
        if self.triangles.is_empty() {
            return;
        }
        self.nodes.push(Node {
            bounds: Bounds::EMPTY,
            first: 0,
            count: self.order.len(),
        });
        let mut todo = vec![0usize];
        while let Some(ni) = todo.pop() {
            let Node { first, count, .. } = self.nodes[ni];
            let mut bounds = Bounds::EMPTY;
            let mut cb = Bounds::EMPTY;
            for &t in &self.order[first..first + count] {
                for &p in &self.triangles[t].p {
                    bounds.grow(p);
                }
                cb.grow(self.centroid(t));
            }
            self.nodes[ni].bounds = bounds;
            if count <= LEAF {
                continue;
            }
            let extent = cb.hi - cb.lo;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let mid = count / 2;
            let tris = &self.triangles;
            let key = |t: &usize| {
                let p = &tris[*t].p;
                (p[0][axis] + p[1][axis] + p[2][axis]) / 3.0
            };
            self.order[first..first + count]
                .select_nth_unstable_by(mid, |a, b| key(a).total_cmp(&key(b)));
            let left = self.nodes.len();
            self.nodes.push(Node {
                bounds: Bounds::EMPTY,
                first,
                count: mid,
            });
            self.nodes.push(Node {
                bounds: Bounds::EMPTY,
                first: first + mid,
                count: count - mid,
            });
            self.nodes[ni] = Node {
                bounds,
                first: left,
                count: 0,
            };
            todo.push(left);
            todo.push(left + 1);
        }
    }

    /// Möller-Trumbore: distance and barycentrics of the hit in `(min, far)`.
    fn intersect(&self, tri: usize, origin: DVec3, dir: DVec3, min: f64, far: f64) -> Option<Hit> {
        let p = &self.triangles[tri].p;
        let e1 = p[1] - p[0];
        let e2 = p[2] - p[0];
        let pv = dir.cross(e2);
        let det = e1.dot(pv);
        if det.abs() < 1e-300 || !det.is_finite() {
            return None;
        }
        let inv = 1.0 / det;
        let tv = origin - p[0];
        let b1 = tv.dot(pv) * inv;
        if !(0.0..=1.0).contains(&b1) {
            return None;
        }
        let qv = tv.cross(e1);
        let b2 = dir.dot(qv) * inv;
        if b2 < 0.0 || b1 + b2 > 1.0 {
            return None;
        }
        let distance = e2.dot(qv) * inv;
        (distance > min && distance < far).then_some(Hit {
            triangle: tri,
            distance,
            b1,
            b2,
        })
    }

    /// The nearest hit of the ray `origin + s dir`, `s` in `(min, far)`.
    pub fn nearest(&self, origin: DVec3, dir: DVec3, min: f64, far: f64) -> Option<Hit> {
        self.walk(origin, dir, min, far, false)
    }

    /// Whether a shadow caster lies on the ray in `(min, far)` (objects with
    /// `casts_shadow = false` do not occlude, as they are not in the shadow maps).
    pub fn occluded(&self, origin: DVec3, dir: DVec3, min: f64, far: f64) -> bool {
        self.walk(origin, dir, min, far, true).is_some()
    }

    fn walk(&self, origin: DVec3, dir: DVec3, min: f64, far: f64, any: bool) -> Option<Hit> {
        if self.nodes.is_empty() || !(origin.is_finite() && dir.is_finite()) {
            return None;
        }
        let inv = dir.recip();
        let mut best: Option<Hit> = None;
        let mut limit = far;
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let node = self.nodes[ni];
            if node.bounds.enter(origin, inv, limit).is_none() {
                continue;
            }
            if node.count > 0 {
                for &t in &self.order[node.first..node.first + node.count] {
                    let object = self.triangles[t].object;
                    if any && !self.casters.get(object).copied().unwrap_or(true) {
                        continue;
                    }
                    if let Some(h) = self.intersect(t, origin, dir, min, limit) {
                        if any {
                            return Some(h);
                        }
                        limit = h.distance;
                        best = Some(h);
                    }
                }
                continue;
            }
            let (a, b) = (node.first, node.first + 1);
            let da = self.nodes[a].bounds.enter(origin, inv, limit);
            let db = self.nodes[b].bounds.enter(origin, inv, limit);
            // Push the farther child first so the nearer one is walked first.
            match (da, db) {
                (Some(x), Some(y)) if x <= y => stack.extend([b, a]),
                (Some(_), Some(_)) => stack.extend([a, b]),
                (Some(_), None) => stack.push(a),
                (None, Some(_)) => stack.push(b),
                (None, None) => {}
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use std::path::Path;

    fn scene(objects: &str) -> Scene {
        let text = format!(
            "size = [8, 8]\n[camera]\neye = [0.0, 0.0, 5.0]\ntarget = [0.0, 0.0, 0.0]\n\
             [materials.m]\nsource = \"shader m\\ncolor\\nend\"\n{objects}"
        );
        Scene::parse(&text, Path::new("."), "test").unwrap()
    }

    #[test]
    fn nearest_hit_of_two_spheres_is_the_front_one() {
        let s = scene(
            "[[objects]]\nmesh = \"sphere\"\nmaterial = \"m\"\ntranslate = [0.0, 0.0, -3.0]\n\
             [[objects]]\nmesh = \"sphere\"\nmaterial = \"m\"\n",
        );
        let w = World::new(&s);
        let h = w
            .nearest(DVec3::new(0.0, 0.0, 5.0), -DVec3::Z, 0.0, 100.0)
            .unwrap();
        assert_eq!(w.triangles[h.triangle].object, 1);
        assert!((h.distance - 4.0).abs() < 0.01, "{}", h.distance);
        // Brute force agrees on a fan of rays.
        for k in 0..50 {
            let dir = DVec3::new(k as f64 * 0.004 - 0.1, 0.03, -1.0).normalize();
            let o = DVec3::new(0.0, 0.0, 5.0);
            let fast = w.nearest(o, dir, 0.0, 100.0).map(|h| h.distance);
            let slow = (0..w.triangles.len())
                .filter_map(|t| w.intersect(t, o, dir, 0.0, 100.0))
                .map(|h| h.distance)
                .reduce(f64::min);
            assert_eq!(fast, slow);
        }
        assert!(w.occluded(DVec3::new(0.0, 0.0, 5.0), -DVec3::Z, 0.0, 100.0));
        assert!(!w.occluded(DVec3::new(0.0, 0.0, 5.0), DVec3::Z, 0.0, 100.0));
        assert!(w
            .nearest(DVec3::splat(f64::NAN), -DVec3::Z, 0.0, 1.0)
            .is_none());
    }
}
