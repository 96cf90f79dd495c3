//! `[camera]`: the view as written, checked into a [`CameraSpec`].

use glam::Vec3;

use super::file::CameraDef;
use super::{err, finite, SceneError};
use crate::vertex::Camera;

/// The camera as written; the aspect ratio comes from the framebuffer at render time.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSpec {
    pub orthographic: bool,
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub fov_y: f32,
    pub height: f32,
    pub near: f32,
    pub far: f32,
}

impl CameraSpec {
    pub fn camera(&self, aspect: f32) -> Camera {
        if self.orthographic {
            Camera::orthographic(
                self.eye,
                self.target,
                self.up,
                self.height,
                aspect,
                self.near,
                self.far,
            )
        } else {
            Camera::perspective(
                self.eye,
                self.target,
                self.up,
                self.fov_y,
                aspect,
                self.near,
                self.far,
            )
        }
    }
}

pub(super) fn resolve_camera(c: &CameraDef) -> Result<CameraSpec, SceneError> {
    let orthographic = match c.kind.as_deref().unwrap_or("perspective") {
        "perspective" => false,
        "orthographic" => true,
        k => {
            return err(
                "camera.kind",
                format!("`{k}` is not a camera kind (perspective, orthographic)"),
            )
        }
    };
    let eye = Vec3::from(finite("camera.eye", c.eye)?);
    let target = Vec3::from(finite("camera.target", c.target)?);
    let up = Vec3::from(finite("camera.up", c.up.unwrap_or([0.0, 1.0, 0.0]))?);
    let forward = target - eye;
    if forward.length_squared() == 0.0 {
        return err("camera.target", "must differ from camera.eye");
    }
    if forward.cross(up).length_squared() < 1e-12 {
        return err("camera.up", "must not be parallel to the view direction");
    }
    let fov_y = c.fov_y.unwrap_or(45.0);
    if !(fov_y > 0.0 && fov_y < 180.0) {
        return err(
            "camera.fov_y",
            format!("{fov_y} is not in (0, 180) degrees"),
        );
    }
    let height = c.height.unwrap_or(2.0);
    if !(height > 0.0 && height.is_finite()) {
        return err("camera.height", format!("{height} must be positive"));
    }
    let (near, far) = (c.near.unwrap_or(0.1), c.far.unwrap_or(100.0));
    let near_ok = if orthographic {
        near.is_finite()
    } else {
        near > 0.0
    };
    if !near_ok || !far.is_finite() || far <= near {
        return err(
            "camera.near",
            format!("near {near} and far {far} need 0 < near < far (orthographic: near < far)"),
        );
    }
    Ok(CameraSpec {
        orthographic,
        eye,
        target,
        up,
        fov_y,
        height,
        near,
        far,
    })
}
