//! OBJ meshes in scenes end to end: examples/scenes/obj.toml (an OBJ with positions and
//! uvs only, so normals and tangents are generated) renders without NaN, the same with
//! the naive and the VM engine, and bad OBJ objects give errors naming the field and file.

use std::path::PathBuf;

use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_obj_scene_renders_with_generated_tangents() {
    let scene = Scene::load(&root().join("examples/scenes/obj.toml")).expect("loads");
    let mesh = &scene.objects[0].mesh;
    assert!(mesh.triangles.len() > 100);
    for (n, t) in mesh.normals.iter().zip(&mesh.tangents) {
        assert!((n.length() - 1.0).abs() < 1e-4 && (t.length() - 1.0).abs() < 1e-4);
        assert!(n.dot(*t).abs() < 1e-4);
    }
    let image = |engine| {
        let opts = RenderOptions {
            size: Some((48, 48)),
            engine,
            keep_f32: true,
        };
        render(&scene, &opts).expect("renders")
    };
    let (naive, vm) = (image(EngineKind::Naive), image(EngineKind::Vm));
    assert!(naive.stats.fragments > 200);
    assert_eq!(naive.framebuffer.rgba8, vm.framebuffer.rgba8);
    let f = naive.framebuffer.rgba32f.as_ref().unwrap();
    assert!(f.iter().flatten().all(|c| c.is_finite()));
}

fn scene_error(object: &str, obj_text: Option<&str>) -> String {
    let dir = tempfile::tempdir().unwrap();
    if let Some(text) = obj_text {
        std::fs::write(dir.path().join("m.obj"), text).unwrap();
    }
    let text = format!(
        "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n\
         [materials.m]\nsource = \"shader s\\n  color\\nend\\n\"\n\
         [[objects]]\nmaterial = \"m\"\n{object}"
    );
    match Scene::parse(&text, dir.path(), "bad.toml") {
        Ok(_) => panic!("accepted {object:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_obj_objects_give_clear_errors() {
    let e = scene_error("mesh = \"obj\"\n", None);
    assert!(
        e.contains("objects[0]") && e.contains("needs `file`"),
        "{e}"
    );
    let e = scene_error("mesh = \"obj\"\nfile = \"m.obj\"\n", None);
    assert!(
        e.contains("objects[0].file") && e.contains("m.obj: cannot read"),
        "{e}"
    );
    let e = scene_error(
        "mesh = \"obj\"\nfile = \"m.obj\"\n",
        Some("v 0 0 0\nf 1 2 3\n"),
    );
    assert!(e.contains("m.obj: not a valid OBJ"), "{e}");
    let e = scene_error("mesh = \"obj\"\nfile = \"m.obj\"\n", Some("# nothing\n"));
    assert!(e.contains("m.obj: no triangles"), "{e}");
    let e = scene_error("mesh = \"cube\"\nfile = \"m.obj\"\n", Some("# nothing\n"));
    assert!(
        e.contains("objects[0].file") && e.contains("only `mesh = \"obj\"`"),
        "{e}"
    );
}
