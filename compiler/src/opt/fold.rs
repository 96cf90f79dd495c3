//! Constant folding: an op, swizzle or mask whose operands are all constants becomes the
//! constant `vm::ops` computes for it, so the folder and every engine share one
//! definition of each op.

use texshade_vm::{ops, Value};

use crate::dag::{Dag, DagStage, Node};

/// Returns the new DAG and the number of nodes folded.
pub fn run(dag: &Dag) -> (Dag, usize) {
    let mut out = dag.clone();
    let mut folded = 0;
    for stage in &mut out.stages {
        let keep = vec![true; stage.len()];
        *stage = stage.rewrite(&keep, |s, n| match fold(s, &n) {
            Some(v) => {
                folded += 1;
                s.add(Node::constant(v))
            }
            None => s.add(n),
        });
    }
    (out, folded)
}

/// The constant value of `n`, when all its operands are constants of `s`.
pub fn fold(s: &DagStage, n: &Node) -> Option<Value> {
    let c = |i: usize| s.node(n.operands()[i]).const_value();
    match *n {
        Node::Op { op, shift, .. } => {
            let mut args = [Value::ZERO; 3];
            for (i, slot) in args.iter_mut().enumerate().take(op.arity()) {
                *slot = c(i)?;
            }
            Some(op.apply(args, shift))
        }
        Node::Swizzle { pattern, .. } => Some(ops::swizzle(c(0)?, pattern)),
        Node::Mask { mask, .. } => Some(ops::mask(c(0)?, c(1)?, mask)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front::builder::ProgramBuilder;

    #[test]
    fn folds_through_vm_ops_including_out_of_range_constants() {
        let mut b = ProgramBuilder::new();
        {
            let mut s = b.shader("k");
            // 3 clamps to 1 when pushed; (1 + 0.25) << 1 clamps to 1.
            s.constant1(3.0).constant1(0.25).shift(1).add().shift(0);
            s.constant4(0.1, 0.2, 0.3, 0.4).swizzle("abgr").mask("rg");
        }
        let p = b.finish().unwrap();
        let dag = crate::dag::build(&p).unwrap();
        let (opt, n) = run(&dag);
        assert_eq!(n, 3);
        let (opt, _) = crate::opt::dce::run(&opt);
        let st = &opt.stages[0];
        let r = st.results[0].unwrap();
        assert_eq!(
            st.node(r).const_value(),
            Some(Value::new(0.4, 0.3, 1.0, 1.0))
        );
    }
}
