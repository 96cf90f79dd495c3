//! Exact optimisation passes over the DAG, run to a fixed point.
//!
//! Every pass takes a [`Dag`] and builds a new one (the graphs are append-only, see
//! [`crate::dag`]), reporting how much it removed. No pass may change a single result
//! bit for any input (SPEC section 1); each rule of [`simplify`] carries its argument,
//! and the tests check every rule against the naive interpreter.
//!
//! * [`fold`]: constant folding through `vm::ops` (never re-implemented arithmetic).
//! * [`simplify`]: exact algebraic identities.
//! * [`components`]: which of r, g, b, a of each node reach the output; bypasses
//!   swizzles and masks whose demanded components come straight from one operand.
//! * [`dce`]: dead-code elimination (nodes and whole stages that reach no result).

pub mod components;
pub mod dce;
pub mod fold;
pub mod simplify;

use crate::dag::Dag;

/// What one pass removed over the whole fixed-point run (for `--stats`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PassStats {
    pub pass: &'static str,
    /// Nodes removed or replaced by simpler ones.
    pub removed: usize,
    /// How many times the pass ran.
    pub runs: usize,
    /// For `dead-components`: component lanes of computing nodes that no output reads
    /// in the final DAG (they cost no scalar op). 0 for the other passes.
    pub lanes: usize,
}

type Pass = fn(&Dag) -> (Dag, usize);

const PASSES: [(&str, Pass); 4] = [
    ("constant-fold", fold::run),
    ("simplify", simplify::run),
    ("dead-components", components::run),
    ("dead-code", dce::run),
];

/// Upper bound on rounds; each productive round removes at least one node, so a DAG of
/// n nodes settles within n rounds, but a bound keeps a bug from looping forever.
const MAX_ROUNDS: usize = 64;

/// Run every pass until none changes anything.
pub fn optimise(dag: &Dag) -> (Dag, Vec<PassStats>) {
    let mut stats: Vec<PassStats> = PASSES
        .iter()
        .map(|&(pass, _)| PassStats {
            pass,
            removed: 0,
            runs: 0,
            lanes: 0,
        })
        .collect();
    let mut dag = dag.clone();
    for _ in 0..MAX_ROUNDS {
        let mut changed = false;
        for (stat, (_, pass)) in stats.iter_mut().zip(PASSES) {
            let (next, removed) = pass(&dag);
            dag = next;
            stat.removed += removed;
            stat.runs += 1;
            changed |= removed > 0;
        }
        if !changed {
            break;
        }
    }
    if let Some(s) = stats.iter_mut().find(|s| s.pass == "dead-components") {
        s.lanes = components::dead_lanes(&dag);
    }
    (dag, stats)
}
