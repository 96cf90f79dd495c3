//! `eval` and `bench` on bytecode (`compile --emit bytecode`): compile once, run many.
//! The file is recognised by its header, not its name; names bind through the bytecode's
//! own texture and param tables; engines that cannot run bytecode refuse it with the reason.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

mod binary;
use binary::{stderr, stdout, texshade};

const FIG2_INPUTS: &[&str] = &[
    "--texture",
    "a=0.5,0.6,0.7,1",
    "--texture",
    "b=0.9,0.8,0.7,1",
    "--texture",
    "c=0.75,0.3,0.6,1",
    "--texture",
    "d=0.2,0.9,0.5,1",
    "--light",
    "0=0.3,0.2,0.1,1",
];

fn path(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 temporary path")
}

/// `compile SHADER --emit bytecode -o DIR/NAME`.
fn compile(shader: &str, dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    let o = texshade(&["compile", shader, "--emit", "bytecode", "-o", path(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

/// `eval FILE --json ARGS...`: the colour's exact digits.
fn eval_json(file: &str, args: &[&str]) -> String {
    let mut all = vec!["eval", file, "--json"];
    all.extend_from_slice(args);
    let o = texshade(&all);
    assert!(o.status.success(), "eval {file} {args:?}: {}", stderr(&o));
    stdout(&o)
}

#[test]
fn evaluated_bytecode_gives_the_sources_colour_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let tsb = compile("tests/shaders/fig2.tsh", dir.path(), "fig2.tsb");
    let from_source = eval_json("tests/shaders/fig2.tsh", FIG2_INPUTS);
    let vm_on_source = eval_json(
        "tests/shaders/fig2.tsh",
        &[FIG2_INPUTS, &["--engine", "vm"]].concat(),
    );
    assert_eq!(from_source, vm_on_source);
    // vm is bytecode's default engine.
    assert_eq!(eval_json(path(&tsb), FIG2_INPUTS), from_source);
    assert_eq!(
        eval_json(path(&tsb), &[FIG2_INPUTS, &["--engine", "vm"]].concat()),
        from_source
    );
    // The plain form too.
    let o = texshade(&[&["eval", path(&tsb)], FIG2_INPUTS].concat());
    assert_eq!(stdout(&o).trim(), "0.360000 0.256000 0.392000 1.000000");
}

#[test]
fn bytecode_is_recognised_by_its_header_not_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let tsb = compile("tests/shaders/fig2.tsh", dir.path(), "fig2.tsb");
    let txt = dir.path().join("fig2.txt");
    std::fs::copy(&tsb, &txt).unwrap();
    assert_eq!(
        eval_json(path(&txt), FIG2_INPUTS),
        eval_json("tests/shaders/fig2.tsh", FIG2_INPUTS)
    );
    // And from standard input.
    let mut child = Command::new(env!("CARGO_BIN_EXE_texshade"))
        .args([&["eval", "-", "--json"], FIG2_INPUTS].concat())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let bytes = std::fs::read(&tsb).unwrap();
    child.stdin.take().unwrap().write_all(&bytes).unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stdout(&o), eval_json("tests/shaders/fig2.tsh", FIG2_INPUTS));
}

#[test]
fn names_bind_through_the_bytecodes_tables() {
    let dir = tempfile::tempdir().unwrap();
    // The depth texture is numbered first: the binding must go by name, not by position.
    let shadow = compile("tests/shaders/shadow1.tsh", dir.path(), "shadow1.tsb");
    let shadow_inputs: &[&str] = &[
        "--texture",
        "g=0.5,0.75,1,1",
        "--texture",
        "h=1,0.5,0.25,1",
        "--texture",
        "shadow0=0.6,0,0,0",
        "--texcoord",
        "8=0,0,0.25,0.5",
        "--light",
        "0=1,0.5,1,1",
    ];
    let want = eval_json("tests/shaders/shadow1.tsh", shadow_inputs);
    assert_eq!(eval_json(path(&shadow), shadow_inputs), want);
    assert_ne!(
        want,
        eval_json("tests/shaders/shadow1.tsh", &shadow_inputs[..8]),
        "the light matters"
    );

    let src = dir.path().join("tint.tsh");
    std::fs::write(
        &src,
        "shader tint\n  texture a 0\n  param tint\n  modulate\nend\n",
    )
    .unwrap();
    let tint = compile(path(&src), dir.path(), "tint.tsb");
    let args = ["--texture", "a=1,0.5,1,1", "--param", "tint=0.25,1,0.5,1"];
    assert_eq!(eval_json(path(&tint), &args), eval_json(path(&src), &args));
    assert!(eval_json(path(&tint), &args).contains("0.25,0.5,0.5,1"));

    let o = texshade(&[
        "eval",
        path(&tint),
        "--texture",
        "zz=1,1,1,1",
        "--light",
        "3=1,1,1,1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("no texture named `zz`"), "{err}");
    assert!(err.contains("no light 3"), "{err}");
}

#[test]
fn corrupted_bytecode_is_an_error_naming_the_file_and_the_byte() {
    let dir = tempfile::tempdir().unwrap();
    let tsb = compile("tests/shaders/fig2.tsh", dir.path(), "fig2.tsb");
    let bytes = std::fs::read(&tsb).unwrap();
    let cut = dir.path().join("cut.tsb");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let mut version = bytes.clone();
    version[4] = 0x7f;
    let bad_version = dir.path().join("version.bin");
    std::fs::write(&bad_version, &version).unwrap();
    for (file, command) in [(&cut, "eval"), (&bad_version, "eval"), (&cut, "bench")] {
        let o = texshade(&[command, path(file)]);
        assert_eq!(o.status.code(), Some(1), "{command} {file:?}");
        let err = stderr(&o);
        assert!(
            err.starts_with(&format!("error: {}: corrupt bytecode at byte ", path(file))),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn engines_without_a_way_to_run_bytecode_refuse_it_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let tsb = compile("tests/shaders/fig2.tsh", dir.path(), "fig2.tsb");
    let o = texshade(&["eval", path(&tsb), "--engine", "naive"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no stack program"), "{}", stderr(&o));
    let o = texshade(&["eval", path(&tsb), "--engine", "lowp"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("lowp cannot run bytecode"),
        "{}",
        stderr(&o)
    );
    let o = texshade(&[
        "bench",
        path(&tsb),
        "--engines",
        "naive,vm",
        "--fragments",
        "256",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no stack program"), "{}", stderr(&o));
}

#[test]
fn bench_runs_bytecode_on_the_vm() {
    let dir = tempfile::tempdir().unwrap();
    let tsb = compile("tests/shaders/fig2.tsh", dir.path(), "fig2.tsb");
    let renamed = dir.path().join("fig2.txt");
    std::fs::rename(&tsb, &renamed).unwrap();
    let o = texshade(&["bench", path(&renamed), "--fragments", "512", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let engines = v["engines"].as_object().unwrap();
    assert_eq!(engines.keys().collect::<Vec<_>>(), ["vm"], "{v}");
    assert!(stderr(&o).contains("lowp skipped"), "{}", stderr(&o));
}

#[test]
fn a_machine_named_for_bytecode_is_reported_as_not_applied() {
    let dir = tempfile::tempdir().unwrap();
    let tsb = compile("tests/shaders/fig2.tsh", dir.path(), "fig2.tsb");
    let machine = dir.path().join("m.toml");
    std::fs::write(&machine, "issue_slots = 2\n").unwrap();
    let o = texshade(
        &[
            &["eval", path(&tsb), "--machine", path(&machine)],
            FIG2_INPUTS,
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--machine does not apply"),
        "{}",
        stderr(&o)
    );
    // The colour is the file's own schedule's, the same as without the option.
    assert_eq!(
        stdout(&o),
        stdout(&texshade(&[&["eval", path(&tsb)], FIG2_INPUTS].concat()))
    );
    let o = texshade(&[&["eval", path(&tsb)], FIG2_INPUTS].concat());
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
}
