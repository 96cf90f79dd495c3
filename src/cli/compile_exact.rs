//! `texshade compile --exact [--time-limit S]`: the exact mode of
//! [`texshade_compiler::exact`] in place of the heuristic schedules, with what it proved.

use std::fmt::Write;
use std::time::Duration;

use texshade_compiler::exact::{self, Found, Options, Report};
use texshade_compiler::machine::Machine;
use texshade_compiler::Compiled;

use super::source::Source;
use super::Failure;

/// The longest `--time-limit` taken: a day.
const MAX_SECONDS: f64 = 86_400.0;

/// `--exact` and `--time-limit` apply to the VLIW target only.
pub fn check_target(exact: bool, time_limit: Option<f64>, target: &str) -> Result<(), Failure> {
    if (exact || time_limit.is_some()) && target != "vliw" {
        return Err(Failure::Usage(format!(
            "error: --exact schedules for the VLIW machine; it does not apply to --target {target}"
        )));
    }
    Ok(())
}

/// The search options, `None` without `--exact`.
pub fn options(exact: bool, time_limit: Option<f64>) -> Result<Option<Options>, Failure> {
    let limit = match time_limit {
        None => None,
        Some(s) if s.is_finite() && s > 0.0 && s <= MAX_SECONDS => Some(Duration::from_secs_f64(s)),
        Some(s) => {
            return Err(Failure::Usage(format!(
                "error: --time-limit {s}: expected seconds, more than 0 and at most {MAX_SECONDS}"
            )))
        }
    };
    if !exact {
        return match limit {
            Some(_) => Err(Failure::Usage(
                "error: --time-limit applies to --exact only".into(),
            )),
            None => Ok(None),
        };
    }
    let mut o = Options::default();
    if let Some(l) = limit {
        o.time_limit = l;
    }
    Ok(Some(o))
}

/// What `compile` writes from: the source, the compiled program, the checked program,
/// and the exact mode's reports (`None` without `--exact`).
pub type Compilation = (Source, Compiled, texshade_vm::Program, Option<Vec<Report>>);

/// Parse, check and compile `file` with the exact mode.
pub fn compile_file(file: &str, machine: &Machine, opts: Options) -> Result<Compilation, Failure> {
    let source = Source::read(file)?;
    let (program, _info) = source.program(&machine.limits())?;
    let (compiled, reports) = exact::compile_exact(&program, machine, opts)
        .map_err(|e| Failure::Error(format!("error: {}: {e}", source.name)))?;
    Ok((source, compiled, program, Some(reports)))
}

/// One line per stage after the schedules: what was found and what was proved.
pub fn text(reports: &[Report]) -> String {
    let mut out = String::from("\nexact mode (copy-free schedules searched; see docs/exact.md):\n");
    for r in reports {
        let claim = |optimal: bool, lb: u32| {
            if optimal {
                "optimal".to_string()
            } else {
                format!("lower bound {lb}")
            }
        };
        let _ = writeln!(
            out,
            "  {}: II {} ({}), length {} ({}), from the {} search, {:.2} s of {:.1} s, heuristic II {} length {}",
            r.stage,
            r.ii,
            claim(r.ii_optimal, r.ii_lower_bound),
            r.length,
            claim(r.length_optimal, r.length_lower_bound),
            match r.source {
                Found::Exact => "exact",
                Found::Heuristic => "heuristic",
            },
            r.seconds,
            r.time_limit_seconds,
            r.heuristic_ii.map_or("-".into(), |v| v.to_string()),
            r.heuristic_length.map_or("-".into(), |v| v.to_string()),
        );
    }
    out
}

/// `exact` (one report per stage) and `optimal` (every stage proven) in the JSON form.
pub fn add_json(v: &mut serde_json::Value, reports: &[Report]) {
    if let Some(o) = v.as_object_mut() {
        o.insert(
            "exact".into(),
            serde_json::to_value(reports).unwrap_or(serde_json::Value::Null),
        );
        o.insert(
            "optimal".into(),
            serde_json::json!(reports.iter().all(|r| r.optimal())),
        );
        o.insert(
            "gap".into(),
            serde_json::json!({
                "ii": reports.iter().map(|r| r.ii_gap).sum::<u32>(),
                "length": reports.iter().map(|r| r.length_gap).sum::<u32>(),
            }),
        );
    }
}
