//! `reference` and `tradeoff` on a scene with nothing to measure (no material drawn has an
//! exact model): an RMSE over no pixel is not 0 and its PSNR is not infinite.

mod binary;
use binary::{stderr, stdout, texshade, Scratch};

#[test]
fn reference_refuses_a_scene_with_nothing_measurable() {
    let tmp = Scratch::new();
    let out = tmp.file("unmeasured.png");
    let o = texshade(&[
        "reference",
        "examples/scenes/peer-fig2.toml",
        "--size",
        "16x16",
        "--engine",
        "vm",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("nothing was measured"), "{err}");
    assert!(err.contains("material `fig2`"), "{err}");
    assert!(!stdout(&o).contains("psnr"), "{}", stdout(&o));
    assert!(!out.exists(), "no reference image is written");
}

#[test]
fn tradeoff_times_unmeasured_points_and_leaves_them_off_the_chart() {
    let tmp = Scratch::new();
    let dir = tmp.file("tradeoff");
    let o = texshade(&[
        "tradeoff",
        "examples/scenes/peer-fig2.toml",
        "--quick",
        "--out-dir",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("have no measured error"),
        "{}",
        stdout(&o)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("tradeoff.json")).unwrap()).unwrap();
    let points = json["points"].as_array().unwrap();
    assert!(!points.is_empty());
    for p in points {
        assert!(p["metrics"].is_null(), "{p}");
        assert_eq!(p["pareto"], false, "{p}");
        assert!(p["ms_per_frame"].as_f64().unwrap() > 0.0);
    }
    let csv = std::fs::read_to_string(dir.join("tradeoff.csv")).unwrap();
    assert!(
        csv.lines().skip(1).all(|row| row.contains(",,,0,")),
        "{csv}"
    );
}
