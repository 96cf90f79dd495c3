//! Schedule quality over the shader corpus (`tests/shaders/*.tsh` at the repository
//! root): how often II meets its lower bound, the one-fragment length is within 1.1x of
//! the critical-path bound, and the registers named are within MaxLive + 1; on the
//! default machine (targets asserted) and on other machines (reported). Every schedule
//! is checked by the independent verifier. The golden schedule text of every corpus
//! shader on the default machine lives beside it, `tests/shaders/NAME.schedule` (BLESS=1
//! to rewrite).
//!
//! `cargo test -p texshade-compiler --test quality -- --nocapture` prints the tables.

use std::path::{Path, PathBuf};

use texshade_compiler::compile;
use texshade_compiler::front;
use texshade_compiler::machine::Machine;
use texshade_compiler::scalar::ScalarStage;
use texshade_compiler::scalarise::lower;
use texshade_compiler::sched::{self, Schedule};
use texshade_compiler::verify::verify;

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/shaders")
}

/// (shader name, source) of every `*.tsh` in the corpus, by name.
fn corpus() -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = std::fs::read_dir(corpus_dir())
        .expect("corpus directory")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "tsh"))
        .map(|p| {
            let name = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let src = std::fs::read_to_string(&p).expect("readable shader");
            (name, src)
        })
        .collect();
    out.sort();
    out
}

/// Lower a shader for a machine: its scalar stages, in execution order. A shader that
/// does not fit in its own stages is split into passes the way `compile` splits it
/// (compiler/src/split.rs), and its passes are the stages measured: each against its own
/// bounds (the bounds of the unsplit shader are not achievable on this machine at all).
fn stages(name: &str, src: &str, m: &Machine) -> Vec<ScalarStage> {
    let (program, _) =
        front::parse(src, &m.limits()).unwrap_or_else(|d| panic!("{name}: {}", d[0].message));
    let (scalar, _) = lower(&program).unwrap_or_else(|e| panic!("{name}: {e}"));
    if scalar
        .stages
        .iter()
        .all(|st| sched::schedule(st, m).is_ok())
    {
        return scalar.stages;
    }
    match compile(&program, m) {
        Ok(c) => c.scalar.stages,
        Err(_) => scalar.stages,
    }
}

/// One shader's outcome on one machine.
struct Row {
    name: String,
    /// One schedule per stage, or why the shader could not be scheduled.
    schedules: Result<Vec<Schedule>, String>,
}

fn ii_ok(s: &Schedule) -> bool {
    s.ii == s.ii_lower_bound
}

fn length_ok(s: &Schedule) -> bool {
    u64::from(s.length) * 10 <= u64::from(s.length_lower_bound) * 11
}

fn registers_ok(s: &Schedule) -> bool {
    s.registers_used <= s.registers + 1
}

fn run(m: &Machine) -> Vec<Row> {
    corpus()
        .into_iter()
        .map(|(name, src)| {
            let schedules = stages(&name, &src, m)
                .iter()
                .map(|st| {
                    let s = sched::schedule(st, m).map_err(|e| format!("{}: {e}", st.name))?;
                    if let Err(v) = verify(st, m, &s) {
                        panic!("{name} on {}: {v}\n{}", m.name, s.text());
                    }
                    Ok(s)
                })
                .collect();
            Row { name, schedules }
        })
        .collect()
}

/// Percentages of shaders (all stages) meeting each target.
fn percentages(rows: &[Row]) -> [f64; 3] {
    let tests: [fn(&Schedule) -> bool; 3] = [ii_ok, length_ok, registers_ok];
    tests.map(|t| {
        let hits = rows
            .iter()
            .filter(|r| r.schedules.as_ref().is_ok_and(|s| s.iter().all(t)))
            .count();
        100.0 * hits as f64 / rows.len().max(1) as f64
    })
}

fn held(s: &Schedule) -> String {
    let mut why = Vec::new();
    if !ii_ok(s) {
        why.push(format!(
            "II: {}",
            s.ii_raised_by.map_or("?".into(), |r| r.to_string())
        ));
    }
    if !length_ok(s) {
        why.push(format!(
            "length: {}",
            s.length_held_by.map_or("?".into(), |r| r.to_string())
        ));
    }
    if !registers_ok(s) {
        why.push(format!(
            "registers: {}",
            s.registers_held_by.map_or("?".into(), |r| r.to_string())
        ));
    }
    why.join("; ")
}

fn table(m: &Machine, rows: &[Row]) -> String {
    let mut out = format!("machine {m}\n");
    out.push_str(&format!(
        "{:<24} {:>9} {:>9} {:>9}  held by\n",
        "shader", "ii/bound", "len/bound", "live/used"
    ));
    for r in rows {
        match &r.schedules {
            Err(e) => out.push_str(&format!("{:<24} does not fit: {e}\n", r.name)),
            Ok(ss) => {
                for s in ss {
                    let name = if ss.len() > 1 {
                        format!("{}/{}", r.name, s.stage)
                    } else {
                        r.name.clone()
                    };
                    out.push_str(&format!(
                        "{:<24} {:>9} {:>9} {:>9}  {}\n",
                        name,
                        format!("{}/{}", s.ii, s.ii_lower_bound),
                        format!("{}/{}", s.length, s.length_lower_bound),
                        format!("{}/{}", s.registers, s.registers_used),
                        held(s)
                    ));
                }
            }
        }
    }
    let [ii, len, regs] = percentages(rows);
    out.push_str(&format!(
        "II = bound {ii:.1}%, length <= 1.1 x bound {len:.1}%, registers <= MaxLive + 1 {regs:.1}%\n"
    ));
    out
}

fn machine(text: &str) -> Machine {
    Machine::from_toml(text).expect("test machine")
}

/// Machines beyond the default: the verifier runs on every corpus shader under each.
fn other_machines() -> Vec<Machine> {
    vec![
        machine("name = \"2-slot\"\nissue_slots = 2"),
        machine("name = \"8-slot\"\nissue_slots = 8"),
        machine("name = \"2-port\"\nread_ports = 2\nwrite_ports = 2"),
        machine("name = \"8-slot 2-port\"\nissue_slots = 8\nread_ports = 2\nwrite_ports = 2"),
        machine("name = \"bus 2\"\ninput_bus = 2\noutput_bus = 2"),
        machine("name = \"8-slot bus 2\"\nissue_slots = 8\nread_ports = 2\ninput_bus = 2"),
        machine("name = \"4-bank 1-port\"\nregister_banks = 4\nregisters_per_bank = 16"),
        machine(
            "name = \"narrow\"\nissue_slots = 2\nregister_banks = 6\nregisters_per_bank = 12\n\
             processing_elements = 2\n[latency]\nmultiply = 3\nmultiply_add = 4",
        ),
    ]
}

#[test]
fn default_machine_meets_the_quality_targets() {
    let m = Machine::default();
    let rows = run(&m);
    let text = table(&m, &rows);
    println!("{text}");
    for r in &rows {
        if let Err(e) = &r.schedules {
            panic!("{} does not fit on the default machine: {e}", r.name);
        }
    }
    let [ii, len, regs] = percentages(&rows);
    // The targets, over whatever the corpus holds (22 shaders; stress-twice is measured
    // as its two passes, each against its own bounds). The bounds are those of SPEC
    // section 3's shared buses: no longer rounded up to a multiple of the 4 PEs, so a
    // shortfall the rounding hid now shows. II is at its bound on 19 of 22 (86.4%): the
    // misses are stress-chain (71 of 54: copies split its input's ~120-cycle lifetime and
    // bring II from 120 to 71, at the cost of a longer fragment; the bound is its 160
    // mads over the 3 that one cycle's 8 read ports carry, `bounds::row_bound`),
    // stress-wide (30 of 29: its 116 ops would fill every issue slot of 29 rows, which
    // the greedy placer does not manage) and stress-twice's first pass (81 of 80,
    // registers). Length is within
    // 1.1x on 20 of 22 (90.9%): stress-chain and stress-wide (39 of 34).
    assert!(ii >= 86.0, "II at its bound on {ii:.1}% of shaders\n{text}");
    assert!(
        len >= 90.0,
        "length within 1.1x on {len:.1}% of shaders\n{text}"
    );
    assert!(
        regs >= 90.0,
        "registers within MaxLive + 1 on {regs:.1}%\n{text}"
    );
}

#[test]
fn other_machines_verify_and_report() {
    for m in other_machines() {
        let rows = run(&m);
        println!("{}", table(&m, &rows));
    }
}

#[test]
fn figure_2_fits_four_banks_with_one_read_port() {
    let m = machine("register_banks = 4\nregisters_per_bank = 16");
    let src = std::fs::read_to_string(corpus_dir().join("fig2.tsh")).expect("fig2");
    for st in stages("fig2", &src, &m) {
        let s = sched::schedule(&st, &m).unwrap_or_else(|e| panic!("fig2 on 4 banks: {e}"));
        verify(&st, &m, &s).unwrap_or_else(|v| panic!("{v}\n{}", s.text()));
    }
}

#[test]
fn golden_schedules_of_the_corpus() {
    let m = Machine::default();
    let mut changed = Vec::new();
    for (name, src) in corpus() {
        let mut text = String::new();
        for st in stages(&name, &src, &m) {
            match sched::schedule(&st, &m) {
                Ok(s) => text.push_str(&s.text()),
                Err(e) => text.push_str(&format!("stage {}: {e}\n", st.name)),
            }
            text.push('\n');
        }
        let path = corpus_dir().join(format!("{name}.schedule"));
        if let Err(m) = texshade_golden::check_text(&path, &text) {
            changed.push(m);
        }
    }
    assert!(changed.is_empty(), "{}", changed.join("\n"));
}
