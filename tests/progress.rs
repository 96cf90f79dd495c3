//! `texshade render`'s progress bar stays out of captured output: a long render (2^20
//! pixels) whose standard error is a pipe prints only the one-line summary, with or
//! without `--quiet`.

use std::process::Command;

#[test]
fn no_bar_when_stderr_is_not_a_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let scene = "[camera]\nkind = \"orthographic\"\neye = [0.0, 0.0, 1.0]\n\
                 target = [0.0, 0.0, 0.0]\nnear = 0.5\nfar = 1.5\n\
                 [materials.m]\nsource = \"shader s\\n  color\\nend\\n\"\n\
                 [[objects]]\nmesh = \"quad\"\nmaterial = \"m\"\n";
    std::fs::write(dir.path().join("s.toml"), scene).unwrap();
    for quiet in [false, true] {
        let mut args = vec!["render", "s.toml", "-o", "s.png", "--size", "1024x1024"];
        if quiet {
            args.push("--quiet");
        }
        let out = Command::new(env!("CARGO_BIN_EXE_texshade"))
            .args(&args)
            .current_dir(dir.path())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains("1024x1024") && !err.contains("tiles"), "{err}");
    }
}
