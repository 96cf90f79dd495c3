//! Option values at their edges: every numeric option has a stated range and anything
//! outside it is a usage error (exit 2) before any work, never a panic, an abort or an
//! allocation as large as memory; signed value lists may start with a minus.

mod binary;
use binary::{stderr, stdout, texshade, Scratch};

/// A usage error: exit 2, the option named, no panic.
fn refused(args: &[&str], option: &str) {
    let o = texshade(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(option), "{args:?} should name {option}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
}

#[test]
fn bench_counts_out_of_range_are_usage_errors() {
    let fig2 = "tests/shaders/fig2.tsh";
    for n in ["0", "18446744073709551615", "100000000000", "33554433", "x"] {
        refused(&["bench", fig2, "--fragments", n], "--fragments");
    }
    for t in ["0", "100000", "257", "18446744073709551615"] {
        refused(&["bench", fig2, "--threads", t], "--threads");
    }
}

#[test]
fn frame_counts_out_of_range_are_usage_errors() {
    let scene = "examples/scenes/peer-fig2.toml";
    for k in ["0", "10001", "18446744073709551615"] {
        refused(&["bench", scene, "--frames", k], "--frames");
        refused(&["tradeoff", scene, "--frames", k], "--frames");
    }
}

#[test]
fn counts_at_the_edge_of_their_range_are_accepted() {
    let o = texshade(&[
        "bench",
        "tests/shaders/fig2.tsh",
        "--engines",
        "vm",
        "--fragments",
        "1",
        "--threads",
        "256",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_colour_may_start_with_a_minus() {
    // `color` pushed and shifted: the result is the colour clamped to [0, 1] per component.
    let tmp = Scratch::new();
    let src = tmp.file("opts.tsh");
    std::fs::write(&src, "shader c\n  color\nend\n").unwrap();
    let path = src.to_str().unwrap();
    let spaced = texshade(&["eval", path, "--color", "-1,0.5,-0.25,1"]);
    let joined = texshade(&["eval", path, "--color=-1,0.5,-0.25,1"]);
    assert!(spaced.status.success(), "{}", stderr(&spaced));
    assert_eq!(stdout(&spaced), stdout(&joined));
    assert_eq!(
        stdout(&spaced).trim(),
        "0.000000 0.500000 0.000000 1.000000"
    );
}

#[test]
fn bench_refuses_the_options_of_its_other_form() {
    let o = texshade(&["bench", "examples/scenes/peer-fig2.toml", "--engines", "vm"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--engines is for a shader"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("--engine E"), "{}", stderr(&o));
    for (opt, value) in [("--size", "8x8"), ("--frames", "3"), ("--engine", "vm")] {
        let o = texshade(&["bench", "tests/shaders/fig2.tsh", opt, value]);
        assert_eq!(o.status.code(), Some(2), "{opt}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!("{opt} is for a scene file")),
            "{opt}: {}",
            stderr(&o)
        );
        assert!(stderr(&o).contains("--engines LIST"), "{}", stderr(&o));
    }
}

#[test]
fn eval_warns_of_lights_and_coordinate_sets_the_shader_does_not_read() {
    // fig2 reads light 0 and coordinate sets 0 and 1.
    let fig2 = "tests/shaders/fig2.tsh";
    let o = texshade(&[
        "eval",
        fig2,
        "--light",
        "5=1",
        "--texcoord",
        "3=1",
        "--texcoord",
        "1=1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("warning: the shader reads no light 5"),
        "{err}"
    );
    assert!(
        err.contains("reads no interpolated coordinate set 3"),
        "{err}"
    );
    assert!(!err.contains("coordinate set 1"), "{err}");
    let quiet = texshade(&["eval", fig2, "--light", "0=1", "--texcoord", "0=1"]);
    assert_eq!(stderr(&quiet), "");
}

#[test]
fn eval_refuses_a_binding_given_twice() {
    let fig2 = "tests/shaders/fig2.tsh";
    for (opt, a, b) in [
        ("--texture", "a=1", "a=0.5"),
        ("--light", "0=1", "0=0.5"),
        ("--texcoord", "1=1", "1=0"),
        ("--param", "p=1", "p=0"),
    ] {
        let o = texshade(&["eval", fig2, opt, a, opt, b]);
        assert_eq!(o.status.code(), Some(2), "{opt}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("is given more than once"),
            "{}",
            stderr(&o)
        );
    }
}

#[test]
fn eval_runs_on_lowp_or_says_why_not() {
    let o = texshade(&[
        "eval",
        "tests/shaders/fig2.tsh",
        "--engine",
        "lowp",
        "--texture",
        "a=0.5",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stdout(&o).split_whitespace().count(), 4);
    // A depth comparison has no lowp form.
    let o = texshade(&["eval", "tests/shaders/shadow1.tsh", "--engine", "lowp"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("lowp cannot run it"), "{}", stderr(&o));
}

/// `check fig2 --machine FILE` with `text` as the machine file.
fn check_on_machine(name: &str, text: &str) -> std::process::Output {
    let tmp = Scratch::new();
    let m = tmp.file(&format!("{name}.toml"));
    std::fs::write(&m, text).unwrap();
    let o = texshade(&[
        "check",
        "tests/shaders/fig2.tsh",
        "--machine",
        m.to_str().unwrap(),
    ]);
    o
}

#[test]
fn a_machine_the_bytecode_cannot_encode_is_refused_by_check() {
    let o = check_on_machine("m16", "register_banks = 16\nregisters_per_bank = 32\n");
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("512 registers, more than the bytecode's 256"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn unknown_fields_are_named_in_file_order() {
    let o = check_on_machine("unknown", "zeta = 1\nissue_slots = 4\nalpha = 2\n");
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("line 1, column 1") && err.contains("unknown field `zeta`"),
        "{err}"
    );
    assert!(!err.contains("`alpha`"), "{err}");
}

/// `texshade ARGS` with `TEXSHADE_ISA=value`.
fn with_isa(value: &str, args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_texshade"))
        .args(args)
        .env("TEXSHADE_ISA", value)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs")
}

#[test]
fn a_forced_copy_must_exist_and_runs_the_same_image() {
    let scene = "examples/scenes/peer-fig2.toml";
    let bench = ["bench", scene, "--size", "16x16", "--frames", "1", "--json"];
    let o = with_isa("sse9", &bench);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("TEXSHADE_ISA") && err.contains("sse9"),
        "{err}"
    );
    assert!(o.stdout.is_empty() && !err.contains("panicked"), "{err}");
    // Every copy this CPU runs is accepted, reported, and renders the same bytes.
    let dir = std::env::temp_dir().join(format!("texshade-isa-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut images = vec![];
    for isa in ["portable", "avx2", "avx512"] {
        let o = with_isa(isa, &bench);
        if o.status.code() == Some(2) {
            assert!(stderr(&o).contains("does not run"), "{isa}: {}", stderr(&o));
            continue;
        }
        assert!(o.status.success(), "{isa}: {}", stderr(&o));
        let j: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        assert_eq!(j["isa"], isa);
        let png = dir.join(format!("{isa}.png"));
        let png = png.to_str().unwrap();
        let o = with_isa(isa, &["render", scene, "--size", "64x48", "-o", png]);
        assert!(o.status.success(), "{isa}: {}", stderr(&o));
        images.push((isa, std::fs::read(png).unwrap()));
    }
    assert_eq!(images[0].0, "portable");
    for (isa, bytes) in &images[1..] {
        assert!(
            bytes == &images[0].1,
            "{isa} renders other bytes than portable"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
