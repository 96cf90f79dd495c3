//! The long shaders of the compile-time growth bench (`benches/stages.rs`,
//! `compile_growth`) compile, and every schedule passes the verifier (which `compile`
//! runs on each stage): that the II search's doubling steps and bisection end on a valid
//! schedule. No timing is asserted; the bench measures it.
//!
//! A debug build compiles the 500- and 1,000-instruction shaders in seconds; the larger
//! ones (minutes in a debug build) are `#[ignore]`d: `cargo test --release --test
//! compile_growth -- --include-ignored` runs them all, and the `many` shaders past 2,000
//! instructions, which are refused (clearly) when the splitter runs out of coordinate sets.

#[path = "long_shaders/mod.rs"]
mod long_shaders;

use long_shaders::{long_shader, Kind};
use texshade::compiler::machine::Machine;
use texshade::compiler::verify::verify;
use texshade::compiler::{compile, front};
use texshade::vm::Limits;

/// As the bench's: the default machine with 32 registers a bank.
fn wide() -> Machine {
    Machine {
        name: "wide".into(),
        registers_per_bank: 32,
        ..Machine::default()
    }
}

fn compiles(n: usize, kind: Kind, machine: &Machine) {
    let text = long_shader(n, kind);
    assert_eq!(
        text.lines().count(),
        n + 3,
        "{n} instructions, a comment, `shader` and `end`"
    );
    // `parse` checks the program too.
    let (program, _) = front::parse(&text, &Limits::default())
        .unwrap_or_else(|d| panic!("{n} {}: {}", kind.name(), d[0].message));
    let c = compile(&program, machine).unwrap_or_else(|e| panic!("{n} {}: {e}", kind.name()));
    for (stage, s) in c.scalar.stages.iter().zip(&c.schedules) {
        verify(stage, machine, s).unwrap_or_else(|v| panic!("{n} {}: {v}", kind.name()));
        assert!(s.ii >= s.ii_lower_bound);
    }
}

#[test]
fn few_inputs_500_and_1000_compile_in_one_pass() {
    for n in [500, 1000] {
        compiles(n, Kind::Few, &wide());
    }
}

/// FNV-1a, 64 bits: a fixed digest of the bytecode (no dependency, stable across
/// platforms and releases).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The long shaders' schedules without modulo variable expansion are those the scheduler
/// gave before its work was made to grow about linearly with the shader's length (issue
/// 14, item 10): every speed change keeps every decision, so the bytecode is
/// byte-identical (digests, II and lengths taken from `texshade compile few$N.tsh
/// --machine wide.toml --emit bytecode` before the changes; `tools/same_schedules.sh`
/// compares the whole corpus under nine machines). Expansion is switched off the way a
/// user would, `TEXSHADE_MVE=0` on the command line, in a child process, so the
/// environment of this test binary's other threads is left alone.
#[test]
fn few_inputs_500_and_1000_schedule_as_before_without_expansion() {
    let dir = tempfile::tempdir().unwrap();
    let machine = dir.path().join("wide.toml");
    std::fs::write(&machine, "name = \"wide\"\nregisters_per_bank = 32\n").unwrap();
    for (n, digest) in [
        (500, 0xbaa2_07ba_d90a_6607u64),
        (1000, 0x8e7c_80ab_bffb_4ebf),
    ] {
        let shader = dir.path().join(format!("few{n}.tsh"));
        std::fs::write(&shader, long_shader(n, Kind::Few)).unwrap();
        let out = dir.path().join(format!("few{n}.tsb"));
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_texshade"))
            .args(["compile", "--emit", "bytecode", "--machine"])
            .arg(&machine)
            .arg(&shader)
            .arg("-o")
            .arg(&out)
            .env("TEXSHADE_MVE", "0")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(fnv1a(&bytes), digest, "{n}: {} bytes", bytes.len());
    }
}

/// With expansion (the default), the same shaders: II no higher than without it (313 and
/// 813), and the schedule pinned so that a later change to either shows here.
#[test]
fn few_inputs_500_and_1000_schedule_as_pinned_with_expansion() {
    for (n, before_ii, ii, length, registers, digest) in [
        (500, 313, 309, 607, 172, 0x9280_275a_2cc2_95a6u64),
        (1000, 813, 813, 970, 187, 0x8e7c_80ab_bffb_4ebf),
    ] {
        let text = long_shader(n, Kind::Few);
        let (program, _) = front::parse(&text, &Limits::default()).unwrap();
        let c = compile(&program, &wide()).unwrap();
        let s = &c.schedules[0];
        assert!(s.ii <= before_ii, "{n}: II {} above {before_ii}", s.ii);
        let bytes = texshade::vm::bytecode::encode(&c.bytecode);
        assert_eq!(
            (s.ii, s.length, s.registers, fnv1a(&bytes)),
            (ii, length, registers, digest),
            "{n}: {} bytes",
            bytes.len()
        );
    }
}

#[test]
fn many_inputs_500_split_into_passes() {
    compiles(500, Kind::Many, &Machine::default());
}

#[test]
#[ignore = "minutes in a debug build; seconds with --release"]
fn few_inputs_2000_to_8000_compile() {
    for n in [2000, 4000, 8000] {
        compiles(n, Kind::Few, &wide());
    }
}

#[test]
#[ignore = "minutes in a debug build; seconds with --release"]
fn many_inputs_1000_and_2000_split_into_passes() {
    for n in [1000, 2000] {
        compiles(n, Kind::Many, &Machine::default());
    }
}

/// `many` beyond 2,000 instructions: split into passes until the coordinate sets that
/// carry the stack between passes run out (a program may name 32: the language's limit),
/// and refused with that reason named. 8,000 instructions reach the splitter too (the
/// scalar IR used to refuse a stage of more than 3,276 DAG nodes outright).
#[test]
#[ignore = "a minute in a debug build; seconds with --release"]
fn many_inputs_4000_and_8000_run_out_of_coordinate_sets_and_say_so() {
    for n in [4000, 8000] {
        let text = long_shader(n, Kind::Many);
        let (program, _) = front::parse(&text, &Limits::default()).unwrap();
        let e = compile(&program, &Machine::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("coordinate sets are free to carry the stack")
                && e.contains("of the 32 sets a program may name"),
            "{n}: {e}"
        );
        assert!(!e.contains("scalar IR"), "{n}: {e}");
    }
}
