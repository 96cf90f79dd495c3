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

/// The names of the entries of `dir`, sorted.
pub fn names(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("a readable directory")
        .map(|e| {
            e.expect("an entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    v.sort();
    v
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A test's own scratch directory under the system's temporary directory, removed with
/// everything in it when the value drops (at the end of the test, or as a failing test
/// unwinds): a test run leaves nothing behind in `/tmp`. Set `TEXSHADE_KEEP_SCRATCH=1` to
/// keep the files of a failing test for a look (their directory is printed).
pub struct Scratch(Option<tempfile::TempDir>);

impl Scratch {
    pub fn new() -> Scratch {
        let dir = tempfile::Builder::new()
            .prefix("texshade-test-")
            .tempdir()
            .expect("a scratch directory");
        Scratch(Some(dir))
    }

    /// The directory itself.
    pub fn dir(&self) -> &std::path::Path {
        self.0.as_ref().expect("live until dropped").path()
    }

    /// A new directory `name` inside the directory; its path.
    pub fn subdir(&self, name: &str) -> std::path::PathBuf {
        let d = self.file(name);
        std::fs::create_dir_all(&d).expect("a scratch subdirectory");
        d
    }

    /// The path of `name` inside the directory (nothing is created).
    pub fn file(&self, name: &str) -> std::path::PathBuf {
        self.dir().join(name)
    }
}

impl Default for Scratch {
    fn default() -> Scratch {
        Scratch::new()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() && std::env::var_os("TEXSHADE_KEEP_SCRATCH").is_some() {
            if let Some(dir) = self.0.take() {
                eprintln!("scratch kept: {}", dir.keep().display());
            }
        }
    }
}
