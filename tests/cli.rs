//! The command line from outside: the shapes SPEC section 4 fixes, exit statuses, errors.

use std::path::Path;
use std::process::Output;

mod binary;
use binary::{names, stderr, stdout, texshade, Scratch};

const FIG2_INPUTS: &[&str] = &[
    "--texture",
    "a=0.5,0.5,0.5,1",
    "--texture",
    "b=0.5,0.5,0.5,1",
    "--texture",
    "c=0.75,0.75,0.75,1",
    "--texture",
    "d=0.875,0.875,0.875,1",
    "--light",
    "0=0.125,0.125,0.125,1",
];

fn eval(file: &str, extra: &[&str]) -> Output {
    let mut args = vec!["eval", file];
    args.extend_from_slice(FIG2_INPUTS);
    args.extend_from_slice(extra);
    texshade(&args)
}

#[test]
fn eval_prints_four_numbers_with_six_decimals() {
    let o = eval("tests/shaders/fig2.tsh", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Alpha: a*b = 0.5, C = 0.5, D = 0.75: 0.5 + 0.375 -> 0.875 * 1 * 8 -> 1.
    assert_eq!(stdout(&o).trim(), "0.625000 0.625000 0.625000 1.000000");
}

#[test]
fn all_three_forms_and_both_engines_agree() {
    let mut seen = Vec::new();
    for file in [
        "tests/shaders/fig2.tsh",
        "tests/shaders/fig2.paper",
        "tests/shaders/fig2-expr.tsh",
    ] {
        for engine in ["naive", "vm"] {
            let o = eval(file, &["--engine", engine, "--json"]);
            assert!(o.status.success(), "{file} {engine}: {}", stderr(&o));
            seen.push(stdout(&o));
        }
    }
    assert!(seen.windows(2).all(|w| w[0] == w[1]), "{seen:?}");
    assert_eq!(seen[0].trim(), r#"{"rgba":[0.625,0.625,0.625,1.0]}"#);
}

#[test]
fn a_texture_named_without_a_value_samples_as_zero() {
    let o = texshade(&[
        "eval",
        "tests/shaders/fig2.tsh",
        "--texture",
        "a",
        "--light",
        "0=1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // a = b = 0; c = d = 0 -> C = D = -1: C*D = 1; E0 = 1; << 3 -> 1.
    assert_eq!(stdout(&o).trim(), "1.000000 1.000000 1.000000 1.000000");
}

#[test]
fn malformed_option_values_are_usage_errors() {
    for bad in [
        &["--texture", "a=1,2"][..],
        &["--texture", "a=x,0,0,0"],
        &["--texture", "=1"],
        &["--light", "one=1,1,1,1"],
        &["--texcoord", "0=1,1"],
        &["--param", "p"],
        &["--color", "1,1,1"],
        &["--engine", "gpu"],
    ] {
        let mut args = vec!["eval", "tests/shaders/fig2.tsh"];
        args.extend_from_slice(bad);
        let o = texshade(&args);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("error"), "{bad:?}: {}", stderr(&o));
    }
    let o = texshade(&["frobnicate"]);
    assert_eq!(o.status.code(), Some(2));
    let o = texshade(&[]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_shader_with_errors_exits_1_with_diagnostics() {
    let tmp = Scratch::new();
    let path = tmp.file("bad.tsh");
    std::fs::write(&path, "shader s\n  texture a 0\n  modulat\n  add\nend\n").unwrap();
    let o = texshade(&["eval", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("unknown instruction"), "{err}");
    assert!(err.contains("bad.tsh:3:3"), "{err}");
    assert!(err.contains("^^^^^^^"), "{err}");
    assert!(stdout(&o).is_empty());
}

#[test]
fn missing_and_non_utf8_files_are_errors_not_panics() {
    let tmp = Scratch::new();
    let o = texshade(&["check", "tests/shaders/no-such-file.tsh"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("cannot read"));
    let path = tmp.file("binary.tsh");
    std::fs::write(&path, b"shader s\n\xff\xfe\nend\n").unwrap();
    let o = texshade(&["check", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("not UTF-8"), "{}", stderr(&o));
}

#[test]
fn check_summarises_the_program() {
    let o = texshade(&["check", "tests/shaders/bump-env.tsh"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("ok: 2 stages, 5 inputs, 9 instructions"),
        "{out}"
    );
    assert!(out.contains("stage env (output)"), "{out}");
}

/// A constant outside [-1, 1] is valid (it clamps when pushed) but warned about on standard
/// error, in the errors' form; the exit status and standard output are unchanged.
#[test]
fn check_and_compile_warn_of_a_clamped_constant() {
    let file = "compiler/tests/diagnostics/warnings/constant_out_of_range.tsh";
    let golden =
        std::fs::read_to_string("compiler/tests/diagnostics/warnings/constant_out_of_range.stderr")
            .unwrap();
    let golden = golden.replace("constant_out_of_range.tsh", file);
    for args in [vec!["check", file], vec!["compile", file, "--emit", "json"]] {
        let o = texshade(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), golden, "{args:?}");
        assert!(!stdout(&o).contains("clamps"), "{args:?}");
    }
    let o = texshade(&["check", "tests/shaders/fig2.tsh"]);
    assert_eq!(stderr(&o), "", "no warning without a clamped constant");
}

/// The commands that load a scene print its material shaders' warnings on standard error,
/// each shader once (two materials share `clamped-constant.tsh`), named as the scene
/// resolves it; `-q` hides progress, not warnings; exit status and stdout are unchanged
/// (`reference` refuses this scene, which has nothing to measure, after its warnings).
#[test]
fn scene_commands_warn_of_their_shaders_once() {
    let tmp = Scratch::new();
    let scene = "tests/scenes/clamped-constant.toml";
    let golden_path = Path::new("tests/scenes/clamped-constant.stderr");
    // bench prints nothing but the warnings beside its JSON: its standard error is the
    // golden (blessed from it); the other commands print it first, then their progress.
    let o = texshade(&["bench", scene, "--frames", "1", "--json"]);
    assert!(o.status.success(), "bench: {}", stderr(&o));
    assert!(!stdout(&o).contains("clamps"), "bench");
    texshade_golden::assert_text(golden_path, &stderr(&o));
    let golden = std::fs::read_to_string(golden_path).unwrap();
    let png = tmp.file("clamped.png");
    let reference = tmp.file("clamped-reference.png");
    let out_dir = tmp.file("clamped-tradeoff");
    let runs: [Vec<&str>; 3] = [
        vec!["render", scene, "-q", "-o", png.to_str().unwrap()],
        vec!["reference", scene, "-o", reference.to_str().unwrap()],
        vec![
            "tradeoff",
            scene,
            "--quick",
            "--out-dir",
            out_dir.to_str().unwrap(),
        ],
    ];
    for args in runs {
        let o = texshade(&args);
        let err = stderr(&o);
        if args[0] == "reference" {
            // No material here has an exact model: nothing to measure, after the warnings.
            assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
            assert!(err.contains("nothing was measured"), "{args:?}: {err}");
        } else {
            assert!(o.status.success(), "{args:?}: {err}");
        }
        assert!(err.starts_with(&golden), "{args:?}:\n{err}");
        assert_eq!(err.matches("warning:").count(), 2, "{args:?}:\n{err}");
        assert!(!stdout(&o).contains("clamps"), "{args:?}");
    }
}

#[test]
fn compile_json_has_the_spec_fields() {
    let o = texshade(&["compile", "tests/shaders/fig2.tsh", "--emit", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    for key in [
        "ii",
        "ii_lower_bound",
        "length",
        "length_lower_bound",
        "registers",
        "passes",
        "bundles",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    // Five distinct inputs on the default machine: II >= 5 x 4 / 1.
    assert_eq!(v["ii_lower_bound"], 20);
    assert!(v["ii"].as_u64().unwrap() >= 20);
    assert!(!v["bundles"].as_array().unwrap().is_empty());
}

#[test]
fn compile_schedule_shows_summary_timeline_and_pressure() {
    let o = texshade(&["compile", "tests/shaders/fig2.tsh"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for needle in [
        "II",
        "length",
        "registers",
        "timeline",
        "resource pressure",
        "---10--",
    ] {
        assert!(out.contains(needle), "missing {needle}:\n{out}");
    }
}

#[test]
fn compile_bytecode_round_trips_through_the_loader() {
    let tmp = Scratch::new();
    let path = tmp.file("fig2.tsbc");
    let o = texshade(&[
        "compile",
        "tests/shaders/fig2.tsh",
        "--emit",
        "bytecode",
        "-o",
        path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&path).unwrap();
    let bc = texshade::vm::bytecode::decode(&bytes).expect("valid bytecode");
    assert_eq!(texshade::vm::bytecode::encode(&bc), bytes);
    // No temporary file is left beside the output.
    let leftovers: Vec<_> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn a_malformed_machine_file_is_a_clear_error() {
    let tmp = Scratch::new();
    let path = tmp.file("bad-machine.toml");
    for (text, needle) in [
        ("issue_slots = 0\n", "issue_slots"),
        ("register_banks = 0\n", "register_banks"),
        ("bogus = 3\n", "bogus"),
        ("issue_slots = \"four\"\n", "issue_slots"),
    ] {
        std::fs::write(&path, text).unwrap();
        let o = texshade(&[
            "compile",
            "tests/shaders/fig2.tsh",
            "--machine",
            path.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(1), "{text}");
        assert!(stderr(&o).contains(needle), "{text}: {}", stderr(&o));
    }
}

/// A shader the machine cannot hold (one bank: Figure 2's operands cannot spread) is an
/// error naming the value in the timeline's terms, with nothing written.
#[test]
fn an_unschedulable_shader_is_a_clear_error() {
    let tmp = Scratch::new();
    let machine = tmp.file("one-bank.toml");
    let out = tmp.file("one-bank.bin");
    std::fs::write(&machine, "register_banks = 1\nregisters_per_bank = 2\n").unwrap();
    let o = texshade(&[
        "compile",
        "tests/shaders/fig2.tsh",
        "--machine",
        machine.to_str().unwrap(),
        "--emit",
        "bytecode",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("does not fit") && err.contains("input "),
        "{err}"
    );
    assert!(!err.contains('{') && !err.contains("panicked"), "{err}");
    assert!(!out.exists());
}

#[test]
fn compile_dot_is_graphviz() {
    let o = texshade(&["compile", "tests/shaders/bump-env.tsh", "--emit", "dot"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).starts_with("digraph"));
}

/// clap takes doc comments as help text, so a rustdoc link or path written there shows up
/// in `--help`: none may.
#[test]
fn help_texts_hold_no_rustdoc_syntax() {
    let commands = [
        "check",
        "eval",
        "compile",
        "render",
        "factor",
        "reference",
        "tradeoff",
        "bench",
    ];
    let top = stdout(&texshade(&["--help"]));
    for c in commands {
        assert!(
            top.contains(&format!("  {c} ")),
            "`{c}` is not a subcommand:\n{top}"
        );
    }
    let mut texts = vec![("texshade --help".to_string(), top)];
    for c in commands {
        for flag in ["--help", "-h"] {
            let o = texshade(&[c, flag]);
            assert!(o.status.success(), "{c} {flag}: {}", stderr(&o));
            texts.push((format!("{c} {flag}"), stdout(&o)));
        }
    }
    for (what, text) in texts {
        for leak in ["[`", "`]", "super::", "crate::", "self::"] {
            assert!(!text.contains(leak), "{what} shows `{leak}`:\n{text}");
        }
    }
}

#[test]
fn corpus_files_exist() {
    assert!(Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/shaders/fig2.paper")
        .exists());
}

/// Every file the command line reads itself (a shader, `--machine`, `--target`,
/// `--engine multipass=FILE`, a tradeoff scene) has a byte limit, as the pipeline's
/// files do (pipeline/tests/endless_files.rs): a device that never ends is an error
/// naming the file and the limit (or, for text, the NUL byte that ends the read at its
/// first chunk), exit 1, not an allocation as large as memory.
#[cfg(unix)]
#[test]
fn endless_input_files_are_errors() {
    let endless = "/dev/zero";
    let cases: [&[&str]; 5] = [
        &["check", endless],
        &["compile", "tests/shaders/fig2.tsh", "--machine", endless],
        &[
            "compile",
            "tests/shaders/fig2.tsh",
            "--target",
            &format!("multipass={endless}"),
        ],
        &[
            "render",
            "examples/scenes/peer-fig2.toml",
            "--size",
            "8x8",
            "-o",
            "-",
            "--engine",
            &format!("multipass={endless}"),
        ],
        &[
            "tradeoff",
            endless,
            "--quick",
            "--out-dir",
            "target/endless-tradeoff",
        ],
    ];
    for args in cases {
        let o = texshade(args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains(endless) && (err.contains("limit") || err.contains("NUL byte")),
            "{args:?}: {err}"
        );
    }
}

/// A scene error is shown against the scene file as a shader diagnostic is (SPEC: file,
/// line and column), a material's shader diagnostics below it; exit status 1.
#[test]
fn scene_errors_point_into_the_scene_file() {
    let tmp = Scratch::new();
    let path = tmp.file("bad-scene.toml");
    std::fs::write(
        &path,
        "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n\
         [materials.m]\nsource = \"shader s\\n  colour\\nend\\n\"\n\
         [[objects]]\nmesh = \"quad\"\nmaterial = \"m\"\n",
    )
    .unwrap();
    let file = path.to_str().unwrap();
    let png = tmp.file("bad-scene.png");
    let o = texshade(&["render", file, "-q", "-o", png.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    let want = format!(
        "error: materials.m.source: the shader has errors\n  --> {file}:5:10\n  |\n\
         5 | source = \"shader s\\n  colour\\nend\\n\"\n  |          ^^^^^^^^^^^^^^^^^^^^^^^^^^^ here\n\n\
         error: unknown instruction `colour`\n  --> materials.m.source:2:3\n  |\n\
         2 |   colour\n  |   ^^^^^^ did you mean `color`?\n"
    );
    assert_eq!(err, want);
    std::fs::write(
        &path,
        "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0]\n",
    )
    .unwrap();
    let o = texshade(&["render", file, "-q", "-o", png.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.starts_with("error: camera.target: invalid length 2, expected an array of length 3\n")
            && err.contains(&format!("--> {file}:3:10\n"))
            && err.contains("3 | target = [0.0, 0.0]\n  |          ^^^^^^^^^^ here\n"),
        "{err}"
    );
}

/// examples/brdf is what `texshade factor` writes: each command of its README's "Made
/// with" block, run into a scratch directory, gives every file of that prefix byte for
/// byte (the shaders had gone stale once when the generator gained its opaque-alpha tail).
#[test]
fn the_brdf_examples_are_what_factor_writes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/brdf");
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let commands: Vec<Vec<&str>> = readme
        .lines()
        .filter_map(|l| l.trim().strip_prefix("texshade factor "))
        .map(|rest| rest.split_whitespace().collect())
        .collect();
    assert_eq!(commands.len(), 3, "ward, cook-torrance, brushed:\n{readme}");
    let tmp = Scratch::new();
    for words in commands {
        let out = words
            .iter()
            .position(|w| *w == "--out-dir")
            .expect("--out-dir");
        assert_eq!(words[out + 1], "examples/brdf");
        let prefix =
            words[words.iter().position(|w| *w == "--brdf").unwrap() + 1].replace('-', "_");
        let d = tmp.subdir(&prefix);
        let mut args = vec!["factor"];
        args.extend_from_slice(&words[..out]);
        args.extend(["--out-dir", d.to_str().unwrap()]);
        args.extend_from_slice(&words[out + 2..]);
        let o = texshade(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        let written = names(&d);
        let kept: Vec<String> = names(&root)
            .into_iter()
            .filter(|n| {
                n.strip_prefix(prefix.as_str())
                    .is_some_and(|r| r.starts_with(['.', '_']))
            })
            .collect();
        assert_eq!(written, kept, "{prefix}: the files factor writes");
        for n in &written {
            assert!(
                std::fs::read(d.join(n)).unwrap() == std::fs::read(root.join(n)).unwrap(),
                "examples/brdf/{n} differs from what `texshade factor` writes: regenerate it \
                 with the command in examples/brdf/README.md"
            );
        }
    }
}
