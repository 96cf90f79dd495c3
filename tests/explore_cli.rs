//! `texshade explore`: the table's shape in CSV and JSON, the Pareto marking, the chart
//! files, shaders that do not fit and machines that are none reported without failing,
//! and the usage and file errors (exit 2 and 1).

mod binary;
use binary::{stderr, stdout, texshade, Scratch};

const COLUMNS: usize = 19;

fn rows(csv: &str) -> Vec<Vec<String>> {
    csv.lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

#[test]
fn a_sweep_writes_one_row_per_machine_with_the_front_marked() {
    let o = texshade(&[
        "explore",
        "tests/shaders/fig2.tsh",
        "tests/shaders/eq7.tsh",
        "--slots",
        "2,4",
        "--ports",
        "1..2",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stderr(&o), "", "--quiet prints nothing");
    let t = rows(&stdout(&o));
    assert_eq!(t.len(), 5, "a header and 4 machines: {t:?}");
    assert!(t.iter().all(|r| r.len() == COLUMNS), "{t:?}");
    let h = &t[0];
    let (slots, ports) = (column(h, "issue_slots"), column(h, "read_ports"));
    let combos: Vec<(&str, &str)> = t[1..]
        .iter()
        .map(|r| (r[slots].as_str(), r[ports].as_str()))
        .collect();
    assert_eq!(combos, [("2", "1"), ("2", "2"), ("4", "1"), ("4", "2")]);
    let (fit, fpc, cost, pareto, binding) = (
        column(h, "fit"),
        column(h, "fragments_per_cycle"),
        column(h, "cost"),
        column(h, "pareto"),
        column(h, "binding"),
    );
    let mut points = Vec::new();
    for r in &t[1..] {
        assert_eq!(r[fit], "2", "{r:?}");
        assert!(!r[binding].is_empty(), "{r:?}");
        let f: f64 = r[fpc].parse().unwrap();
        let c: f64 = r[cost].parse().unwrap();
        assert!(f > 0.0 && f <= 64.0 && c > 0.0, "{r:?}");
        points.push((c, f, r[pareto] == "true"));
    }
    // The front: exactly the points no other is at least as good as in both, better in one.
    for &(c, f, on) in &points {
        let beaten = points
            .iter()
            .any(|&(c2, f2, _)| c2 <= c && f2 >= f && (c2 < c || f2 > f));
        assert_eq!(on, !beaten, "{points:?}");
    }
    assert!(points.iter().any(|p| p.2));
    // Two slots cost less than four.
    assert!(points[0].0 < points[2].0);
}

#[test]
fn json_table_and_charts() {
    let tmp = Scratch::new();
    let (json, png, svg) = (tmp.file("t.json"), tmp.file("c.png"), tmp.file("c.svg"));
    let o = texshade(&[
        "explore",
        "tests/shaders/fig2.tsh",
        "--input-bus",
        "1,2",
        "--latency-mul",
        "1,2",
        "--table",
        json.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("4 machines x 1 shaders"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("front:"), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["shaders"], serde_json::json!(["fig2"]));
    assert_eq!(v["cost_model"]["slot"], 64.0);
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 4);
    for p in points {
        assert_eq!(p["results"][0]["shader"], "fig2");
        assert!(p["results"][0]["cycles"].as_u64().unwrap() > 0);
        assert!(p["fragments_per_cycle"].as_f64().unwrap() > 0.0);
    }
    // The latency factor: the latencies change, the cost does not.
    assert_eq!(points[0]["latency_mul"], 1);
    assert_eq!(points[1]["latency_mul"], 2);
    assert_eq!(points[0]["cost"], points[1]["cost"]);
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));

    let o = texshade(&[
        "explore",
        "tests/shaders/fig2.tsh",
        "--slots",
        "4",
        "-o",
        svg.to_str().unwrap(),
        "--table",
        tmp.file("t.csv").to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    assert_eq!(stdout(&o), "", "the table went to its file");
}

#[test]
fn shaders_that_do_not_fit_and_machines_that_are_none_are_reported() {
    let tmp = Scratch::new();
    let json = tmp.file("fit.json");
    let o = texshade(&[
        "explore",
        "tests/shaders/fig2.tsh",
        "tests/shaders/stress-live.tsh",
        "--banks",
        "1,16",
        "--registers",
        "2,32",
        "--table",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("refused machine pe4 s4 b16x32") && err.contains("512"),
        "{err}"
    );
    assert!(err.contains("does not fit"), "{err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["refused"].as_array().unwrap().len(), 1);
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    // One bank of two registers fits nothing.
    let tiny = &points[0];
    assert_eq!(tiny["register_banks"], 1);
    assert_eq!(tiny["fit"], 0);
    assert!(tiny["fragments_per_cycle"].is_null());
    assert_eq!(tiny["pareto"], false);
    assert!(tiny["results"][0]["reason"].as_str().unwrap().len() > 10);
}

#[test]
fn a_sweep_file_gives_axes_shaders_and_weights_and_the_command_line_wins() {
    let tmp = Scratch::new();
    let dir = tmp.file("sweepdir");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy("tests/shaders/fig2.tsh", dir.join("f.tsh")).unwrap();
    let sweep = dir.join("s.toml");
    std::fs::write(
        &sweep,
        "shaders = [\"f.tsh\"]\n[sweep]\nissue_slots = [2, 4, 8]\nread_ports = \"1..2\"\n\
         [cost]\nslot = 10\n",
    )
    .unwrap();
    let o = texshade(&["explore", "--sweep", sweep.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = rows(&stdout(&o));
    assert_eq!(t.len(), 7, "{t:?}");
    // 4 x (2 x 10 + 64 x 2) + 2 x 64 for 2 slots, one read port.
    assert_eq!(t[1][column(&t[0], "cost")], "720");
    let o = texshade(&[
        "explore",
        "--sweep",
        sweep.to_str().unwrap(),
        "--slots",
        "4",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        rows(&stdout(&o)).len(),
        3,
        "--slots replaces the file's axis"
    );
}

#[test]
fn bad_ranges_and_names_are_usage_errors() {
    for (args, want) in [
        (
            vec!["--slots", "0"],
            "--slots: 0 is out of range (must be 1..=64)",
        ),
        (
            vec!["--banks", "8..4"],
            "--banks: the range `8..4` is empty",
        ),
        (vec!["--ports", "x"], "--ports: `x` is not a whole number"),
        (
            vec!["--registers", "1..128", "--slots", "1..64"],
            "more than 4096",
        ),
        (vec!["--table", "t.txt"], "must end in .csv or .json"),
        (vec!["-o", "c.jpg"], "must end in .png or .svg"),
        (vec!["--table", "-", "-o", "-"], "two outputs are the same"),
    ] {
        let mut a = vec!["explore", "tests/shaders/fig2.tsh"];
        a.extend(&args);
        let o = texshade(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn bad_files_are_errors() {
    let tmp = Scratch::new();
    let sweep = tmp.file("bad.toml");
    std::fs::write(&sweep, "[sweep]\nissue_slot = [2]\n").unwrap();
    let o = texshade(&["explore", "--sweep", sweep.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("issue_slot"), "{}", stderr(&o));
    std::fs::write(&sweep, "[sweep]\nissue_slots = \"2..99\"\n").unwrap();
    let o = texshade(&[
        "explore",
        "tests/shaders/fig2.tsh",
        "--sweep",
        sweep.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`issue_slots`: 99 is out of range"),
        "{}",
        stderr(&o)
    );
    let o = texshade(&["explore", "tests/shaders/no-such.tsh"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("no-such.tsh"), "{}", stderr(&o));
    // Every machine refused: nothing to explore.
    let o = texshade(&[
        "explore",
        "tests/shaders/fig2.tsh",
        "--banks",
        "16",
        "--registers",
        "32",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("no machine"), "{}", stderr(&o));
}
