//! Texture files beyond one colour PNG, through the scene format: cube maps from six
//! faces or one cross, depth maps from 16-bit grey PNGs and PFM files, the `border` wrap;
//! and each bad file a clear error naming its field and file.

use std::path::{Path, PathBuf};

use texshade_pipeline::texture::{Format, Shape, Wrap};
use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A directory of its own under the system's temporary directory, removed on drop.
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("texshade-{name}-"))
        .tempdir()
        .unwrap()
}

fn save_rgba(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 4]) {
    let img = image::RgbaImage::from_fn(w, h, |x, y| image::Rgba(f(x, y)));
    img.save(path).unwrap();
}

const CAMERA: &str = "[camera]\nkind = \"orthographic\"\neye = [0.0, 0.0, 1.0]\n\
                      target = [0.0, 0.0, 0.0]\nnear = 0.5\nfar = 1.5\n";

/// A full-screen quad looking up cube texture `sky` by the direction of set 0.
fn cube_scene(texture: &str) -> String {
    format!(
        "size = [32, 32]\n{CAMERA}[textures.sky]\n{texture}\n\
         [materials.m]\nsource = \"shader s\\n  texture sky 0\\nend\\n\"\n\
         textures = {{ sky = \"sky\" }}\n[[materials.m.coords]]\nuv = true\n\
         matrix = [[4.4, 0.0, 0.0, -2.2], [0.3, 3.6, 0.0, -1.65], [-0.2, 0.1, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]]\n\
         [[objects]]\nmesh = \"quad\"\nmaterial = \"m\"\n"
    )
}

fn parse(text: &str, dir: &Path) -> Result<Scene, String> {
    Scene::parse(text, dir, "t.toml").map_err(|e| e.to_string())
}

fn image_of(scene: &Scene, engine: EngineKind) -> Vec<[u8; 4]> {
    let opts = RenderOptions {
        size: None,
        keep_f32: false,
        engine,
    };
    render(scene, &opts).unwrap().framebuffer.rgba8
}

/// The tiles of `cross` as six face files in OpenGL's order.
fn write_faces(cross: &image::RgbaImage, dir: &Path) -> Vec<String> {
    let n = cross.width() / 4;
    let tiles = [(2, 1), (0, 1), (1, 0), (1, 2), (1, 1), (3, 1)];
    tiles
        .iter()
        .enumerate()
        .map(|(k, &(c, r))| {
            let face = image::imageops::crop_imm(cross, c * n, r * n, n, n).to_image();
            let name = format!("face{k}.png");
            face.save(dir.join(&name)).unwrap();
            name
        })
        .collect()
}

#[test]
fn six_faces_and_their_cross_give_the_same_image() {
    let dir = temp_dir("cube-faces");
    let cross = image::open(root().join("examples/textures/sky-cross.png"))
        .unwrap()
        .into_rgba8();
    let names = write_faces(&cross, dir.path());
    let list = names
        .iter()
        .map(|n| format!("\"{n}\""))
        .collect::<Vec<_>>()
        .join(", ");
    let cross_path = root().join("examples/textures/sky-cross.png");
    let a = parse(
        &cube_scene(&format!(
            "cube = {{ cross = {:?} }}",
            cross_path.display().to_string()
        )),
        dir.path(),
    )
    .unwrap();
    let b = parse(
        &cube_scene(&format!("cube = {{ faces = [{list}] }}")),
        dir.path(),
    )
    .unwrap();
    let tex = &a.materials[0].binding.textures[0];
    assert_eq!(tex.shape, Shape::Cube);
    assert_eq!((tex.width(), tex.height()), (34, 6 * 34));
    let (ia, ib) = (image_of(&a, EngineKind::Vm), image_of(&b, EngineKind::Vm));
    assert_eq!(ia, ib);
    assert_eq!(ia, image_of(&a, EngineKind::Naive));
    // The sky covers the quad: no pixel is the black of a missing lookup.
    assert!(ia.iter().all(|p| p[..3] != [0, 0, 0]));
}

#[test]
fn the_example_scene_loads_its_depth_files_with_the_border_wrap() {
    let scene = Scene::load(&root().join("examples/scenes/texture-files.toml")).unwrap();
    let texs = &scene.materials[0].binding.textures;
    let depth: Vec<_> = texs.iter().filter(|t| t.format == Format::Depth).collect();
    assert_eq!(depth.len(), 2);
    for t in &depth {
        assert_eq!(t.wrap, Wrap::Border);
        assert_eq!((t.width(), t.height()), (64, 64));
        assert_eq!(t.sample_depth([1.2, 0.5, 0.0, 1.0]), f32::INFINITY);
    }
    // The 16-bit map holds depths no 8-bit file can (0.55 + 0.3 u at texel centres).
    let d = depth
        .iter()
        .map(|t| t.sample_depth([0.99, 0.01, 0.0, 1.0]))
        .fold(f32::NAN, f32::max);
    assert!((d * 255.0 - (d * 255.0).round()).abs() > 1e-3, "{d}");
    assert_eq!(
        image_of(&scene, EngineKind::Vm),
        image_of(&scene, EngineKind::Naive)
    );
}

fn error_of(text: &str, dir: &Path) -> String {
    match parse(text, dir) {
        Ok(_) => panic!("accepted a bad scene:\n{text}"),
        Err(e) => e,
    }
}

#[test]
fn bad_cube_files_are_errors_naming_the_field_and_file() {
    let dir = temp_dir("cube-bad");
    let d = dir.path();
    for k in 0..6 {
        save_rgba(&d.join(format!("f{k}.png")), 4, 4, |_, _| [9, 9, 9, 255]);
    }
    save_rgba(&d.join("small.png"), 2, 2, |_, _| [0; 4]);
    save_rgba(&d.join("wide.png"), 4, 2, |_, _| [0; 4]);
    save_rgba(&d.join("square-cross.png"), 8, 8, |_, _| [0; 4]);
    let faces = |third: &str| {
        let mut v: Vec<String> = (0..6).map(|k| format!("\"f{k}.png\"")).collect();
        v[3] = format!("\"{third}\"");
        format!("cube = {{ faces = [{}] }}", v.join(", "))
    };
    let cases = [
        (
            faces("small.png"),
            "textures.sky.cube.faces[3]",
            "small.png",
            "one size",
        ),
        (
            faces("wide.png"),
            "textures.sky.cube.faces[3]",
            "wide.png",
            "square",
        ),
        (
            faces("none.png"),
            "textures.sky.cube.faces[3]",
            "none.png",
            "cannot read",
        ),
        (
            "cube = { faces = [\"f0.png\", \"f1.png\"] }".into(),
            "textures.sky.cube.faces",
            "six files",
            "got 2",
        ),
        (
            "cube = { cross = \"square-cross.png\" }".into(),
            "textures.sky.cube.cross",
            "square-cross.png",
            "4n x 3n",
        ),
        (
            "cube = { cross = \"f0.png\", faces = [] }".into(),
            "textures.sky.cube",
            "exactly one",
            "cross",
        ),
        (
            "cube = { cross = \"f0.png\" }\nfilter = \"trilinear\"".into(),
            "textures.sky.filter",
            "mipmaps",
            "bilinear",
        ),
        (
            "cube = { cross = \"f0.png\" }\nformat = \"depth\"".into(),
            "textures.sky.format",
            "unsigned",
            "signed",
        ),
        (
            "cube = { cross = \"f0.png\" }\nwrap = \"clamp\"".into(),
            "textures.sky.wrap",
            "only",
            "cube",
        ),
    ];
    for (texture, field, a, b) in cases {
        let e = error_of(&cube_scene(&texture), d);
        assert!(
            e.contains(field) && e.contains(a) && e.contains(b),
            "{texture}: {e}"
        );
    }
}

fn depth_scene(file: &str, wrap: &str) -> String {
    format!(
        "size = [8, 8]\n{CAMERA}[textures.d]\nfile = \"{file}\"\nformat = \"depth\"\n\
         filter = \"nearest\"\nwrap = \"{wrap}\"\n"
    )
}

#[test]
fn bad_depth_files_are_errors_naming_the_field_and_file() {
    let dir = temp_dir("depth-bad");
    let d = dir.path();
    save_rgba(&d.join("colour.png"), 2, 2, |_, _| [1, 2, 3, 255]);
    std::fs::write(d.join("rgb.pfm"), b"PF\n1 1\n-1.0\n000011112222").unwrap();
    let mut nan = b"Pf\n1 1\n-1.0\n".to_vec();
    nan.extend(f32::NAN.to_le_bytes());
    std::fs::write(d.join("nan.pfm"), nan).unwrap();
    std::fs::write(d.join("short.pfm"), b"Pf\n2 2\n-1.0\n0000").unwrap();
    std::fs::write(d.join("huge.pfm"), b"Pf\n100000 100000\n-1.0\n").unwrap();
    let cases = [
        ("colour.png", "colour image"),
        ("rgb.pfm", "three channels"),
        ("nan.pfm", "finite"),
        ("short.pfm", "data is 4 bytes"),
        ("huge.pfm", "1 to"),
    ];
    for (file, want) in cases {
        let e = error_of(&depth_scene(file, "clamp"), d);
        assert!(
            e.contains("textures.d.file") && e.contains(file) && e.contains(want),
            "{file}: {e}"
        );
    }
    // `border` is a depth texture's wrap only.
    let e = error_of(
        &format!("size = [8, 8]\n{CAMERA}[textures.c]\nfile = \"colour.png\"\nwrap = \"border\"\n"),
        d,
    );
    assert!(e.contains("textures.c.wrap") && e.contains("depth"), "{e}");
}

#[test]
fn a_grey_depth_png_of_eight_bits_reads_as_before() {
    let dir = temp_dir("depth-8");
    let img = image::GrayImage::from_fn(4, 1, |x, _| image::Luma([x as u8 * 60]));
    img.save(dir.path().join("d8.png")).unwrap();
    let text = format!(
        "{}[materials.m]\nsource = \"depth_texture d\\nshader s\\n  depth 0\\n  texture d 0\\n  le\\nend\\n\"\n\
         textures = {{ d = \"d\" }}\n[[materials.m.coords]]\nuv = true\n",
        depth_scene("d8.png", "border")
    );
    let scene = parse(&text, dir.path()).unwrap();
    let t = &scene.materials[0].binding.textures[0];
    assert_eq!(t.levels[0].texels[2], [120.0 / 255.0, 0.0, 0.0, 1.0]);
}

#[test]
fn a_scene_lists_its_cube_files_among_the_files_it_reads() {
    use texshade_pipeline::scene::SceneDocument;
    let text = "[camera]\neye = [0.0, 0.0, 1.0]\ntarget = [0.0, 0.0, 0.0]\n\
                [textures.a]\ncube = { faces = [\"0.png\", \"1.png\", \"2.png\", \"3.png\", \"4.png\", \"5.png\"] }\n\
                [textures.b]\ncube = { cross = \"x.png\" }\n\
                [textures.c]\nfile = \"d.pfm\"\nformat = \"depth\"\n";
    let doc = SceneDocument::parse(text, "t.toml").unwrap();
    let files = doc.file.files(Path::new("dir"));
    for name in ["0.png", "5.png", "x.png", "d.pfm"] {
        assert!(
            files.contains(&Path::new("dir").join(name)),
            "{name}: {files:?}"
        );
    }
}
