//! The exact mode (`texshade compile --exact`) as an oracle of the heuristic scheduler,
//! and its schedules end to end: verified, emitted, run on the VM against the naive
//! interpreter. Small stages and time limits of about a second per case; the longer
//! sweep over the corpus and machines is `docs/exact.md`'s table
//! (`TEXSHADE_EXACT_TABLE=1 cargo test --test exact -- --ignored --nocapture table`).

use std::time::Duration;

use proptest::prelude::*;

mod binary;
mod support;

use binary::{stderr, stdout, texshade};
use support::{assert_vm_matches_naive, corpus, one_stage, steps, Rng};
use texshade::compiler::exact::{self, Options, Report};
use texshade::compiler::machine::Machine;
use texshade::compiler::scalar::ScalarStage;
use texshade::compiler::scalarise::lower;
use texshade::compiler::sched::{self, Origin, Schedule};
use texshade::compiler::verify::verify;
use texshade::vm::Program;

fn machine(text: &str) -> Machine {
    Machine::from_toml(text).expect("test machine")
}

/// The default machine and the three others of docs/exact.md.
fn machines() -> Vec<Machine> {
    vec![
        Machine::default(),
        machine("name = \"bus 2\"\ninput_bus = 2"),
        machine("name = \"4 banks\"\nregister_banks = 4\nregisters_per_bank = 16"),
        machine("name = \"2 slots\"\nissue_slots = 2"),
    ]
}

fn search_only(seconds: f64) -> Options {
    Options {
        time_limit: Duration::from_secs_f64(seconds),
        use_heuristic: false,
        copies: false,
        first_ii: None,
    }
}

fn has_copies(s: &Schedule) -> bool {
    s.bundles
        .iter()
        .flat_map(|b| &b.ops)
        .any(|o| o.origin == Origin::Copy)
}

/// The exact search alone against the heuristic on one stage: where the search proved
/// its II (and length) optimal over copy-free schedules, a copy-free heuristic schedule
/// is no better. Returns the report, or `None` when the search found nothing in time.
fn oracle(label: &str, stage: &ScalarStage, m: &Machine, seconds: f64) -> Option<Report> {
    let e = exact::solve(stage, m, search_only(seconds), None).ok()?;
    verify(stage, m, &e.schedule).unwrap_or_else(|v| panic!("{label}: {v}"));
    let r = e.report;
    assert!(
        r.ii >= r.ii_lower_bound && r.length >= r.length_lower_bound,
        "{label}: {r:?}"
    );
    assert!(r.ii_lower_bound >= r.ii_resource_bound, "{label}: {r:?}");
    assert!(r.length >= r.length_resource_bound, "{label}: {r:?}");
    if let Ok(h) = sched::schedule(stage, m) {
        if !has_copies(&h) {
            if r.ii_optimal {
                assert!(
                    r.ii <= h.ii,
                    "{label} on {}: exact II {} > heuristic {}",
                    m.name,
                    r.ii,
                    h.ii
                );
            }
            if r.ii_optimal && r.length_optimal && r.ii == h.ii {
                assert!(
                    r.length <= h.length,
                    "{label} on {}: exact length {} > heuristic {} at II {}",
                    m.name,
                    r.length,
                    h.length,
                    h.ii
                );
            }
        }
        // Neither is below a valid bound of the model.
        assert!(
            h.ii >= r.ii_resource_bound && h.length >= r.length_resource_bound,
            "{label}"
        );
    }
    Some(r)
}

fn corpus_stages() -> Vec<(String, ScalarStage)> {
    corpus()
        .into_iter()
        .filter(|(n, _)| n.ends_with(".tsh"))
        .flat_map(|(name, p)| {
            let (scalar, _) = lower(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
            scalar
                .stages
                .into_iter()
                .map(move |s| (format!("{name}:{}", s.name), s))
        })
        .collect()
}

#[test]
fn exact_is_an_oracle_on_small_corpus_stages() {
    let mut proven = 0;
    let mut run = 0;
    for (name, stage) in corpus_stages() {
        if stage.nodes.len() > 24 {
            continue;
        }
        for m in &machines()[..2] {
            run += 1;
            if oracle(&name, &stage, m, 0.5).is_some_and(|r| r.optimal()) {
                proven += 1;
            }
        }
    }
    // Most small stages are solved to optimality well within the limit.
    assert!(run >= 10 && proven * 2 >= run, "{proven} of {run} proven");
}

/// One stage from random stack steps.
fn random_stage(st: &[support::Step]) -> Option<ScalarStage> {
    let (scalar, _) = lower(&one_stage(st)).ok()?;
    scalar.stages.into_iter().find(|s| s.nodes.len() <= 16)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    #[test]
    fn exact_is_an_oracle_on_random_small_stages(st in steps(true, 10), which in 0usize..4) {
        if let Some(stage) = random_stage(&st) {
            oracle("random", &stage, &machines()[which], 0.3);
        }
    }
}

/// No exact optimum is below the compiler's own lower bounds (compiler/src/sched/bounds.rs),
/// which follow SPEC section 3's shared buses (the owned-cycle bounds they replaced were
/// beaten by valid schedules: fig2 20 against 21, brdf1 12 against 13).
#[test]
fn no_exact_optimum_is_below_the_compilers_bounds() {
    for (name, stage) in corpus_stages() {
        if stage.nodes.len() > 24 {
            continue;
        }
        for m in machines() {
            let Ok(e) = exact::solve(&stage, &m, search_only(0.5), None) else {
                continue;
            };
            let b = sched::bounds::compute(&stage, &m);
            assert!(
                e.report.ii >= b.ii,
                "{name} on {}: II {} < bound {}",
                m.name,
                e.report.ii,
                b.ii
            );
            if e.report.ii == b.ii {
                assert!(
                    e.report.length >= b.length,
                    "{name} on {}: length {} < bound {}",
                    m.name,
                    e.report.length,
                    b.length
                );
            }
        }
    }
}

fn program(file: &str) -> Program {
    corpus()
        .into_iter()
        .find(|(n, _)| n == file)
        .map(|(_, p)| p)
        .unwrap_or_else(|| panic!("{file} in the corpus"))
}

#[test]
fn exact_bytecode_runs_like_the_interpreter() {
    let mut rng = Rng(0x05EE_D0FE_8AC7);
    for file in [
        "fig2.tsh",
        "bump-env.tsh",
        "brdf1.tsh",
        "glossy.tsh",
        "shadow1.tsh",
    ] {
        let p = program(file);
        for m in &machines()[..2] {
            let opts = Options {
                time_limit: Duration::from_millis(500),
                use_heuristic: true,
                copies: false,
                first_ii: None,
            };
            let (c, reports) =
                exact::compile_exact(&p, m, opts).unwrap_or_else(|e| panic!("{file}: {e}"));
            assert_eq!(reports.len(), c.schedules.len());
            for (st, s) in c.scalar.stages.iter().zip(&c.schedules) {
                verify(st, m, s).unwrap_or_else(|v| panic!("{file}: {v}"));
            }
            assert_vm_matches_naive(file, &p, &c.bytecode, &mut rng, 16);
        }
    }
}

#[test]
fn compile_exact_json_says_exact_optimal_and_gap() {
    let o = texshade(&[
        "compile",
        "tests/shaders/fig2.tsh",
        "--exact",
        "--time-limit",
        "2",
        "--emit",
        "json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let r = &v["exact"][0];
    // fig2 at the shared-bus optimum: 20 cycles. The heuristic reaches it too since the
    // shared-bus placer; the search proves it optimal, and a tie keeps the heuristic's.
    assert_eq!(r["ii"], 20);
    assert_eq!(r["length"], 20);
    assert!(
        r["source"] == "exact" || r["source"] == "heuristic",
        "{}",
        r["source"]
    );
    assert_eq!(v["optimal"], true);
    assert_eq!(v["gap"]["ii"], 0);
    assert_eq!(v["gap"]["length"], 0);
    assert_eq!(v["length"], 20);
    let text = texshade(&[
        "compile",
        "tests/shaders/fig2.tsh",
        "--exact",
        "--time-limit",
        "2",
    ]);
    assert!(text.status.success());
    assert!(
        stdout(&text).contains("fig2: II 20 (optimal), length 20 (optimal)"),
        "{}",
        stdout(&text)
    );
}

#[test]
fn compile_exact_bytecode_loads() {
    let o = texshade(&[
        "compile",
        "tests/shaders/bump-env.tsh",
        "--exact",
        "--time-limit",
        "1",
        "--emit",
        "asm",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stdout(&o).is_empty());
}

#[test]
fn time_limits_are_checked() {
    for (args, want) in [
        (&["--time-limit", "1"][..], "applies to --exact only"),
        (&["--exact", "--time-limit", "0"][..], "more than 0"),
        (&["--exact", "--time-limit", "nan"][..], "more than 0"),
        (&["--exact", "--target", "multipass"][..], "does not apply"),
        (&["--exact", "--emit", "glsl"][..], "does not apply"),
    ] {
        let mut a = vec!["compile", "tests/shaders/fig2.tsh"];
        a.extend_from_slice(args);
        let o = texshade(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
    }
}

/// docs/exact.md's table: every corpus stage on the four machines, heuristic against
/// exact at `TEXSHADE_EXACT_SECONDS` (default 2) per stage.
#[test]
#[ignore = "a sweep of minutes: TEXSHADE_EXACT_TABLE=1"]
fn table() {
    if std::env::var_os("TEXSHADE_EXACT_TABLE").is_none() {
        return;
    }
    let seconds: f64 = std::env::var("TEXSHADE_EXACT_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2.0);
    for m in machines() {
        // The stages compile schedules: a shader that does not fit is split into passes.
        let stages: Vec<(String, ScalarStage)> = corpus()
            .into_iter()
            .filter(|(n, _)| n.ends_with(".tsh"))
            .flat_map(|(name, p)| {
                let scalar = match texshade::compiler::compile(&p, &m) {
                    Ok(c) => c.scalar,
                    Err(_) => lower(&p).map(|l| l.0).unwrap_or_default(),
                };
                scalar
                    .stages
                    .into_iter()
                    .map(move |s| (format!("{name}:{}", s.name), s))
            })
            .collect();
        println!("\n### {m}\n");
        println!("| stage | ops | heuristic II / length | exact II / length | II bound | length bound at that II | proven | from | seconds |");
        println!("| --- | ---: | ---: | ---: | ---: | ---: | --- | --- | ---: |");
        let (mut ii_eq, mut len_eq, mut n) = (0, 0, 0);
        for (name, stage) in &stages {
            let opts = Options {
                time_limit: Duration::from_secs_f64(seconds),
                use_heuristic: true,
                copies: false,
                first_ii: None,
            };
            let h = sched::schedule(stage, &m).ok();
            let e = exact::solve(stage, &m, opts, h.as_ref());
            let hs = h
                .as_ref()
                .map_or("-".into(), |h| format!("{} / {}", h.ii, h.length));
            match e {
                Ok(e) => {
                    let r = &e.report;
                    n += 1;
                    if let Some(h) = &h {
                        ii_eq += usize::from(h.ii == r.ii);
                        len_eq += usize::from(h.ii == r.ii && h.length == r.length);
                    }
                    let proven = match (r.ii_optimal, r.length_optimal) {
                        (true, true) => "both",
                        (true, false) => "II",
                        _ => "no",
                    };
                    println!(
                        "| {name} | {} | {hs} | {} / {} | {} | {} | {proven} | {:?} | {:.2} |",
                        stage.nodes.len(),
                        r.ii,
                        r.length,
                        r.ii_lower_bound,
                        r.length_lower_bound,
                        r.source,
                        r.seconds
                    );
                }
                Err(err) => println!(
                    "| {name} | {} | {hs} | {err} | | | | | |",
                    stage.nodes.len()
                ),
            }
        }
        println!("\nheuristic II equal to the exact mode's: {ii_eq} of {n}; II and length equal: {len_eq} of {n}");
    }
}

/// Issue 16, item 5: is stress-chain's II below 72 reachable? Copy-free it is not (its
/// `b` components are read along 40-mad chains); with the search's copies, the least II
/// it finds in `TEXSHADE_EXACT_SECONDS` (default 60).
#[test]
#[ignore = "a search of a minute: TEXSHADE_EXACT_TABLE=1"]
fn stress_chain_with_copies() {
    if std::env::var_os("TEXSHADE_EXACT_TABLE").is_none() {
        return;
    }
    let seconds: f64 = std::env::var("TEXSHADE_EXACT_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let (_, stage) = corpus_stages()
        .into_iter()
        .find(|(n, _)| n.starts_with("stress-chain"))
        .expect("stress-chain");
    let m = Machine::default();
    let opts = Options {
        time_limit: Duration::from_secs_f64(seconds),
        use_heuristic: false,
        copies: true,
        first_ii: std::env::var("TEXSHADE_EXACT_FIRST_II")
            .ok()
            .and_then(|s| s.parse().ok()),
    };
    match exact::solve(&stage, &m, opts, None) {
        Ok(e) => {
            let copies = e
                .schedule
                .bundles
                .iter()
                .flat_map(|b| &b.ops)
                .filter(|o| o.origin == Origin::Copy)
                .count();
            println!("stress-chain with copies: {:?}; {copies} copies", e.report);
        }
        Err(err) => println!("stress-chain with copies: {err}"),
    }
}
