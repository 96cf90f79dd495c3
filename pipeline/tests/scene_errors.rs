//! Scene errors as values: the field, its place in the file, the shader's diagnostics
//! kept structured, and a sweep's variation made on the parsed fields.

use std::path::Path;

use texshade_pipeline::brdf::material::{Override, TextureFormat};
use texshade_pipeline::scene::{SceneDocument, SceneErrorKind};
use texshade_pipeline::Scene;

const HEAD: &str = "size = [8, 8]\n\
                    [camera]\n\
                    eye = [0.0, 0.0, 3.0]\n\
                    target = [0.0, 0.0, 0.0]\n\
                    [[lights]]\n\
                    position = [2.0, 2.0, 2.0]\n\
                    color = [1.0, 1.0, 1.0, 1.0]\n";

fn scene(material: &str) -> String {
    format!(
        "{HEAD}[materials.gold]\n{material}\n[[objects]]\nmesh = \"sphere\"\nmaterial = \"gold\"\n"
    )
}

fn error(text: &str) -> texshade_pipeline::SceneError {
    match Scene::parse(text, Path::new("."), "gold.toml") {
        Ok(_) => panic!("accepted {text}"),
        Err(e) => e,
    }
}

#[test]
fn a_bad_value_names_its_field_line_and_column_and_shows_the_line() {
    let line = "brdf = { model = \"ward\", terms = 3, resolution = 8, use_terms = 0 }";
    let e = error(&scene(line));
    assert_eq!(e.field, "materials.gold.brdf.use_terms");
    assert!(matches!(e.kind, SceneErrorKind::Brdf(_)), "{e:?}");
    let at = e.location.as_ref().expect("located");
    // Line 9 of the file, the `0` after `use_terms = `.
    let column = line.find("= 0").unwrap() + 3;
    assert_eq!((at.line, at.column), (9, column));
    assert_eq!(at.found, e.field);
    assert_eq!(
        e.to_string(),
        format!(
            "gold.toml:9:{column}: materials.gold.brdf.use_terms: \
             0 is outside 1..=3 (the fitted terms)"
        )
    );
    let rendered = e.render();
    let lines: Vec<&str> = rendered.lines().collect();
    assert_eq!(
        lines[0],
        "error: materials.gold.brdf.use_terms: 0 is outside 1..=3 (the fitted terms)"
    );
    assert_eq!(lines[1], format!("  --> gold.toml:9:{column}"));
    assert_eq!(lines[3], format!("9 | {line}"));
    assert_eq!(lines[4], format!("  | {}^ here", " ".repeat(column - 1)));
}

#[test]
fn a_value_of_the_wrong_type_is_located_and_named_by_its_span() {
    let e = error(&scene("brdf = { model = \"ward\", terms = \"three\" }"));
    assert!(matches!(e.kind, SceneErrorKind::Toml(_)), "{e:?}");
    assert_eq!(e.field, "materials.gold.brdf.terms");
    let at = e.location.as_ref().expect("located");
    assert_eq!((at.line, at.column), (9, 34));
    assert!(e.render().contains("^^^^^^^ here"), "{}", e.render());
}

#[test]
fn a_field_the_file_leaves_out_points_at_the_table_that_would_hold_it() {
    let e = error(&scene(
        "source = \"shader s\\n  texture t 0\\nend\\n\"\ntextures = { t = \"none\" }",
    ));
    assert_eq!(e.field, "materials.gold.textures.t");
    let e = error(&scene("source = \"shader s\\n  texture t 0\\nend\\n\""));
    assert_eq!(e.field, "materials.gold.textures");
    let at = e.location.as_ref().expect("located");
    assert_eq!(at.found, "materials.gold");
    assert_eq!(
        (at.line, at.column),
        (8, 12),
        "the `gold` of `[materials.gold]`"
    );
    assert!(
        e.render().contains("^^^^ in `materials.gold`"),
        "{}",
        e.render()
    );
}

#[test]
fn a_shader_that_does_not_compile_keeps_its_diagnostics() {
    let e = error(&scene("source = \"shader s\\n  colour\\nend\\n\""));
    assert_eq!(e.field, "materials.gold.source");
    let SceneErrorKind::Shader(s) = &e.kind else {
        panic!("{e:?}");
    };
    assert_eq!(s.name, "materials.gold.source");
    assert_eq!(s.diagnostics.len(), 1);
    let d = &s.diagnostics[0];
    assert_eq!(d.message, "unknown instruction `colour`");
    let start = d.span.start as usize;
    assert_eq!(&s.text[start..d.span.end as usize], "colour");
    assert_eq!(texshade_compiler::front::line_col(&s.text, start), (2, 3));
    let at = e.location.as_ref().expect("located");
    assert_eq!((at.line, at.column), (9, 10));
    let rendered = e.render();
    assert!(
        rendered.starts_with(
            "error: materials.gold.source: the shader has errors\n  --> gold.toml:9:10\n"
        ),
        "{rendered}"
    );
    assert!(
        rendered.contains("error: unknown instruction `colour`\n  --> materials.gold.source:2:3\n"),
        "{rendered}"
    );
}

#[test]
fn a_sweep_overrides_fields_of_the_parsed_scene() {
    let text = scene("brdf = { model = \"ward\", terms = 2, resolution = 8, impute = 1 }");
    let mut doc = SceneDocument::parse(&text, "gold.toml").unwrap();
    assert!(doc.file.has_brdf());
    doc.file.override_brdf(&Override {
        terms: Some(3),
        use_terms: Some(1),
        resolution: None,
        format: Some(TextureFormat::Float),
    });
    let def = doc.file.materials["gold"].brdf.as_ref().unwrap();
    assert_eq!(
        (
            def.terms,
            def.use_terms,
            def.resolution,
            def.texture_format.as_deref()
        ),
        (Some(3), Some(1), Some(8), Some("float"))
    );
    // The text is the file's, unchanged; the resolved scene follows the fields.
    assert_eq!(&*doc.text, text);
    let scene = Scene::from_document(&doc, Path::new(".")).unwrap();
    let fit = &scene.materials[0].brdf_fits[0];
    assert_eq!((fit.terms, fit.format), (1, TextureFormat::Float));
    // An overridden value that is wrong points at the field the file writes.
    doc.file.override_brdf(&Override {
        use_terms: Some(4),
        ..Override::default()
    });
    let e = Scene::from_document(&doc, Path::new(".")).unwrap_err();
    assert_eq!(e.field, "materials.gold.brdf.use_terms");
    assert_eq!(e.location.unwrap().found, "materials.gold.brdf");
}
