//! `texshade reference` and `texshade tradeoff` from outside: files, formats, exit statuses.

mod binary;
use binary::{texshade, Scratch};

#[path = "../pipeline/tests/ward_sphere/mod.rs"]
mod ward_sphere;
use ward_sphere::WardSphere;

/// A one-term Ward sphere in front of a plain quad that the reference cannot measure.
const SCENE: WardSphere = WardSphere {
    size: 16,
    segments: 12,
    params: "alpha_x=0.35,alpha_y=0.6",
    terms: 1,
    resolution: 8,
    impute: Some(0),
    extra: r#"[materials.plain]
source = "shader plain\ncolor\nend"
[[objects]]
mesh = "quad"
material = "plain"
translate = [0.0, 0.0, -2.0]
scale = [3.0, 3.0, 1.0]
"#,
};

fn scene_file(dir: &std::path::Path) -> String {
    let p = dir.join("scene.toml");
    std::fs::write(&p, SCENE.toml()).unwrap();
    p.display().to_string()
}

#[test]
fn reference_measures_an_engine_and_writes_its_images() {
    let tmp = Scratch::new();
    let dir = tmp.subdir("reference");
    let scene = scene_file(&dir);
    let file = |n: &str| dir.join(n).display().to_string();
    let o = texshade(&[
        "reference",
        &scene,
        "-o",
        &file("ref.png"),
        "--engine",
        "vm",
        "--render",
        &file("vm.png"),
        "--error-map",
        &file("err.png"),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let m = &j["metrics"];
    assert!(m["pixels"].as_u64().unwrap() > 20);
    assert!(m["unmeasured_pixels"].as_u64().unwrap() > 0, "{j}");
    assert!(m["rmse"].as_f64().unwrap() < 0.2 && m["psnr"].as_f64().unwrap() > 10.0);
    assert_eq!(j["unmeasured"][0][0], "plain");
    for f in ["ref.png", "vm.png", "err.png"] {
        let bytes = std::fs::read(dir.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
    }
    // The reference against its own 8-bit PNG: only the quantisation, half a step.
    let o = texshade(&[
        "reference",
        &scene,
        "-o",
        &file("ref2.png"),
        "--against",
        &file("ref.png"),
        "--json",
    ]);
    assert!(o.status.success());
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let max = j["metrics"]["max"].as_f64().unwrap();
    assert!(max > 0.0 && max <= 0.5 / 255.0 + 1e-6, "{max}");
    assert_eq!(j["metrics"]["psnr_infinite"], false);
    // Bad input: exit 1; bad usage: exit 2; nothing written.
    let o = texshade(&["reference", "/nonexistent/scene.toml", "-o", &file("x.png")]);
    assert_eq!(o.status.code(), Some(1));
    let o = texshade(&["reference", &scene, "--error-map", &file("y.png")]);
    assert_eq!(o.status.code(), Some(2));
    let o = texshade(&[
        "reference",
        &scene,
        "--against",
        &file("vm.png"),
        "--size",
        "8x8",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!dir.join("x.png").exists() && !dir.join("y.png").exists());
}

#[test]
fn quick_tradeoff_writes_table_and_chart() {
    let tmp = Scratch::new();
    let dir = tmp.subdir("tradeoff");
    let scene = scene_file(&dir);
    let out = dir.join("out").display().to_string();
    let o = texshade(&["tradeoff", &scene, "--quick", "--out-dir", &out]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dir.join("out/tradeoff.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert!(rows[0].starts_with("label,engine,terms,resolution,format,sampler,ms_per_frame"));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/tradeoff.json")).unwrap())
            .unwrap();
    let points = j["points"].as_array().unwrap();
    let refused = j["refused"].as_array().unwrap();
    assert_eq!(points.len() + refused.len(), 4);
    assert!(points.iter().any(|p| p["sampler"] == "unorm8"));
    assert_eq!(rows.len(), points.len() + 1);
    assert!(points.iter().any(|p| p["pareto"] == true));
    for p in points {
        assert!(p["ms_per_frame"].as_f64().unwrap() > 0.0);
        assert!(p["metrics"]["rmse"].as_f64().unwrap().is_finite());
    }
    let png = std::fs::read(dir.join("out/tradeoff.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let svg = std::fs::read_to_string(dir.join("out/tradeoff.svg")).unwrap();
    assert!(svg.contains("<svg"));
    let o = texshade(&["tradeoff", &scene, "--quick", "--frames", "0"]);
    assert_eq!(o.status.code(), Some(2));
}
