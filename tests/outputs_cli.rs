//! Where outputs go (issue 14, items 1-6): symlinks followed, devices written in place,
//! an output that is an input refused before any work, the output directory checked
//! first, `-o -` as standard output, nothing left behind by an interrupted write, and
//! `factor` writing all its files or none.

use std::process::{Command, Stdio};

mod binary;
use binary::{names, stderr, texshade, Scratch};

const FIG2: &str = "tests/shaders/fig2.tsh";

#[test]
fn a_symlinked_output_is_written_through_the_link() {
    let tmp = Scratch::new();
    let d = tmp.subdir("link");
    std::fs::write(d.join("real.txt"), "old").unwrap();
    std::os::unix::fs::symlink("real.txt", d.join("link.txt")).unwrap();
    let link = d.join("link.txt");
    let o = texshade(&[
        "compile",
        FIG2,
        "--emit",
        "json",
        "-o",
        link.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(std::fs::read_to_string(d.join("real.txt"))
        .unwrap()
        .contains("\"ii\""));
    assert_eq!(names(&d), ["link.txt", "real.txt"]);
}

#[test]
fn a_device_stays_a_device() {
    use std::os::unix::fs::FileTypeExt;
    let o = texshade(&["compile", FIG2, "-o", "/dev/null"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
}

#[test]
fn an_output_that_is_an_input_is_refused_untouched() {
    let tmp = Scratch::new();
    let d = tmp.subdir("same");
    let shader = d.join("s.tsh");
    std::fs::copy(FIG2, &shader).unwrap();
    let s = shader.to_str().unwrap();
    let o = texshade(&["compile", s, "-o", s]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is also an input"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&shader).unwrap(),
        std::fs::read(FIG2).unwrap()
    );

    let scene = d.join("scene.toml");
    std::fs::copy("examples/scenes/peer-fig2.toml", &scene).unwrap();
    let sc = scene.to_str().unwrap();
    let o = texshade(&["render", sc, "-o", sc]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is also an input"), "{}", stderr(&o));

    let img = d.join("x.png");
    std::fs::write(&img, "not yet a png").unwrap();
    let i = img.to_str().unwrap();
    let o = texshade(&[
        "reference",
        "examples/scenes/fig7.toml",
        "--against",
        i,
        "-o",
        i,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is also an input"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&img).unwrap(), "not yet a png");

    let out = d.join("r.png");
    let r = out.to_str().unwrap();
    let o = texshade(&[
        "reference",
        "examples/scenes/fig7.toml",
        "--engine",
        "vm",
        "-o",
        r,
        "--error-map",
        r,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("two outputs are the same file"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        names(&d),
        ["s.tsh", "scene.toml", "x.png"],
        "nothing written"
    );
}

#[test]
fn a_missing_or_unwritable_directory_fails_before_the_work() {
    let tmp = Scratch::new();
    // 8192 x 8192 would take seconds to render: the error must not wait for it.
    let o = texshade(&[
        "render",
        "--size",
        "8192x8192",
        "-o",
        "/nonexistent-texshade/x.png",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("no directory `/nonexistent-texshade`"),
        "{err}"
    );
    assert!(!err.contains("fragments"), "the render ran: {err}");
    let o = texshade(&["compile", FIG2, "-o", "/proc/version"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("cannot create a file in `/proc`"),
        "{}",
        stderr(&o)
    );
    let d = tmp.subdir("dir");
    let o = texshade(&["compile", FIG2, "-o", &format!("{}/", d.display())]);
    assert!(
        stderr(&o).contains("names a directory, not a file"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn dash_is_standard_output() {
    let tmp = Scratch::new();
    let o = texshade(&[
        "render",
        "examples/scenes/peer-fig2.toml",
        "--size",
        "8x8",
        "-q",
        "-o",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stdout.starts_with(b"\x89PNG\r\n"), "a PNG on stdout");
    assert!(
        stderr(&o).contains("8x8"),
        "the summary moves to stderr: {}",
        stderr(&o)
    );
    let o = texshade(&["compile", FIG2, "--emit", "bytecode", "-o", "-"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let file = tmp.subdir("bc").join("fig2.tsb");
    texshade(&[
        "compile",
        FIG2,
        "--emit",
        "bytecode",
        "-o",
        file.to_str().unwrap(),
    ]);
    assert_eq!(
        o.stdout,
        std::fs::read(&file).unwrap(),
        "the same bytes as -o FILE"
    );
    let o = texshade(&[
        "reference",
        "examples/scenes/fig7.toml",
        "--size",
        "8x8",
        "--engine",
        "vm",
        "-o",
        "-",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stdout.starts_with(b"\x89PNG"));
    assert!(
        stderr(&o).contains("\"metrics\""),
        "the report moves to stderr"
    );
}

#[test]
fn an_interrupted_render_leaves_no_temporary_file() {
    let tmp = Scratch::new();
    let d = tmp.subdir("interrupted");
    let out = d.join("big.png");
    let mut child = Command::new(env!("CARGO_BIN_EXE_texshade"))
        .args([
            "render",
            "--size",
            "16384x16384",
            "-q",
            "-o",
            out.to_str().unwrap(),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The temporary file exists from the start of the work: wait for it, then stop the
    // command in the middle of the render.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while names(&d).is_empty() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert_eq!(
        names(&d).len(),
        1,
        "a temporary file while it works: {:?}",
        names(&d)
    );
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let status = child.wait().unwrap();
    assert!(!status.success());
    assert_eq!(names(&d), Vec::<String>::new(), "nothing left behind");
}

#[test]
fn factor_writes_all_its_files_or_none() {
    let tmp = Scratch::new();
    let d = tmp.subdir("factor");
    // One of its outputs cannot be written (a directory has its name): refused before
    // the fit, and nothing else is written.
    std::fs::create_dir(d.join("ward.json")).unwrap();
    let factor = || {
        texshade(&[
            "factor",
            "--brdf",
            "ward",
            "--resolution",
            "8",
            "--terms",
            "2",
            "--out-dir",
            d.to_str().unwrap(),
        ])
    };
    let o = factor();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("ward.json"), "{}", stderr(&o));
    assert_eq!(names(&d), ["ward.json"]);
    std::fs::remove_dir(d.join("ward.json")).unwrap();
    let o = factor();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        names(&d),
        [
            "ward.json",
            "ward.tsh",
            "ward_diffuse.tsh",
            "ward_g0.png",
            "ward_g1.png",
            "ward_h0.png",
            "ward_h1.png"
        ]
    );
}

#[test]
fn an_output_onto_a_file_the_scene_reads_is_refused() {
    // peer-fig2 samples examples/textures/a.png; fig7 reads no file but its own.
    let texture = "examples/textures/a.png";
    let before = std::fs::read(texture).unwrap();
    let o = texshade(&["render", "examples/scenes/peer-fig2.toml", "-o", texture]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("is also an input") && err.contains("a.png"),
        "{err}"
    );
    let o = texshade(&["reference", "examples/scenes/peer-fig2.toml", "-o", texture]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read(texture).unwrap(), before, "untouched");
}
