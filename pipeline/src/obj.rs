//! Wavefront OBJ meshes (`mesh = "obj"`, `file = "x.obj"` in a scene), through the tobj
//! crate.
//!
//! Read: positions, normals and texture coordinates (`v`, `vn`, `vt`) of every object and
//! group in the file, faces triangulated as fans, merged into one [`Mesh`] with one index
//! per vertex (tobj's `single_index`). Ignored: materials (`mtllib`, `usemtl`: a scene
//! binds its own), points and lines, vertex colours.
//!
//! Generated where the file has none ([`crate::tangent_space`]): normals, area-weighted,
//! when any face lacks them; tangents always (OBJ has no tangents), from the uv mapping,
//! orthonormalised against the normals, with a stable fallback where the uvs are missing
//! or degenerate. Missing uvs read as (0, 0).
//!
//! Limits, checked before and after parsing so that a hostile file costs little: at most
//! [`MAX_OBJ_BYTES`] of text (a bounded read: a device such as `/dev/zero` is refused), [`MAX_OBJ_VERTICES`] vertices and [`MAX_OBJ_TRIANGLES`]
//! triangles; face indices that name nothing are refused before tobj sees them (it
//! would overflow on some). Every error names the file and the reason; the result passes
//! [`Mesh::validate`] (finite numbers, indices in range).

use std::fmt;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use crate::file_limit::FileError;
use crate::mesh::Mesh;
use crate::tangent_space;

pub const MAX_OBJ_BYTES: u64 = 256 * 1024 * 1024;
pub const MAX_OBJ_VERTICES: usize = 4 * 1024 * 1024;
pub const MAX_OBJ_TRIANGLES: usize = 8 * 1024 * 1024;

/// Why OBJ text is refused ([`parse`]), or its file unread ([`load`]).
#[derive(Clone, Debug)]
pub enum ObjError {
    Read(FileError),
    TooLong,
    TooManyVertices,
    TooManyTriangles,
    /// tobj refused the text.
    Invalid(tobj::LoadError),
    /// A face index that names nothing, refused before tobj sees it (1-based `line`).
    FaceIndex {
        line: usize,
        index: i64,
        what: &'static str,
        defined: i64,
    },
    /// A triangle of `object` uses a vertex beyond its `count`.
    Vertex {
        object: String,
        triangle: usize,
        vertex: u32,
        count: usize,
    },
    NoTriangles,
    PositionNotFinite {
        vertex: usize,
        position: Vec3,
    },
    /// A texture coordinate or normal.
    NotFinite {
        what: &'static str,
        vertex: usize,
    },
    /// The merged mesh fails [`Mesh::validate`] (its message).
    Mesh(String),
}

impl fmt::Display for ObjError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ObjError::Read(e) => write!(f, "cannot read the OBJ file: {e}"),
            ObjError::TooLong => write!(f, "more than {MAX_OBJ_BYTES} bytes of OBJ text"),
            ObjError::TooManyVertices => write!(
                f,
                "more than {MAX_OBJ_VERTICES} vertices (after splitting by attributes)"
            ),
            ObjError::TooManyTriangles => write!(f, "more than {MAX_OBJ_TRIANGLES} triangles"),
            ObjError::Invalid(e) => write!(f, "not a valid OBJ file: {e}"),
            ObjError::FaceIndex {
                line,
                index,
                what,
                defined,
            } => write!(
                f,
                "line {line}: face index {index} names no {what} ({defined} defined before it)"
            ),
            ObjError::Vertex {
                object,
                triangle,
                vertex,
                count,
            } => write!(
                f,
                "triangle {triangle} of object `{object}` uses vertex {vertex} of {count}"
            ),
            ObjError::NoTriangles => {
                f.write_str("no triangles (an OBJ mesh needs `v` and `f` lines)")
            }
            ObjError::PositionNotFinite { vertex, position } => {
                write!(f, "vertex {vertex} is not finite: {position:?}")
            }
            ObjError::NotFinite { what, vertex } => {
                write!(f, "{what} of vertex {vertex} is not finite")
            }
            ObjError::Mesh(e) => f.write_str(e),
        }
    }
}

impl std::error::Error for ObjError {}

/// [`load`]'s error: the file and what is wrong with it; reads `FILE: reason`.
#[derive(Clone, Debug)]
pub struct LoadError {
    pub path: PathBuf,
    pub error: ObjError,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.error)
    }
}

impl std::error::Error for LoadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.error)
    }
}

/// Load the OBJ file at `path`.
pub fn load(path: &Path) -> Result<Mesh, LoadError> {
    let error = |error| LoadError {
        path: path.to_path_buf(),
        error,
    };
    // A bounded read, not the reported size: a device or FIFO reports 0 (file_limit).
    // Read as text, so a file that is not (`/dev/zero`) stops at its first chunk.
    let text =
        crate::file_limit::read_text(path, MAX_OBJ_BYTES).map_err(|e| error(ObjError::Read(e)))?;
    parse(text.as_bytes()).map_err(error)
}

/// Parse OBJ text (materials are not loaded).
pub fn parse(text: &[u8]) -> Result<Mesh, ObjError> {
    if text.len() as u64 > MAX_OBJ_BYTES {
        return Err(ObjError::TooLong);
    }
    check_face_indices(text)?;
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _) = tobj::load_obj_buf(&mut BufReader::new(text), &options, |_| {
        Ok((Vec::new(), Default::default()))
    })
    .map_err(ObjError::Invalid)?;
    let mut mesh = Mesh::default();
    let mut all_normals = true;
    let mut normals = Vec::new();
    for model in &models {
        let m = &model.mesh;
        let base = mesh.positions.len();
        let n = m.positions.len() / 3;
        if base + n > MAX_OBJ_VERTICES {
            return Err(ObjError::TooManyVertices);
        }
        if mesh.triangles.len() + m.indices.len() / 3 > MAX_OBJ_TRIANGLES {
            return Err(ObjError::TooManyTriangles);
        }
        let vec3 = |v: &[f32], i: usize| Vec3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
        mesh.positions.extend((0..n).map(|i| vec3(&m.positions, i)));
        if m.normals.len() == 3 * n {
            normals.extend((0..n).map(|i| vec3(&m.normals, i)));
        } else {
            all_normals = false;
            normals.extend(std::iter::repeat_n(Vec3::ZERO, n));
        }
        if m.texcoords.len() == 2 * n {
            mesh.uvs
                .extend((0..n).map(|i| Vec2::new(m.texcoords[2 * i], m.texcoords[2 * i + 1])));
        } else {
            mesh.uvs.extend(std::iter::repeat_n(Vec2::ZERO, n));
        }
        for (k, t) in m.indices.chunks_exact(3).enumerate() {
            if let Some(&i) = t.iter().find(|&&i| i as usize >= n) {
                return Err(ObjError::Vertex {
                    object: model.name.clone(),
                    triangle: k,
                    vertex: i,
                    count: n,
                });
            }
            let offset = |i: u32| (base + i as usize) as u32;
            mesh.triangles
                .push([offset(t[0]), offset(t[1]), offset(t[2])]);
        }
    }
    if mesh.positions.is_empty() || mesh.triangles.is_empty() {
        return Err(ObjError::NoTriangles);
    }
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(ObjError::PositionNotFinite {
            vertex: i,
            position: mesh.positions[i],
        });
    }
    if let Some(i) = mesh.uvs.iter().position(|p| !p.is_finite()) {
        return Err(ObjError::NotFinite {
            what: "texture coordinate",
            vertex: i,
        });
    }
    if let Some(i) = normals.iter().position(|p| !p.is_finite()) {
        return Err(ObjError::NotFinite {
            what: "normal",
            vertex: i,
        });
    }
    mesh.normals = if all_normals {
        // Given normals need not be unit (or non-zero); the vertex stage normalises with
        // a fallback, and tangents are orthonormalised against their direction.
        normals
    } else {
        tangent_space::normals(&mesh.positions, &mesh.triangles)
    };
    mesh.tangents =
        tangent_space::tangents(&mesh.positions, &mesh.normals, &mesh.uvs, &mesh.triangles);
    mesh.validate().map_err(ObjError::Mesh)?;
    Ok(mesh)
}

/// Refuse the face indices tobj 4.0.5 would overflow on (a panic in debug builds): it
/// resolves a relative index `-k` against the elements defined so far without checking
/// that `k` is at most their number (the result wraps to a huge index), and computes
/// `vt * 2 + 1` and `vn * 3 + 2` unchecked. So, in `f`, `l` and `p` lines, a relative
/// index must reach an element defined before it, and no index may exceed the file's
/// length (each element takes more than a byte, so such an index names nothing).
fn check_face_indices(text: &[u8]) -> Result<(), ObjError> {
    let mut defined = [0i64; 3]; // v, vt, vn so far
    for (n, line) in text.split(|&b| b == b'\n').enumerate() {
        // tobj refuses a line that is not UTF-8 itself.
        let Ok(line) = std::str::from_utf8(line) else {
            continue;
        };
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => defined[0] += 1,
            Some("vt") => defined[1] += 1,
            Some("vn") => defined[2] += 1,
            Some("f" | "l" | "p") => {
                for word in words {
                    for (kind, part) in word.split('/').take(3).enumerate() {
                        let Ok(i) = part.parse::<i64>() else {
                            continue;
                        };
                        if (i < 0 && defined[kind] + i < 0) || i.unsigned_abs() > text.len() as u64
                        {
                            let what = ["vertex", "texture coordinate", "normal"][kind];
                            return Err(ObjError::FaceIndex {
                                line: n + 1,
                                index: i,
                                what,
                                defined: defined[kind],
                            });
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUAD: &str = "\
# a unit quad in the xy plane, u along +x
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
f 1/1 2/2 3/3 4/4
";

    #[test]
    fn loads_a_quad_and_generates_its_frame() {
        let m = parse(QUAD.as_bytes()).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles.len(), 2);
        for ((n, t), uv) in m.normals.iter().zip(&m.tangents).zip(&m.uvs) {
            assert!((*n - Vec3::Z).length() < 1e-6, "{n:?}");
            assert!((*t - Vec3::X).length() < 1e-6, "{t:?}");
            assert!(uv.x == 0.0 || uv.x == 1.0);
        }
    }

    #[test]
    fn given_normals_are_kept() {
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 -1\nf 1//1 2//1 3//1\n";
        let m = parse(text.as_bytes()).unwrap();
        assert!(m.normals.iter().all(|&n| n == -Vec3::Z));
        // No uvs: the tangent is the fallback, still perpendicular and unit.
        for t in &m.tangents {
            assert!(t.dot(Vec3::Z).abs() < 1e-6 && (t.length() - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn several_objects_merge() {
        let text = format!("o a\n{QUAD}o b\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 5 6 7\n");
        let m = parse(text.as_bytes()).unwrap();
        assert_eq!(m.triangles.len(), 3);
        assert!(m.validate().is_ok());
    }

    #[test]
    fn mutated_files_never_panic() {
        // Seeded byte mutations of a valid file (a small stand-in for a fuzz target):
        // every result is an error or a mesh that validates, with finite frames.
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = |m: usize| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % m as u64) as usize
        };
        let alphabet = b" \n/-.0123456789vtnfe#o";
        for _ in 0..1500 {
            let mut text = QUAD.as_bytes().to_vec();
            for _ in 0..1 + next(6) {
                let at = next(text.len());
                match next(3) {
                    0 => text[at] = alphabet[next(alphabet.len())],
                    1 => text.insert(at, alphabet[next(alphabet.len())]),
                    _ => {
                        text.remove(at);
                    }
                }
            }
            if let Ok(m) = parse(&text) {
                assert!(m.validate().is_ok());
                assert!(m.tangents.iter().chain(&m.normals).all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn face_indices_tobj_would_overflow_on_are_errors() {
        // Found by fuzz/fuzz_obj: tobj 4.0.5 resolves a relative index reaching before the
        // first element to a huge one and then computes `vt * 2 + 1` / `vn * 3 + 2`
        // unchecked (a panic in debug builds); so does a huge positive normal index.
        let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n";
        for face in [
            "f 1//-3 2//1 3//1",
            "f 1/-3 2/1 3/1",
            "f 1//6148914691236517206 2//1 3//1",
            "f -4 1 2",
        ] {
            let e = parse(format!("{tri}{face}\n").as_bytes())
                .unwrap_err()
                .to_string();
            assert!(e.contains("face index"), "{face}: {e}");
        }
        // The fuzzer's input itself (relative normal index before any normal).
        let found = "o quad\nv 0 0 0 1\nf 1/1/-2 2/1 1\nvt 0 1\nvn 0 0 1\nf 1/1/-2 2/\n";
        assert!(parse(found.as_bytes()).is_err());
        // Relative indices inside the range still load.
        let m = parse(format!("{tri}f -3/-1/-1 -2/-1/-1 -1/-1/-1\n").as_bytes()).unwrap();
        assert_eq!(m.triangles.len(), 1);
    }

    #[test]
    fn malformed_files_are_errors() {
        for (text, want) in [
            ("", "no triangles"),
            ("v 0 0 0\nv 1 0 0\n", "no triangles"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "not a valid OBJ"),
            ("v 0 0 x\nf 1 1 1\n", "not a valid OBJ"),
            ("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", "not finite"),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/4 2/1 3/1\n",
                "not a valid OBJ",
            ),
        ] {
            let e = parse(text.as_bytes()).unwrap_err().to_string();
            assert!(e.contains(want), "{text:?}: {e}");
        }
        let e = load(Path::new("/nonexistent/x.obj"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("/nonexistent/x.obj: cannot read"), "{e}");
    }
}
