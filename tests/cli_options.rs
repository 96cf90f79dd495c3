//! Option values at their edges: every numeric option has a stated range and anything
//! outside it is a usage error (exit 2) before any work, never a panic, an abort or an
//! allocation as large as memory; signed value lists may start with a minus.

mod binary;
use binary::{stderr, stdout, texshade};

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
    let src = std::env::temp_dir().join(format!("texshade-opts-{}.tsh", std::process::id()));
    std::fs::write(&src, "shader c\n  color\nend\n").unwrap();
    let path = src.to_str().unwrap();
    let spaced = texshade(&["eval", path, "--color", "-1,0.5,-0.25,1"]);
    let joined = texshade(&["eval", path, "--color=-1,0.5,-0.25,1"]);
    let _ = std::fs::remove_file(&src);
    assert!(spaced.status.success(), "{}", stderr(&spaced));
    assert_eq!(stdout(&spaced), stdout(&joined));
    assert_eq!(
        stdout(&spaced).trim(),
        "0.000000 0.500000 0.000000 1.000000"
    );
}
