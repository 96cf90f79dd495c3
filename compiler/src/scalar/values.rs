//! Dense numbers for a stage's values (nodes, input components, constants, params), so
//! that per-value state lives in vectors indexed by a typed [`Value`] rather than in
//! ordered maps keyed by [`Operand`].
//!
//! Invariant: the numbers run in [`Operand`] order (nodes, then each input's four
//! components, then constants, then the params read, each in index order), so walking
//! values by number visits them as an ordered map keyed by operand would. The
//! scheduler's decisions depend on that order.

use texshade_vm::ParamId;

use super::{Operand, ScalarStage};
use crate::entity::{EntityRef, PrimaryMap};

crate::entity::entity_ref! {
    /// The dense number of one value of a stage (see [`Values`]).
    pub struct Value, "v";
}

/// The numbering of one stage's values.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Values {
    inputs_at: usize,
    consts_at: usize,
    params_at: usize,
    /// The distinct params the stage reads, sorted.
    params: Vec<ParamId>,
    /// The operand of each number.
    operands: PrimaryMap<Value, Operand>,
}

impl Values {
    /// Every node, every component of every input, every constant, and the components
    /// of the params the stage reads; sized by what is read too, so that no operand of
    /// the stage falls outside its range.
    pub fn new(stage: &ScalarStage) -> Values {
        let reads = stage
            .nodes
            .iter()
            .flat_map(|n| n.args[..n.op.arity()].iter().copied())
            .chain(stage.results.iter().flatten().flatten().copied());
        let (mut nodes, mut inputs, mut consts) =
            (stage.nodes.len(), stage.inputs.len(), stage.consts.len());
        let mut params = Vec::new();
        for o in reads {
            match o {
                Operand::Node(i) => nodes = nodes.max(i as usize + 1),
                Operand::Input { input, .. } => inputs = inputs.max(input as usize + 1),
                Operand::Const(c) => consts = consts.max(c as usize + 1),
                Operand::Param { param, .. } => params.push(param),
            }
        }
        params.sort();
        params.dedup();
        let mut operands = PrimaryMap::new();
        for i in 0..nodes as u32 {
            operands.push(Operand::Node(i));
        }
        for input in 0..inputs as u16 {
            for comp in 0..4u8 {
                operands.push(Operand::Input { input, comp });
            }
        }
        for c in 0..consts as u16 {
            operands.push(Operand::Const(c));
        }
        for &param in &params {
            for comp in 0..4u8 {
                operands.push(Operand::Param { param, comp });
            }
        }
        debug_assert!(operands
            .values()
            .zip(operands.values().skip(1))
            .all(|(a, b)| a < b));
        Values {
            inputs_at: nodes,
            consts_at: nodes + 4 * inputs,
            params_at: nodes + 4 * inputs + consts,
            params,
            operands,
        }
    }

    pub fn len(&self) -> usize {
        self.operands.len()
    }

    pub fn is_empty(&self) -> bool {
        self.operands.is_empty()
    }

    /// The number of `o`, an operand of the stage the numbering was made for.
    #[inline]
    pub fn of(&self, o: Operand) -> Value {
        Value::new(match o {
            Operand::Node(i) => i as usize,
            Operand::Input { input, comp } => self.inputs_at + 4 * input as usize + comp as usize,
            Operand::Const(c) => self.consts_at + c as usize,
            Operand::Param { param, comp } => {
                let k = self.params.binary_search(&param).unwrap_or(0);
                self.params_at + 4 * k + comp as usize
            }
        })
    }

    /// True for the constants and params (numbered last).
    #[inline]
    pub fn is_preload(&self, v: Value) -> bool {
        v.index() >= self.consts_at
    }

    /// The operand numbered `v`.
    #[inline]
    pub fn operand(&self, v: Value) -> Operand {
        self.operands[v]
    }

    /// (number, operand), in number (= operand) order.
    pub fn iter(&self) -> impl Iterator<Item = (Value, Operand)> + '_ {
        self.operands.iter().map(|(v, &o)| (v, o))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scalar::fixtures::{inp, node, param, tex};
    use texshade_vm::ScalarOp;

    /// Two inputs, two constants, nodes reading param 5 and param 2.
    fn stage() -> ScalarStage {
        ScalarStage {
            name: "t".into(),
            inputs: vec![tex(0), tex(1)],
            consts: vec![0.5, 0.25],
            nodes: vec![
                node(ScalarOp::Add, &[param(5, 1), inp(1, 2)], Some(0)),
                node(ScalarOp::Add, &[Operand::Node(0), param(2, 0)], Some(0)),
            ],
            results: vec![[Some(Operand::Node(1)), None, None, None]],
            ..ScalarStage::default()
        }
    }

    #[test]
    fn numbers_run_in_operand_order() {
        let st = stage();
        let values = Values::new(&st);
        // 2 nodes, 8 input components, 2 constants, 2 params x 4 components.
        assert_eq!(values.len(), 2 + 8 + 2 + 8);
        let ops: Vec<Operand> = values.iter().map(|(_, o)| o).collect();
        assert!(ops.windows(2).all(|w| w[0] < w[1]));
        for (v, o) in values.iter() {
            assert_eq!(values.of(o), v);
            let preload = matches!(o, Operand::Const(_) | Operand::Param { .. });
            assert_eq!(values.is_preload(v), preload);
            assert_eq!(values.operand(v), o);
        }
    }

    #[test]
    fn params_are_numbered_by_id_not_first_use() {
        let values = Values::new(&stage());
        let p2 = values.of(Operand::Param {
            param: ParamId(2),
            comp: 3,
        });
        let p5 = values.of(Operand::Param {
            param: ParamId(5),
            comp: 0,
        });
        assert_eq!((p2.index(), p5.index()), (12 + 3, 12 + 4));
    }
}
