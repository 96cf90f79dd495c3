//! `texshade compile` shows an automatic split into passes, and `texshade eval` of the
//! split shader agrees between the naive interpreter and the VM (compiler/src/split.rs).

mod binary;
use binary::{stdout, texshade};

const SHADER: &str = "tests/shaders/stress-twice.tsh";

#[test]
fn compile_shows_the_passes_and_what_they_carry() {
    let o = texshade(&["compile", SHADER]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = stdout(&o);
    assert!(text.starts_with("split into 2 passes"), "{text}");
    assert!(text.contains("`twice.pass1`"), "{text}");
    assert!(text.contains("as coordinate sets 8..="), "{text}");
    assert!(
        text.contains("== stage 2 of 2: `twice` (output stage)"),
        "{text}"
    );

    let o = texshade(&["compile", SHADER, "--emit", "json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["passes"], 2);
    assert_eq!(v["stages"].as_array().map(Vec::len), Some(2));
    let carried = &v["carried"][0];
    assert_eq!(carried["from"], "twice.pass1");
    assert_eq!(carried["to"], "twice");
    assert!(carried["count"].as_u64().unwrap() >= 1);
}

#[test]
fn eval_of_the_split_shader_agrees_between_naive_and_vm() {
    let values: Vec<String> = (0..20)
        .map(|i| {
            let x = (i as f32 * 0.37).sin();
            format!("s{i}={x},{},{},{}", -x * 0.5, 0.9 - x * x, 0.25)
        })
        .collect();
    let mut outs = Vec::new();
    for engine in ["naive", "vm"] {
        let mut args = vec!["eval", SHADER, "--engine", engine, "--json"];
        for v in &values {
            args.push("--texture");
            args.push(v);
        }
        let o = texshade(&args);
        assert!(
            o.status.success(),
            "{engine}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        outs.push(stdout(&o));
    }
    assert_eq!(outs[0], outs[1]);
    assert!(outs[0].contains("rgba"), "{}", outs[0]);
}
