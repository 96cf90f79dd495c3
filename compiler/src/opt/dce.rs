//! Dead-code elimination: drop every node that reaches no needed result, every result
//! that neither the output nor a later `texgen` reads, and every stage left with none.

use crate::dag::Dag;

/// Returns the new DAG and the number of nodes removed.
pub fn run(dag: &Dag) -> (Dag, usize) {
    let mut out = dag.clone();
    let before = out.node_count();
    out.prune_stages();
    for stage in &mut out.stages {
        let live = stage.live();
        *stage = stage.rewrite(&live, |s, n| s.add(n));
    }
    let removed = before - out.node_count();
    (out, removed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front::builder::ProgramBuilder;

    #[test]
    fn popped_values_and_unread_stages_go() {
        let mut b = ProgramBuilder::new();
        b.shader("unused").texture("a", 0);
        {
            let mut s = b.shader("main");
            s.texture("a", 0).texture("b", 0).add().pop();
            s.texture("c", 0).texture("d", 0).pop();
        }
        let p = b.finish().unwrap();
        let dag = crate::dag::build(&p).unwrap();
        assert_eq!(dag.stages.len(), 1, "the stage nobody reads is dropped");
        let (opt, removed) = run(&dag);
        // a, b, a+b and d are dead; c stays (results below the top are not needed).
        assert_eq!(removed, 4);
        assert_eq!(opt.stages[0].len(), 1);
    }
}
