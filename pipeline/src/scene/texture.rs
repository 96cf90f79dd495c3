//! `[textures.NAME]`: a PNG file, a procedural texture or an environment map, built
//! into a [`Texture`] when the scene is resolved.

use std::path::{Path, PathBuf};

use super::file::{CubeDef, EnvironmentDef, TextureDef};
use super::{choice, err, finite, SceneError, SceneErrorKind};
use crate::texture::TextureError;

fn texture_error(field: impl Into<String>, e: TextureError) -> SceneError {
    SceneError::new(field, SceneErrorKind::Texture(e))
}
use crate::envmap::{EnvLayout, EnvSpec, Sky, MAX_ENV_SIZE, SKY_NAMES};
use crate::texture::files::{self, Rgba8Image, FACE_NAMES};
use crate::texture::{Filter, Format, Procedural, Texture, Wrap};

pub(super) fn resolve_texture(at: &str, t: &TextureDef, dir: &Path) -> Result<Texture, SceneError> {
    let format = choice(
        &format!("{at}.format"),
        t.format.as_deref(),
        Format::Unsigned,
        &[
            ("unsigned", Format::Unsigned),
            ("signed", Format::Signed),
            ("float", Format::Float),
            ("depth", Format::Depth),
            ("stencil", Format::Stencil),
        ],
    )?;
    let filter = choice(
        &format!("{at}.filter"),
        t.filter.as_deref(),
        Filter::Bilinear,
        &[
            ("nearest", Filter::Nearest),
            ("bilinear", Filter::Bilinear),
            ("trilinear", Filter::Trilinear),
        ],
    )?;
    let wrap = choice(
        &format!("{at}.wrap"),
        t.wrap.as_deref(),
        Wrap::Repeat,
        &[
            ("repeat", Wrap::Repeat),
            ("clamp", Wrap::Clamp),
            ("border", Wrap::Border),
        ],
    )?;
    if wrap == Wrap::Border && format != Format::Depth {
        return err(
            format!("{at}.wrap"),
            "`border` is for depth textures (a lookup outside [0, 1]^2 reads +inf: lit); a colour texture takes `repeat` or `clamp`",
        );
    }
    if let Some(env) = &t.environment {
        return resolve_environment(at, t, env, filter);
    }
    if let Some(cube) = &t.cube {
        return resolve_cube(at, t, cube, dir, format, filter);
    }
    match (&t.file, &t.procedural) {
        (Some(file), None) => {
            refuse_fields(
                at,
                &[
                    ("size", t.size.is_some()),
                    ("cells", t.cells.is_some()),
                    ("colors", t.colors.is_some()),
                    ("amplitude", t.amplitude.is_some()),
                ],
                "only procedural textures take this field",
            )?;
            let path: PathBuf = dir.join(file);
            let loaded = if format == Format::Depth {
                files::load_depth(&path, filter, wrap)
            } else {
                Texture::load_png(&path, format, filter, wrap)
            };
            loaded.map_err(|e| texture_error(format!("{at}.file"), e))
        }
        (None, Some(kind)) => {
            let [w, h] = t.size.unwrap_or([256, 256]);
            let colors = t
                .colors
                .clone()
                .unwrap_or_else(|| vec![[0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0]]);
            for (i, c) in colors.iter().enumerate() {
                finite(&format!("{at}.colors[{i}]"), *c)?;
            }
            let two = |colors: &[[f32; 4]]| -> Result<[[f32; 4]; 2], SceneError> {
                match colors {
                    [a, b] => Ok([*a, *b]),
                    _ => err(
                        format!("{at}.colors"),
                        format!("needs two colours, got {}", colors.len()),
                    ),
                }
            };
            let p = match kind.as_str() {
                "checker" => Procedural::Checker {
                    cells: t.cells.unwrap_or(8),
                    colors: two(&colors)?,
                },
                "gradient" => Procedural::Gradient {
                    colors: two(&colors)?,
                },
                "solid" => Procedural::Solid {
                    color: *colors.first().unwrap_or(&[1.0; 4]),
                },
                "bumps" => {
                    let amplitude = t.amplitude.unwrap_or(0.25);
                    if !(amplitude.is_finite() && (0.0..=1.0).contains(&amplitude)) {
                        return err(
                            format!("{at}.amplitude"),
                            format!("{amplitude} is not in [0, 1]"),
                        );
                    }
                    Procedural::Bumps {
                        cells: t.cells.unwrap_or(8),
                        amplitude,
                    }
                }
                k => {
                    return err(
                        format!("{at}.procedural"),
                        format!("`{k}` is not one of checker, gradient, solid, bumps"),
                    )
                }
            };
            if t.amplitude.is_some() && kind != "bumps" {
                return err(
                    format!("{at}.amplitude"),
                    "only `procedural = \"bumps\"` takes an amplitude",
                );
            }
            let texels = p
                .texels(w, h, format)
                .map_err(|e| texture_error(format!("{at}.size"), e))?;
            Texture::new(w, h, texels, format, filter, wrap).map_err(|e| texture_error(at, e))
        }
        _ => err(
            at,
            "give exactly one of `file`, `procedural`, `environment` and `cube`",
        ),
    }
}

/// `cube = { faces = [..6..] }` or `cube = { cross = ".." }`: a cube map from PNG files
/// ([`files`]), `unsigned` or `signed`, `nearest` or `bilinear`.
fn resolve_cube(
    at: &str,
    t: &TextureDef,
    cube: &CubeDef,
    dir: &Path,
    format: Format,
    filter: Filter,
) -> Result<Texture, SceneError> {
    refuse_fields(
        at,
        &[
            ("file", t.file.is_some()),
            ("procedural", t.procedural.is_some()),
            ("size", t.size.is_some()),
            ("cells", t.cells.is_some()),
            ("colors", t.colors.is_some()),
            ("wrap", t.wrap.is_some()),
            ("amplitude", t.amplitude.is_some()),
        ],
        "a cube map takes only `cube`, `format` and `filter`",
    )?;
    if !matches!(format, Format::Unsigned | Format::Signed) {
        return err(
            format!("{at}.format"),
            "a cube map from image files is `unsigned` or `signed`",
        );
    }
    if filter == Filter::Trilinear {
        return err(
            format!("{at}.filter"),
            "a cube map has no mipmaps: `nearest` or `bilinear`",
        );
    }
    let read = |field: &str, file: &str| -> Result<Rgba8Image, SceneError> {
        files::read_rgba8(&dir.join(file)).map_err(|e| texture_error(field, e))
    };
    let path_of = |k: usize| match (&cube.faces, &cube.cross) {
        (Some(names), _) => names.get(k).map(|n| dir.join(n)),
        (None, cross) => cross.as_ref().map(|n| dir.join(n)),
    };
    let (faces, field_of): ([Rgba8Image; 6], Box<dyn Fn(usize) -> String>) =
        match (&cube.faces, &cube.cross) {
            (Some(names), None) => {
                let Ok(names) = <&[String; 6]>::try_from(names.as_slice()) else {
                    return err(
                        format!("{at}.cube.faces"),
                        format!(
                            "needs six files ({}), got {}",
                            FACE_NAMES.join(", "),
                            names.len()
                        ),
                    );
                };
                let mut faces = Vec::with_capacity(6);
                for (k, name) in names.iter().enumerate() {
                    faces.push(read(&format!("{at}.cube.faces[{k}]"), name)?);
                }
                let Ok(faces) = <[Rgba8Image; 6]>::try_from(faces) else {
                    return err(format!("{at}.cube.faces"), "needs six files");
                };
                let at = at.to_string();
                (faces, Box::new(move |k| format!("{at}.cube.faces[{k}]")))
            }
            (None, Some(name)) => {
                let field = format!("{at}.cube.cross");
                let cross = read(&field, name)?;
                let faces = files::faces_of_cross(&cross).map_err(|e| match path_of(0) {
                    Some(p) => texture_error(&field, files::in_file(&p, e)),
                    None => texture_error(&field, e),
                })?;
                (faces, Box::new(move |_| field.clone()))
            }
            _ => {
                return err(
                    format!("{at}.cube"),
                    "give exactly one of `faces` (six files) and `cross` (one file)",
                )
            }
        };
    files::cube_from_faces(&faces, format, filter).map_err(|e| {
        let field = e.face.map_or_else(|| format!("{at}.cube"), &field_of);
        let error = match e.face.and_then(path_of) {
            Some(p) => files::in_file(&p, e.error),
            None => e.error,
        };
        texture_error(field, error)
    })
}

pub(super) fn resolve_environment(
    at: &str,
    t: &TextureDef,
    env: &EnvironmentDef,
    filter: Filter,
) -> Result<Texture, SceneError> {
    refuse_fields(
        at,
        &[
            ("file", t.file.is_some()),
            ("procedural", t.procedural.is_some()),
            ("size", t.size.is_some()),
            ("cells", t.cells.is_some()),
            ("colors", t.colors.is_some()),
            ("format", t.format.is_some()),
            ("wrap", t.wrap.is_some()),
            ("amplitude", t.amplitude.is_some()),
            ("cube", t.cube.is_some()),
        ],
        "an environment texture takes only `environment` and `filter`",
    )?;
    let sky_name = env.sky.as_deref().unwrap_or("day");
    let Some(sky) = Sky::named(sky_name) else {
        return err(
            format!("{at}.environment.sky"),
            format!("`{sky_name}` is not one of {}", SKY_NAMES.join(", ")),
        );
    };
    let layout = choice(
        &format!("{at}.environment.layout"),
        Some(env.layout.as_str()),
        EnvLayout::Cube,
        &[
            ("cube", EnvLayout::Cube),
            ("dual-paraboloid", EnvLayout::DualParaboloid),
            ("paraboloid-front", EnvLayout::ParaboloidFront),
            ("paraboloid-back", EnvLayout::ParaboloidBack),
        ],
    )?;
    let size = env.size.unwrap_or(64);
    if size == 0 || size > MAX_ENV_SIZE {
        return err(
            format!("{at}.environment.size"),
            format!("{size} is not a face side from 1 to {MAX_ENV_SIZE}"),
        );
    }
    if let Some(e) = env.exponent {
        if !(e.is_finite() && (0.0..=1e6).contains(&e)) {
            return err(
                format!("{at}.environment.exponent"),
                format!("{e} is not a Phong exponent from 0 to 1e6"),
            );
        }
    }
    EnvSpec {
        sky,
        layout,
        size,
        exponent: env.exponent,
        filter,
    }
    .build()
    .map_err(|e| texture_error(format!("{at}.environment"), e))
}

/// The first field of `fields` (name, whether the table sets it) that is set, as an error at
/// `at.NAME` saying `why`: the fields a texture of one kind does not take.
fn refuse_fields(at: &str, fields: &[(&str, bool)], why: &str) -> Result<(), SceneError> {
    match fields.iter().find(|(_, set)| *set) {
        Some((field, _)) => err(format!("{at}.{field}"), why),
        None => Ok(()),
    }
}
