//! Schedule quality over the shader corpus (`tests/shaders/*.tsh` at the repository
//! root): how often II meets its lower bound, the one-fragment length is within 1.1x of
//! the critical-path bound, and the registers named are within MaxLive + 1; on the
//! default machine (targets asserted) and on other machines (reported). Every schedule
//! is checked by the independent verifier. The golden schedule text of every corpus
//! shader on the default machine lives beside it, `tests/shaders/NAME.schedule` (BLESS=1
//! to rewrite).
//!
//! Against the exact optimum as well as the bounds: `heuristic_against_the_exact_optima`
//! compares every stage on the seven machines of issue 16 with the table of the best
//! schedules known (`tests/golden/exact_optima.txt`, the exact mode's, re-derived by the
//! gated `derive_exact_optima`; docs/exact.md says how and what it shows).
//!
//! `cargo test -p texshade-compiler --test quality -- --nocapture` prints the tables.

use std::path::{Path, PathBuf};

use std::time::Duration;

use texshade_compiler::compile;
use texshade_compiler::exact::{self, Found};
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
    // the greedy placer does not manage) and stress-twice's first pass (82 of 80,
    // registers; the split now gives a second pass of II 32 where it was 40, 114 cycles
    // a fragment in all against 121). Length is within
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

/// The machines of issue 16's quality target, with the short names the table of exact
/// optima (`tests/golden/exact_optima.txt`) keys its rows by.
fn yardstick_machines() -> Vec<(&'static str, Machine)> {
    vec![
        ("default", Machine::default()),
        ("bus2", machine("name = \"bus 2\"\ninput_bus = 2")),
        (
            "banks4",
            machine("name = \"4 banks\"\nregister_banks = 4\nregisters_per_bank = 16"),
        ),
        ("slots2", machine("name = \"2 slots\"\nissue_slots = 2")),
        ("slots8", machine("name = \"8 slots\"\nissue_slots = 8")),
        (
            "ports2",
            machine("name = \"2 ports\"\nread_ports = 2\nwrite_ports = 2"),
        ),
        (
            "narrow",
            machine(
                "name = \"narrow\"\nissue_slots = 2\nregister_banks = 6\nregisters_per_bank = 12\n\
                 processing_elements = 2\n[latency]\nmultiply = 3\nmultiply_add = 4",
            ),
        ),
    ]
}

fn optima_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/exact_optima.txt")
}

/// One row of the table of exact optima: the best schedule known for a stage on a
/// machine (the exact mode's search, or the heuristic's when the search found nothing
/// better in its time) and what the search proved about it.
#[derive(Clone, Debug, PartialEq)]
struct Optimum {
    machine: String,
    stage: String,
    ii: u32,
    length: u32,
    /// No copy-free schedule has a smaller II / is shorter at this II.
    ii_proven: bool,
    length_proven: bool,
    ii_lower_bound: u32,
    length_lower_bound: u32,
    /// `exact` or `heuristic`: which search found the schedule.
    source: String,
}

impl Optimum {
    fn line(&self) -> String {
        let yes = |b: bool| if b { "yes" } else { "no" };
        format!(
            "{:<8} {:<28} {:>4} {:>4} {:>3} {:>3} {:>4} {:>4} {}",
            self.machine,
            self.stage,
            self.ii,
            self.length,
            yes(self.ii_proven),
            yes(self.length_proven),
            self.ii_lower_bound,
            self.length_lower_bound,
            self.source
        )
    }

    fn parse(line: &str) -> Option<Optimum> {
        let f: Vec<&str> = line.split_whitespace().collect();
        let [machine, stage, ii, length, iip, lenp, iilb, lenlb, source] = f[..] else {
            return None;
        };
        Some(Optimum {
            machine: machine.into(),
            stage: stage.into(),
            ii: ii.parse().ok()?,
            length: length.parse().ok()?,
            ii_proven: iip == "yes",
            length_proven: lenp == "yes",
            ii_lower_bound: iilb.parse().ok()?,
            length_lower_bound: lenlb.parse().ok()?,
            source: source.into(),
        })
    }
}

const OPTIMA_HEADER: &str = "\
# The best schedule known per corpus stage and machine, and what the exact mode proved:
# II and length (at that II), whether each is proven optimal over copy-free schedules,
# the lower bounds left where not, and which search found it. Derived by
#   TEXSHADE_EXACT_GOLDEN=1 TEXSHADE_EXACT_SECONDS=20 nice -n 10 \\
#     cargo test --release -p texshade-compiler --test quality -- --ignored --nocapture derive
# (the search stops at its time limit per stage, a wall time, so unproven rows can
# improve with more time; a better row of the file it replaces is kept, with the bounds
# of both runs). compiler/tests/quality.rs compares the heuristic against it.
# machine stage                          ii  len iiP lenP iiLB lenLB source
";

fn read_optima() -> Vec<Optimum> {
    let text = std::fs::read_to_string(optima_path()).expect("tests/golden/exact_optima.txt");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| Optimum::parse(l).unwrap_or_else(|| panic!("bad row: {l}")))
        .collect()
}

/// Each stage of the corpus on `m`, keyed `shader/stage`.
fn keyed_stages(m: &Machine) -> Vec<(String, ScalarStage)> {
    corpus()
        .into_iter()
        .flat_map(|(name, src)| {
            stages(&name, &src, m)
                .into_iter()
                .map(move |st| (format!("{name}/{}", st.name), st))
        })
        .collect()
}

/// Re-derive the table of exact optima (minutes: gated). Rows whose proven values
/// changed would mean a wrong proof; they fail the test after the file is rewritten.
#[test]
#[ignore = "minutes of exact search: TEXSHADE_EXACT_GOLDEN=1"]
fn derive_exact_optima() {
    if std::env::var_os("TEXSHADE_EXACT_GOLDEN").is_none() {
        return;
    }
    let seconds: f64 = std::env::var("TEXSHADE_EXACT_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3.0);
    let old = std::fs::read_to_string(optima_path())
        .map(|_| read_optima())
        .unwrap_or_default();
    let only = std::env::var("TEXSHADE_EXACT_MACHINE").ok();
    // Only the stages whose key contains this, and (with TEXSHADE_EXACT_UNPROVEN) only
    // rows not already proven in both II and length: the others keep their old rows.
    let stage_filter = std::env::var("TEXSHADE_EXACT_STAGE").ok();
    let unproven_only = std::env::var_os("TEXSHADE_EXACT_UNPROVEN").is_some();
    // TEXSHADE_EXACT_DRY: print the rows, leave the file alone (for measuring).
    let dry = std::env::var_os("TEXSHADE_EXACT_DRY").is_some();
    let mut rows = Vec::new();
    let mut contradictions = Vec::new();
    let (mut searched, mut proven_now) = (0, 0);
    for (key, m) in yardstick_machines() {
        if only.as_deref().is_some_and(|o| o != key) {
            rows.extend(old.iter().filter(|o| o.machine == key).cloned());
            continue;
        }
        for (stage, st) in keyed_stages(&m) {
            let before = old.iter().find(|o| o.machine == key && o.stage == stage);
            let skip = stage_filter.as_deref().is_some_and(|f| !stage.contains(f))
                || (unproven_only && before.is_some_and(|o| o.ii_proven && o.length_proven));
            if skip {
                if let Some(o) = before {
                    rows.push(o.clone());
                }
                continue;
            }
            let opts = exact::Options {
                time_limit: Duration::from_secs_f64(seconds),
                use_heuristic: true,
                copies: false,
                first_ii: None,
            };
            let Ok(e) = exact::solve(&st, &m, opts, None) else {
                continue;
            };
            verify(&st, &m, &e.schedule).unwrap_or_else(|v| panic!("{stage}: {v}"));
            let r = e.report;
            let row = Optimum {
                machine: key.into(),
                stage: stage.clone(),
                ii: r.ii,
                length: r.length,
                ii_proven: r.ii_optimal,
                length_proven: r.length_optimal,
                ii_lower_bound: r.ii_lower_bound,
                length_lower_bound: r.length_lower_bound,
                source: match r.source {
                    Found::Exact => "exact".into(),
                    Found::Heuristic => "heuristic".into(),
                },
            };
            println!("{}  ({:.2} s, {} nodes)", row.line(), r.seconds, r.nodes);
            searched += 1;
            proven_now += usize::from(row.ii_proven && row.length_proven);
            if let Some(o) = old.iter().find(|o| o.machine == key && o.stage == stage) {
                let better_ii = row.ii < o.ii && o.ii_proven;
                let better_len =
                    row.ii == o.ii && row.length < o.length && o.length_proven && o.ii_proven;
                if (better_ii || better_len) && row.source == "exact" {
                    contradictions.push(format!("{}\n  was {}", row.line(), o.line()));
                }
            }
            // A better schedule an earlier derivation found stays the best known (the
            // search is not deterministic in time); the bounds of both runs hold.
            let row = match before {
                Some(o) if (o.ii, o.length) < (row.ii, row.length) => {
                    let ii_lower_bound = o.ii_lower_bound.max(row.ii_lower_bound).min(o.ii);
                    let length_lower_bound = if row.ii == o.ii {
                        o.length_lower_bound.max(row.length_lower_bound)
                    } else {
                        o.length_lower_bound
                    }
                    .min(o.length);
                    Optimum {
                        ii_proven: ii_lower_bound == o.ii,
                        length_proven: ii_lower_bound == o.ii
                            && (o.length_proven || length_lower_bound == o.length),
                        ii_lower_bound,
                        length_lower_bound,
                        ..o.clone()
                    }
                }
                _ => row,
            };
            rows.push(row);
        }
    }
    println!("searched {searched} rows, {proven_now} proven in II and length");
    let mut text = OPTIMA_HEADER.to_string();
    for r in &rows {
        text.push_str(&r.line());
        text.push('\n');
    }
    if !dry {
        std::fs::write(optima_path(), text).expect("write the table");
    }
    assert!(
        contradictions.is_empty(),
        "copy-free schedules better than proven optima:\n{}",
        contradictions.join("\n")
    );
}

/// The heuristic against the table of exact optima on one machine: (stages, II hits,
/// length hits, the report). II is a hit when it is no more than the best known; length
/// when, at that II, it is no longer than the best known (a smaller II than the table's
/// counts for both: the heuristic's copies can beat every copy-free schedule).
fn against_optima(key: &str, m: &Machine, optima: &[Optimum]) -> (usize, usize, usize, String) {
    let mut out = format!("machine {key}: {m}\n");
    let (mut n, mut ii_hits, mut len_hits) = (0, 0, 0);
    for (stage, st) in keyed_stages(m) {
        let Some(o) = optima.iter().find(|o| o.machine == key && o.stage == stage) else {
            out.push_str(&format!("  {stage}: not in the table of exact optima\n"));
            continue;
        };
        let s = sched::schedule(&st, m).unwrap_or_else(|e| panic!("{stage} on {key}: {e}"));
        verify(&st, m, &s).unwrap_or_else(|v| panic!("{stage} on {key}: {v}\n{}", s.text()));
        n += 1;
        let ii_hit = s.ii <= o.ii;
        let len_hit = s.ii < o.ii || (s.ii == o.ii && s.length <= o.length);
        ii_hits += usize::from(ii_hit);
        len_hits += usize::from(len_hit);
        let proven = |p: bool| if p { "proven" } else { "best known" };
        if !ii_hit {
            out.push_str(&format!(
                "  {stage}: II {} against {} ({}); {}\n",
                s.ii,
                o.ii,
                proven(o.ii_proven),
                held(&s)
            ));
        } else if !len_hit {
            out.push_str(&format!(
                "  {stage}: length {} against {} at II {} ({}); {}\n",
                s.length,
                o.length,
                o.ii,
                proven(o.ii_proven && o.length_proven),
                held(&s)
            ));
        } else if (s.ii, s.length) < (o.ii, o.length) {
            out.push_str(&format!(
                "  {stage}: {} / {} better than the table's {} / {} (re-derive it)\n",
                s.ii, s.length, o.ii, o.length
            ));
        }
    }
    let pct = |h: usize| 100.0 * h as f64 / n.max(1) as f64;
    out.push_str(&format!(
        "  II at the optimum on {ii_hits} of {n} stages ({:.1}%), length on {len_hits} ({:.1}%)\n",
        pct(ii_hits),
        pct(len_hits)
    ));
    (n, ii_hits, len_hits, out)
}

/// Per machine, the least share of stages (percent) whose II, and whose length at that
/// II, the heuristic brings to the table's best known schedule: what it reaches today
/// (issue 16's target is 95 / 90 on every machine; every machine meets it since session
/// 9). Where it falls short, the report names the stages (`--nocapture`): bus 2 eq7
/// (length 15 against 14 at II 12: the bus order) and stress-chain (201 against 200:
/// read ports); 4 banks shadow1 (26 against 24 at II 20: the input order) and
/// stress-chain's last pass (41 against 37 at II 19: write ports); narrow brdf2 (20
/// against the exact search's copy-free 18 at II 10) and glossy (18 against 17 at II 9).
/// Narrow's length floor rose to 92 in session 9, when the leading input
/// (`sched/search.rs`, `Search::leading`) brought brdf5 to the table's 37 (it was 39);
/// the other floors rose then to the shares session 8's backing-up steps had reached.
const OPTIMUM_TARGETS: [(&str, f64, f64); 7] = [
    ("default", 100.0, 100.0),
    ("bus2", 100.0, 92.0),
    ("banks4", 100.0, 94.0),
    ("slots2", 100.0, 100.0),
    ("slots8", 100.0, 100.0),
    ("ports2", 100.0, 100.0),
    ("narrow", 100.0, 92.0),
];

/// The pooled-bank relaxation and the row tests prove a row the full search alone could
/// not in seconds (bus 2 glossy: II 6 and length 10, where 2 million nodes of the full
/// search found nothing shorter and proved nothing at 3 s; now a few dozen nodes).
#[test]
fn the_relaxation_proves_glossy_on_bus_2() {
    let (_, m) = yardstick_machines()
        .into_iter()
        .find(|(k, _)| *k == "bus2")
        .expect("bus2");
    let (_, st) = keyed_stages(&m)
        .into_iter()
        .find(|(k, _)| k == "glossy/glossy")
        .expect("glossy on bus 2");
    let opts = exact::Options {
        time_limit: Duration::from_secs(30),
        use_heuristic: true,
        copies: false,
        first_ii: None,
    };
    let e = exact::solve(&st, &m, opts, None).expect("solved");
    verify(&st, &m, &e.schedule).expect("verified");
    let r = e.report;
    assert!(r.optimal(), "{r:?}");
    assert_eq!((r.ii, r.length), (6, 10), "{r:?}");
    assert!(r.nodes < 100_000, "{r:?}");
}

#[test]
fn heuristic_against_the_exact_optima() {
    let optima = read_optima();
    let mut report = String::new();
    let mut short = Vec::new();
    for (key, m) in yardstick_machines() {
        let (n, ii_hits, len_hits, text) = against_optima(key, &m, &optima);
        report.push_str(&text);
        let (ii_pct, len_pct) = (
            100.0 * ii_hits as f64 / n.max(1) as f64,
            100.0 * len_hits as f64 / n.max(1) as f64,
        );
        let (_, want_ii, want_len) = OPTIMUM_TARGETS
            .iter()
            .find(|t| t.0 == key)
            .copied()
            .unwrap_or((key, 95.0, 90.0));
        if ii_pct < want_ii || len_pct < want_len {
            short.push(format!(
                "{key}: II {ii_pct:.1}% (want {want_ii}), length {len_pct:.1}% (want {want_len})"
            ));
        }
    }
    println!("{report}");
    assert!(short.is_empty(), "{}\n{report}", short.join("\n"));
}
