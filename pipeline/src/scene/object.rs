//! `[[objects]]`: a mesh (built in, explicit triangles or an OBJ file), its model
//! transform and its material.

use std::path::Path;

use glam::{EulerRot, Mat4, Vec2, Vec3, Vec4};

use super::file::ObjectDef;
use super::{err, finite, SceneError, SceneErrorKind};
use crate::mesh::Mesh;

#[derive(Clone, Debug)]
pub struct Object {
    pub mesh: Mesh,
    pub model: Mat4,
    pub material: usize,
    pub color: Vec4,
    /// Drawn into the shadow maps (`casts_shadow`, default true).
    pub casts_shadow: bool,
}

pub(super) fn resolve_object(
    at: &str,
    o: &ObjectDef,
    material: usize,
    dir: &Path,
) -> Result<Object, SceneError> {
    let explicit = [
        ("positions", o.positions.is_some()),
        ("uvs", o.uvs.is_some()),
        ("normals", o.normals.is_some()),
        ("tangents", o.tangents.is_some()),
        ("colors", o.colors.is_some()),
        ("triangles", o.triangles.is_some()),
    ];
    if o.mesh != "triangles" {
        if let Some((field, _)) = explicit.iter().find(|(_, set)| *set) {
            return err(
                format!("{at}.{field}"),
                "only `mesh = \"triangles\"` takes vertex data",
            );
        }
    }
    let segments = o.segments.unwrap_or(32);
    let mesh = match o.mesh.as_str() {
        "quad" => Mesh::quad(),
        "plane" => Mesh::plane(o.segments.unwrap_or(8)),
        "cube" => Mesh::cube(),
        "sphere" => Mesh::sphere(segments),
        "torus" => {
            let [major, minor] = finite(&format!("{at}.radii"), o.radii.unwrap_or([1.0, 0.35]))?;
            Mesh::torus(major, minor, segments)
        }
        "triangles" => explicit_mesh(at, o)?,
        "obj" => {
            let Some(file) = &o.file else {
                return err(at, "`mesh = \"obj\"` needs `file`");
            };
            crate::obj::load(&dir.join(file)).map_err(|e| {
                SceneError::new(format!("{at}.file"), SceneErrorKind::Obj(Box::new(e)))
            })?
        }
        m => {
            return err(
                format!("{at}.mesh"),
                format!("`{m}` is not one of quad, plane, cube, sphere, torus, triangles, obj"),
            )
        }
    };
    if o.file.is_some() && o.mesh != "obj" {
        return err(format!("{at}.file"), "only `mesh = \"obj\"` takes a file");
    }
    mesh.validate().map_err(|e| SceneError::invalid(at, e))?;
    let t = Vec3::from(finite(
        &format!("{at}.translate"),
        o.translate.unwrap_or([0.0; 3]),
    )?);
    let r = finite(&format!("{at}.rotate"), o.rotate.unwrap_or([0.0; 3]))?.map(f32::to_radians);
    let s = Vec3::from(finite(&format!("{at}.scale"), o.scale.unwrap_or([1.0; 3]))?);
    let model = Mat4::from_translation(t)
        * Mat4::from_euler(EulerRot::ZYX, r[2], r[1], r[0])
        * Mat4::from_scale(s);
    Ok(Object {
        mesh,
        model,
        material,
        color: Vec4::from(finite(&format!("{at}.color"), o.color.unwrap_or([1.0; 4]))?),
        casts_shadow: o.casts_shadow.unwrap_or(true),
    })
}

pub(super) fn explicit_mesh(at: &str, o: &ObjectDef) -> Result<Mesh, SceneError> {
    let Some(positions) = &o.positions else {
        return err(at, "`mesh = \"triangles\"` needs `positions`");
    };
    let Some(triangles) = &o.triangles else {
        return err(at, "`mesh = \"triangles\"` needs `triangles`");
    };
    let n = positions.len();
    let positions: Vec<Vec3> = positions.iter().map(|&p| Vec3::from(p)).collect();
    // Default normals: the first triangle's geometric normal using the vertex, else +z.
    let mut normals = vec![Vec3::Z; n];
    if o.normals.is_none() {
        for t in triangles.iter().rev() {
            if t.iter().all(|&i| (i as usize) < n) {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                let g = (b - a).cross(c - a).normalize_or(Vec3::Z);
                for &i in t {
                    normals[i as usize] = g;
                }
            }
        }
    }
    Ok(Mesh {
        normals: o
            .normals
            .as_ref()
            .map_or(normals, |v| v.iter().map(|&x| Vec3::from(x)).collect()),
        tangents: o.tangents.as_ref().map_or(vec![Vec3::X; n], |v| {
            v.iter().map(|&x| Vec3::from(x)).collect()
        }),
        uvs: o.uvs.as_ref().map_or(vec![Vec2::ZERO; n], |v| {
            v.iter().map(|&x| Vec2::from(x)).collect()
        }),
        colors: o
            .colors
            .as_ref()
            .map(|v| v.iter().map(|&x| Vec4::from(x)).collect()),
        triangles: triangles.clone(),
        positions,
    })
}
