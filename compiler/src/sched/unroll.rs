//! A schedule with modulo variable expansion ([`crate::regalloc::mve`]): the kernel
//! unrolled `k` times, fragment `f` running copy `f mod k`. Every copy has the same ops,
//! cycles, transfers and preloads as the schedule itself (copy 0); only the registers of
//! the written values differ. [`Schedule::copy`] gives copy `j` as a plain schedule, a
//! complete straight-line program for one fragment.
//!
//! The placer and the rebalancer count a bank's read ports per row of the II circle by
//! distinct *values*: a value read twice in one row is one port. That holds when values
//! live at most II; with expansion fragment `f`'s `v` read at `c + II` and fragment
//! `f + 1`'s `v` read at `c` are two registers, so [`reads_fit`] counts again, by
//! (value, cycle), before an expanded timing is allocated.

use std::collections::BTreeSet;

use serde::Serialize;

use super::{Arrival, Bundle, OutputTransfer, Schedule};
use crate::entity::EntityRef;
use crate::machine::Machine;
use crate::scalar::{Operand, ScalarStage};
use crate::timing::Timing;

/// The registers of copies `1..unroll` of an expanded schedule.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Expansion {
    /// Copies of the kernel: fragment `f` runs copy `f mod unroll`.
    pub unroll: u32,
    /// Copies `1..unroll`: the schedule's bundles, arrivals and outputs with that copy's
    /// registers (everything else equal to copy 0's).
    pub copies: Vec<CopyRegs>,
}

/// One copy of the kernel: the schedule's ops and transfers with its own registers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CopyRegs {
    pub bundles: Vec<Bundle>,
    pub arrivals: Vec<Arrival>,
    pub outputs: Vec<OutputTransfer>,
}

impl Schedule {
    /// Copies of the kernel (1 without expansion).
    pub fn unroll(&self) -> u32 {
        self.expansion.as_ref().map_or(1, |e| e.unroll.max(1))
    }

    /// Copy `j mod unroll` as a plain schedule (no expansion): the program fragment `j`
    /// runs.
    pub fn copy(&self, j: u32) -> Schedule {
        let mut s = self.clone();
        s.expansion = None;
        if let Some(e) = &self.expansion {
            let j = j % e.unroll.max(1);
            if let Some(c) = j.checked_sub(1).and_then(|i| e.copies.get(i as usize)) {
                s.bundles = c.bundles.clone();
                s.arrivals = c.arrivals.clone();
                s.outputs = c.outputs.clone();
            }
        }
        s
    }

    /// An expanded schedule from its copies, each built as a plain schedule (copy 0
    /// first); `None` for a single copy.
    pub(crate) fn expanded(mut copies: Vec<Schedule>) -> Option<Schedule> {
        if copies.len() < 2 {
            return copies.pop();
        }
        let unroll = copies.len() as u32;
        let rest = copies
            .drain(1..)
            .map(|s| CopyRegs {
                bundles: s.bundles,
                arrivals: s.arrivals,
                outputs: s.outputs,
            })
            .collect();
        let mut s = copies.pop()?;
        s.expansion = Some(Expansion {
            unroll,
            copies: rest,
        });
        Some(s)
    }
}

/// Do the reads of `timing` fit the banks' read ports when each fragment's written
/// values are registers of their own (see the module doc)? Preloads are one register
/// for every fragment: a row reading one twice pays once. `Err` names the row.
pub(crate) fn reads_fit(
    stage: &ScalarStage,
    timing: &Timing,
    ii: u32,
    machine: &Machine,
) -> Result<(), String> {
    let ii = ii.max(1);
    let banks = machine.register_banks as usize;
    // (row, bank) -> distinct (value, cycle or MAX for a preload).
    let mut reads: Vec<BTreeSet<(u32, u32)>> = vec![BTreeSet::new(); ii as usize * banks];
    let values = &timing.values;
    let mut read = |o: Operand, cycle: u32| {
        let v = values.of(o);
        let bank = timing.bank[v].unwrap_or(0) as usize;
        let when = if values.is_preload(v) {
            u32::MAX
        } else {
            cycle
        };
        let row = (cycle % ii) as usize;
        if let Some(set) = reads.get_mut(row * banks + bank.min(banks - 1)) {
            set.insert((v.index() as u32, when));
        }
    };
    for (i, n) in stage.nodes.iter().enumerate() {
        for &a in &n.args[..n.op.arity()] {
            read(a, timing.issue[i]);
        }
    }
    for (r, res) in stage.results.iter().enumerate() {
        for &o in res.iter().flatten() {
            read(o, timing.output[r]);
        }
    }
    for (k, set) in reads.iter().enumerate() {
        if set.len() as u32 > machine.read_ports {
            return Err(format!(
                "{} registers of bank {} read in row {} of the II circle once every fragment's \
                 values have registers of their own",
                set.len(),
                k % banks,
                k / banks
            ));
        }
    }
    Ok(())
}
