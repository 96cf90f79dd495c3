//! Files that never end: every file a scene names (the scene itself, a shader, an OBJ
//! mesh, a PNG texture) is read with a byte limit, so a path to a device such as
//! `/dev/zero`, a FIFO or a file growing under the reader is an error naming the file and
//! the limit, not an allocation as large as memory. Found while writing the scene fuzz
//! target (fuzz/README.md): before, `obj::load` checked the size the file system reports
//! (0 for a device) and then read to the end, and the scene, shader and PNG reads had no
//! limit at all.
//!
//! A limit of hundreds of megabytes still lets `/dev/zero` cost that much, so text is
//! checked as it is read (a NUL byte ends it at the first chunk) and a PNG's limit comes
//! from its header (no PNG header: refused after 33 bytes).
#![cfg(unix)]

use std::path::Path;

use texshade_pipeline::obj;
use texshade_pipeline::texture::{Filter, Format, Texture, Wrap};
use texshade_pipeline::Scene;

const ENDLESS: &str = "/dev/zero";

#[test]
fn an_endless_obj_file_is_an_error() {
    let e = obj::load(Path::new(ENDLESS)).unwrap_err().to_string();
    assert!(e.starts_with(ENDLESS) && e.contains("NUL byte"), "{e}");
}

#[test]
fn an_endless_png_file_is_an_error() {
    let e = Texture::load_png(
        Path::new(ENDLESS),
        Format::Unsigned,
        Filter::Bilinear,
        Wrap::Repeat,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains(ENDLESS) && e.contains("not a PNG file"), "{e}");
}

#[test]
fn an_endless_scene_or_shader_file_is_an_error() {
    let e = Scene::load(Path::new(ENDLESS)).unwrap_err().to_string();
    assert!(e.contains(ENDLESS) && e.contains("NUL byte"), "{e}");
    let text = format!(
        "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n\
         [materials.m]\nshader = \"{ENDLESS}\"\n"
    );
    let e = Scene::parse(&text, Path::new("."), "endless.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("materials.m.shader") && e.contains(ENDLESS) && e.contains("NUL byte"),
        "{e}"
    );
}
