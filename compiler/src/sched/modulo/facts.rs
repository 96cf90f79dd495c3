//! What the placer derives from a stage's operands alone (the values' numbers, each
//! reader's distinct operands, each value's readers), and the memo one schedule search
//! keeps of it and of the preloads' banks from one placement of a stage to the next.

use std::cell::RefCell;
use std::sync::Arc;

use super::super::distinct;
use crate::entity::SecondaryMap;
use crate::scalar::{Operand, ResultValue, ScalarNode, ScalarStage, Value, Values};

/// What one schedule search keeps from one placement of a stage for the next placement
/// of the same stage on the same machine (the list schedule and the first II place the
/// same stage):
///
/// * the banks `Placer::place_preloads` chose (the colouring was a sixth of shadow4's
///   schedule). It reads only the stage's operands and the machine, never II or the
///   table; debug builds recompute it on every reuse and check that it agrees;
/// * the value numbers, operand lists and readers, which depend on the operands alone.
#[derive(Debug, Default)]
pub struct PreloadMemo {
    pub(super) banks: RefCell<Option<PreloadBanks>>,
    pub(super) facts: RefCell<Option<StageFacts>>,
}

/// The operands of a stage: what the memo's entries are for.
#[derive(Debug)]
pub(super) struct StageKey {
    nodes: Vec<ScalarNode>,
    results: Vec<ResultValue>,
    inputs: usize,
    consts: usize,
}

impl StageKey {
    pub(super) fn new(stage: &ScalarStage) -> StageKey {
        StageKey {
            nodes: stage.nodes.clone(),
            results: stage.results.clone(),
            inputs: stage.inputs.len(),
            consts: stage.consts.len(),
        }
    }

    pub(super) fn is_for(&self, stage: &ScalarStage) -> bool {
        self.inputs == stage.inputs.len()
            && self.consts == stage.consts.len()
            && self.nodes == stage.nodes
            && self.results == stage.results
    }
}

#[derive(Debug)]
pub(super) struct PreloadBanks {
    pub(super) key: StageKey,
    /// Per value number: the bank (preloads only), and the values per bank.
    pub(super) bank: SecondaryMap<Value, Option<u8>>,
    pub(super) load: Vec<u32>,
}

/// What the placer derives from a stage's operands alone.
#[derive(Debug)]
pub(super) struct StageFacts {
    pub(super) key: StageKey,
    pub(super) ids: Arc<Values>,
    /// The distinct operands of each reader (node, then result), in first-use order.
    pub(super) lists: Vec<Vec<Operand>>,
    /// The same lists as value numbers.
    pub(super) list_ids: Vec<Vec<Value>>,
    /// Per value: the readers' entries in `lists`.
    pub(super) readers: SecondaryMap<Value, Vec<u32>>,
}

impl StageFacts {
    pub(super) fn new(stage: &ScalarStage) -> StageFacts {
        let ids = Arc::new(Values::new(stage));
        let lists: Vec<Vec<Operand>> = stage
            .nodes
            .iter()
            .map(|n| distinct(n.args[..n.op.arity()].iter().copied()))
            .chain(
                stage
                    .results
                    .iter()
                    .map(|r| distinct(r.iter().flatten().copied())),
            )
            .collect();
        let list_ids: Vec<Vec<Value>> = lists
            .iter()
            .map(|l| l.iter().map(|&o| ids.of(o)).collect())
            .collect();
        let mut readers = SecondaryMap::with_len(ids.len(), Vec::new());
        for (k, list) in lists.iter().enumerate() {
            for &o in list {
                readers[ids.of(o)].push(k as u32);
            }
        }
        StageFacts {
            key: StageKey::new(stage),
            ids,
            lists,
            list_ids,
            readers,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scalar::fixtures::{blend, inp, param};

    #[test]
    fn readers_are_the_lists_that_name_a_value() {
        let st = blend();
        let f = StageFacts::new(&st);
        // Nodes, then the one result.
        assert_eq!(f.lists.len(), st.nodes.len() + 1);
        assert_eq!(f.lists[0], [inp(0, 0), inp(1, 0), Operand::Const(0)]);
        for (k, (list, ids)) in f.lists.iter().zip(&f.list_ids).enumerate() {
            for (&o, &v) in list.iter().zip(ids) {
                assert_eq!(f.ids.of(o), v);
                assert!(f.readers[v].contains(&(k as u32)));
            }
        }
        // The constant is read by the four mads, param 0.r by one mul.
        assert_eq!(f.readers[f.ids.of(Operand::Const(0))], [0, 2, 4, 6]);
        assert_eq!(f.readers[f.ids.of(param(0, 0))], [1]);
    }

    #[test]
    fn a_key_is_for_its_stage_only() {
        let st = blend();
        let key = StageKey::new(&st);
        assert!(key.is_for(&st));
        let mut other = st.clone();
        other.nodes.pop();
        assert!(!key.is_for(&other));
    }
}
