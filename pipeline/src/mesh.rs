//! Triangle meshes in object space, with normals and tangents (section 4.1 of the paper).
//!
//! Every procedural mesh is wound counter-clockwise seen from outside, has unit normals,
//! unit tangents along increasing u (perpendicular to the normal) and texture
//! coordinates in [0, 1]. Indices are validated once ([`Mesh::validate`]) and then used
//! without checks.

use glam::{Vec2, Vec3, Vec4};

#[derive(Clone, Debug, PartialEq, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub tangents: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    /// Per-vertex colours; `None` means the object's colour everywhere.
    pub colors: Option<Vec<Vec4>>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// Every index in range, every attribute array as long as the positions, every number
    /// finite. The message names what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.positions.len();
        let lens = [
            ("normals", self.normals.len()),
            ("tangents", self.tangents.len()),
            ("uvs", self.uvs.len()),
            ("colors", self.colors.as_ref().map_or(n, Vec::len)),
        ];
        for (what, len) in lens {
            if len != n {
                return Err(format!("{what} has {len} entries for {n} positions"));
            }
        }
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(format!(
                "positions[{i}] is not finite: {:?}",
                self.positions[i].to_array()
            ));
        }
        for (what, bad) in [
            ("normals", self.normals.iter().position(|v| !v.is_finite())),
            (
                "tangents",
                self.tangents.iter().position(|v| !v.is_finite()),
            ),
            ("uvs", self.uvs.iter().position(|v| !v.is_finite())),
        ] {
            if let Some(i) = bad {
                return Err(format!("{what}[{i}] is not finite"));
            }
        }
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&i) = tri.iter().find(|&&i| i as usize >= n) {
                return Err(format!(
                    "triangle {t} uses vertex {i} but there are only {n} vertices"
                ));
            }
        }
        Ok(())
    }

    /// The square [-1, 1]^2 in the z = 0 plane, facing +z; uv (0, 0) at (-1, -1).
    pub fn quad() -> Mesh {
        let p = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
        Mesh {
            positions: p.iter().map(|&(x, y)| Vec3::new(x, y, 0.0)).collect(),
            normals: vec![Vec3::Z; 4],
            tangents: vec![Vec3::X; 4],
            uvs: p
                .iter()
                .map(|&(x, y)| Vec2::new(x * 0.5 + 0.5, y * 0.5 + 0.5))
                .collect(),
            colors: None,
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    /// The square [-1, 1]^2 in the y = 0 plane, facing +y, split into `n` x `n` cells
    /// (smaller triangles keep per-vertex lighting smooth); u along +x, v along -z.
    pub fn plane(n: u32) -> Mesh {
        let n = n.clamp(1, 1024);
        let mut m = Mesh::default();
        for j in 0..=n {
            for i in 0..=n {
                let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                m.positions
                    .push(Vec3::new(u * 2.0 - 1.0, 0.0, 1.0 - v * 2.0));
                m.normals.push(Vec3::Y);
                m.tangents.push(Vec3::X);
                m.uvs.push(Vec2::new(u, v));
            }
        }
        m.grid_triangles(n, n);
        m
    }

    /// Triangles of a (cols+1) x (rows+1) vertex grid laid out row by row, wound so that
    /// a grid whose u x v points outward is counter-clockwise.
    fn grid_triangles(&mut self, cols: u32, rows: u32) {
        let w = cols + 1;
        for j in 0..rows {
            for i in 0..cols {
                let a = j * w + i;
                let (b, c, d) = (a + 1, a + w + 1, a + w);
                self.triangles.push([a, b, c]);
                self.triangles.push([a, c, d]);
            }
        }
    }

    /// The cube [-1, 1]^3, four vertices per face so that each face has its own normal.
    pub fn cube() -> Mesh {
        let mut m = Mesh::default();
        // (normal, tangent): bitangent = normal x tangent is the face's v direction.
        let faces = [
            (Vec3::X, Vec3::NEG_Z),
            (Vec3::NEG_X, Vec3::Z),
            (Vec3::Y, Vec3::X),
            (Vec3::NEG_Y, Vec3::X),
            (Vec3::Z, Vec3::X),
            (Vec3::NEG_Z, Vec3::NEG_X),
        ];
        for (n, t) in faces {
            let b = n.cross(t);
            let base = m.positions.len() as u32;
            for (u, v) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                let p = n + t * (u * 2.0 - 1.0) + b * (v * 2.0 - 1.0);
                m.positions.push(p);
                m.normals.push(n);
                m.tangents.push(t);
                m.uvs.push(Vec2::new(u, v));
            }
            m.triangles.push([base, base + 1, base + 2]);
            m.triangles.push([base, base + 2, base + 3]);
        }
        m
    }

    /// A unit sphere, `segments` around and `segments / 2` from pole to pole; u around
    /// (east), v from the south pole up. Tangents point east; at the poles, where east is
    /// undefined, the tangent of the meridian u is used.
    pub fn sphere(segments: u32) -> Mesh {
        let cols = segments.clamp(3, 1024);
        let rows = (cols / 2).max(2);
        let mut m = Mesh::default();
        for j in 0..=rows {
            let v = j as f32 / rows as f32;
            let theta = (v - 0.5) * std::f32::consts::PI; // latitude
            for i in 0..=cols {
                let u = i as f32 / cols as f32;
                let phi = u * std::f32::consts::TAU;
                // u increases towards -z at phi = 90 degrees: east seen from above +y.
                let p = Vec3::new(
                    theta.cos() * phi.cos(),
                    theta.sin(),
                    -theta.cos() * phi.sin(),
                );
                m.positions.push(p);
                m.normals.push(p.normalize_or(Vec3::Y));
                m.tangents.push(Vec3::new(-phi.sin(), 0.0, -phi.cos()));
                m.uvs.push(Vec2::new(u, v));
            }
        }
        m.grid_triangles(cols, rows);
        m
    }

    /// A torus around the y axis: ring radius `major`, tube radius `minor`.
    pub fn torus(major: f32, minor: f32, segments: u32) -> Mesh {
        let cols = segments.clamp(3, 1024);
        let rows = (cols / 2).max(3);
        let mut m = Mesh::default();
        for j in 0..=rows {
            let v = j as f32 / rows as f32;
            let psi = v * std::f32::consts::TAU; // around the tube, starting outside
            for i in 0..=cols {
                let u = i as f32 / cols as f32;
                let phi = u * std::f32::consts::TAU;
                let ring = Vec3::new(phi.cos(), 0.0, -phi.sin());
                let n = ring * -psi.cos() + Vec3::Y * -psi.sin();
                let n = -n;
                m.positions.push(ring * major + n * minor);
                m.normals.push(n);
                m.tangents.push(Vec3::new(-phi.sin(), 0.0, -phi.cos()));
                m.uvs.push(Vec2::new(u, v));
            }
        }
        m.grid_triangles(cols, rows);
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_frames(m: &Mesh) {
        m.validate().unwrap();
        for i in 0..m.positions.len() {
            assert!((m.normals[i].length() - 1.0).abs() < 1e-4);
            assert!((m.tangents[i].length() - 1.0).abs() < 1e-4);
            assert!(m.normals[i].dot(m.tangents[i]).abs() < 1e-4);
        }
        // Counter-clockwise from outside: the geometric normal agrees with the normals.
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let g = (b - a).cross(c - a);
            if g.length() < 1e-6 {
                continue; // degenerate pole triangles
            }
            let n = m.normals[t[0] as usize] + m.normals[t[1] as usize] + m.normals[t[2] as usize];
            assert!(g.dot(n) > 0.0, "triangle {t:?} is wound clockwise");
        }
    }

    #[test]
    fn procedural_meshes_have_consistent_frames_and_winding() {
        check_frames(&Mesh::quad());
        check_frames(&Mesh::plane(4));
        check_frames(&Mesh::cube());
        check_frames(&Mesh::sphere(16));
        check_frames(&Mesh::torus(1.0, 0.3, 16));
    }

    #[test]
    fn validate_names_the_problem() {
        let mut m = Mesh::quad();
        m.positions[2].x = f32::NAN;
        assert!(m.validate().unwrap_err().contains("positions[2]"));
        let mut m = Mesh::quad();
        m.triangles.push([0, 1, 9]);
        assert!(m.validate().unwrap_err().contains("vertex 9"));
    }
}
