//! Running the `texshade` binary from the command-line tests (tests/cli.rs,
//! multipass_cli.rs, reference_cli.rs, split_cli.rs): one runner, in the repository root,
//! so relative paths such as `tests/shaders/fig2.tsh` mean the same in every test.

// Each test crate uses a different subset.
#![allow(dead_code)]

use std::process::{Command, Output};

/// `texshade ARGS`, run to completion in the repository root.
pub fn texshade(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_texshade"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
