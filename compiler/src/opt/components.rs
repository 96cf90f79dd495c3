//! Dead-component elimination: which of r, g, b, a of each node reach the output.
//!
//! Demands flow from the results back to the inputs, and from a stage's inputs back to
//! the results of the stages that feed them through `texgen`:
//!
//! * the fragment colour demands all four components (the output bus writes them all;
//!   a component that is a constant costs no op, which scalarisation sees);
//! * component-wise ops pass their demand to every operand; `dot3` reads r, g, b of
//!   both operands and `dot4` all four, and both produce a splat, as does a depth
//!   comparison, which reads component 0 of its depth operands;
//! * `swizzle` and `mask` remap demands onto the components they read;
//! * a texture sample at a `texgen` coordinate reads all four coordinates, `depth` reads
//!   z and w (z/w), `texcoord` reads just the components demanded of it.
//!
//! The pass itself rewrites what demands make trivial: a `mask` whose demanded
//! components all come from one operand is that operand, and a `swizzle` that is the
//! identity on its demanded components is its operand. Both are exact: every user
//! reads only demanded components, and on those the replacement has the same bits.

use std::collections::HashMap;

use texshade_vm::{Input, Op, StageId};

use crate::dag::{CoordSource, Dag, DagStage, Node};

/// Per stage (in `dag.stages` order), per node: bit i set when component i is read.
pub fn demands(dag: &Dag) -> Vec<Vec<u8>> {
    demands_and_results(dag).0
}

/// What each needed result must deliver, by (stage, index from the top).
pub type ResultDemands = HashMap<(StageId, u32), u8>;

/// [`demands`], and the demand on each stage result.
pub fn demands_and_results(dag: &Dag) -> (Vec<Vec<u8>>, ResultDemands) {
    let mut result_demand: HashMap<(StageId, u32), u8> = HashMap::new();
    if let Some(out) = dag.stages.get(dag.output) {
        result_demand.insert((out.id, 0), 0xF);
    }
    let mut all = vec![Vec::new(); dag.stages.len()];
    for (pos, stage) in dag.stages.iter().enumerate().rev() {
        let dem = stage_demands(stage, |i| {
            result_demand.get(&(stage.id, i)).copied().unwrap_or(0)
        });
        for id in stage.ids() {
            let d = dem[id.index()];
            if let Node::Input {
                input,
                coords: Some(CoordSource::Stage { stage: s, index }),
                ..
            } = *stage.node(id)
            {
                let reads = match input {
                    Input::TexCoord(_) => d,
                    Input::Depth(_) if d != 0 => 0b1100,
                    _ if d != 0 => 0xF,
                    _ => 0,
                };
                *result_demand.entry((s, index)).or_default() |= reads;
            }
        }
        all[pos] = dem;
    }
    (all, result_demand)
}

/// Demands within one stage, given the demand on each result index.
pub fn stage_demands(stage: &DagStage, result: impl Fn(u32) -> u8) -> Vec<u8> {
    let mut dem = vec![0u8; stage.len()];
    for (i, r) in stage.results.iter().enumerate() {
        if let Some(r) = r {
            dem[r.index()] |= result(i as u32);
        }
    }
    let ids: Vec<_> = stage.ids().collect();
    for &id in ids.iter().rev() {
        let d = dem[id.index()];
        if d == 0 {
            continue;
        }
        let node = *stage.node(id);
        match node {
            Node::Op { op, .. } => {
                let reads = match op {
                    Op::Dot3 => 0b0111,
                    Op::Dot4 => 0xF,
                    Op::Cmp(_) if stage.node(node.operands()[0]).is_depth() => 0b0001,
                    _ => d,
                };
                for a in node.operands() {
                    dem[a.index()] |= reads;
                }
            }
            Node::Swizzle { pattern, arg } => {
                for (i, &p) in pattern.iter().enumerate() {
                    if d & (1 << i) != 0 {
                        dem[arg.index()] |= 1 << (p & 3);
                    }
                }
            }
            Node::Mask { mask, args } => {
                dem[args[0].index()] |= d & !mask & 0xF;
                dem[args[1].index()] |= d & mask;
            }
            Node::Input { .. } | Node::Const(_) | Node::Param(_) => {}
        }
    }
    dem
}

/// Bypass masks and swizzles made trivial by the demands; the count bypassed.
pub fn run(dag: &Dag) -> (Dag, usize) {
    let dem = demands(dag);
    let mut out = dag.clone();
    let mut bypassed = 0;
    for (stage, dem) in out.stages.iter_mut().zip(&dem) {
        let keep = vec![true; stage.len()];
        let mut old = stage.ids();
        let next = stage.rewrite(&keep, |s, n| {
            let d = old.next().map_or(0xF, |id| dem[id.index()]);
            match n {
                Node::Mask { mask, args } if d & mask == 0 => {
                    bypassed += 1;
                    args[0]
                }
                Node::Mask { mask, args } if d & !mask & 0xF == 0 => {
                    bypassed += 1;
                    args[1]
                }
                Node::Swizzle { pattern, arg }
                    if (0..4).all(|i| d & (1 << i) == 0 || pattern[i] as usize == i) =>
                {
                    bypassed += 1;
                    arg
                }
                n => s.add(n),
            }
        });
        drop(old);
        *stage = next;
    }
    (out, bypassed)
}

/// Component lanes of computing nodes that nothing reads (a splat-producing dot product
/// or depth comparison counts as one lane).
pub fn dead_lanes(dag: &Dag) -> usize {
    let dem = demands(dag);
    let mut lanes = 0;
    for (stage, dem) in dag.stages.iter().zip(&dem) {
        for id in stage.ids() {
            let d = dem[id.index()];
            if let Node::Op { op, .. } = *stage.node(id) {
                let splat = matches!(op, Op::Dot3 | Op::Dot4)
                    || stage.node(stage.node(id).operands()[0]).is_depth();
                if !splat {
                    lanes += 4 - d.count_ones() as usize;
                } else if d == 0 {
                    lanes += 1;
                }
            }
        }
    }
    lanes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front::builder::ProgramBuilder;

    fn dag(f: impl FnOnce(&mut crate::front::builder::ShaderBuilder<'_>)) -> Dag {
        let mut b = ProgramBuilder::new();
        {
            let mut s = b.shader("t");
            f(&mut s);
        }
        crate::dag::build(&b.finish().unwrap()).unwrap()
    }

    #[test]
    fn dot3_reads_rgb_and_swizzle_remaps() {
        let d = dag(|s| {
            s.texture("a", 0).texture("b", 0).swizzle("aaab").dot3();
        });
        let dem = demands(&d);
        // %0 a, %1 b, %2 swizzle (r, g, b all read b.a), %3 dot3
        assert_eq!(dem[0], vec![0b0111, 0b1000, 0b0111, 0xF]);
    }

    #[test]
    fn mask_reading_one_side_is_bypassed() {
        let d = dag(|s| {
            s.texture("a", 0).texture("b", 0).mask("a").swizzle("aaaa");
        });
        let (opt, n) = run(&d);
        assert_eq!(n, 1);
        let (opt, _) = crate::opt::dce::run(&opt);
        assert_eq!(
            opt.to_text(),
            "stage t\n  %0 = texture b [set 0]\n  %1 = swizzle.aaaa %0\n  result 0 = %1\noutput t\n"
        );
    }
}
