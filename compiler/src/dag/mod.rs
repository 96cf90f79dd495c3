//! The expression DAG: the stack program rebuilt as values (the paper's section 6.5).
//!
//! [`build`] executes each stage symbolically: every access op becomes an input, constant
//! or param node, every computing op a node over its operands, and the stack ops
//! (`dup`, `pop`, `swap`, `pick`, `roll`), `base_light`/`base_param` and `shift` vanish
//! into the edges and into the nodes' fields. The graph of a stage is a petgraph
//! [`Graph`] whose edges run from an operand to its user, weighted by operand position.
//!
//! # Invariants
//!
//! * A stage's graph is built append-only: every operand of a node has a smaller index,
//!   so index order is a topological order. A pass never edits a graph; it builds a new
//!   one ([`DagStage::rewrite`]), so a [`NodeId`] is only ever used with the graph that
//!   made it.
//! * Hash-consing: no two nodes of a stage are equal. Inputs are keyed by what they read
//!   and where their coordinates come from; ops by op, shift and operands, with the
//!   operands of a commutative op ([`Op::is_commutative`]) in ascending order.
//! * A depth value is only ever an input node (`depth: true`), used only by a comparison
//!   op; the comparison yields a splat colour like every other op.
//! * Constants hold the clamped value the access op pushes.
//! * `results[i]` is entry `i` from the top of the stage's final stack, kept where the
//!   output (result 0 of the output stage) or a later `texgen` needs it, `None` elsewhere.
//!   Only stages that reach the output are kept, in the order they run.

mod build;
mod text;

pub use build::{build, DagError};
pub use text::DagDisplay;

use std::collections::HashMap;

use petgraph::graph::{Graph, NodeIndex};
use texshade_vm::{Input, Op, ParamId, Shift, StageId, Value};

pub use crate::scalar::CoordSource;

/// A node of one stage's graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(NodeIndex<u32>);

impl NodeId {
    pub fn index(self) -> usize {
        self.0.index()
    }
}

/// A value of the DAG.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// One distinct input over the input bus. `coords` is where the coordinates of a
    /// texture sample, texture coordinate or depth come from (`None` for lights and the
    /// vertex colour). A depth input holds one unclamped f32.
    Input {
        input: Input,
        coords: Option<CoordSource>,
        depth: bool,
    },
    /// A constant, as the bit patterns of its clamped components (so -0 and +0 differ).
    Const([u32; 4]),
    Param(ParamId),
    /// A computing op under a shift state. The first `op.arity()` operands are meaningful;
    /// the rest repeat the first so that equal nodes hash equal.
    Op {
        op: Op,
        shift: Shift,
        args: [NodeId; 3],
    },
    Swizzle {
        pattern: [u8; 4],
        arg: NodeId,
    },
    /// `mask P` a b: the components whose bit is set from `b` (`args[1]`), the rest from `a`.
    Mask {
        mask: u8,
        args: [NodeId; 2],
    },
}

impl Node {
    pub fn constant(v: Value) -> Node {
        Node::Const(v.to_bits())
    }

    /// The value of a constant node.
    pub fn const_value(&self) -> Option<Value> {
        match self {
            Node::Const(bits) => Some(Value(bits.map(f32::from_bits))),
            _ => None,
        }
    }

    pub fn is_depth(&self) -> bool {
        matches!(self, Node::Input { depth: true, .. })
    }

    /// The meaningful operands, bottom first.
    pub fn operands(&self) -> &[NodeId] {
        match self {
            Node::Input { .. } | Node::Const(_) | Node::Param(_) => &[],
            Node::Op { op, args, .. } => &args[..op.arity()],
            Node::Swizzle { arg, .. } => std::slice::from_ref(arg),
            Node::Mask { args, .. } => args,
        }
    }

    /// The same node with every operand replaced through `f`.
    pub fn map_operands(self, mut f: impl FnMut(NodeId) -> NodeId) -> Node {
        match self {
            Node::Op { op, shift, args } => Node::Op {
                op,
                shift,
                args: args.map(&mut f),
            },
            Node::Swizzle { pattern, arg } => Node::Swizzle {
                pattern,
                arg: f(arg),
            },
            Node::Mask { mask, args } => Node::Mask {
                mask,
                args: args.map(f),
            },
            leaf => leaf,
        }
    }

    /// The canonical form used for hash-consing: unused operands repeat the first, and
    /// the two operands of a commutative op are in ascending order (exact: IEEE `+`,
    /// `*`, `==` and `!=` give the same bits in either order).
    fn canonical(self) -> Node {
        match self {
            Node::Op {
                op,
                shift,
                mut args,
            } => {
                let n = op.arity();
                for i in n..3 {
                    args[i] = args[0];
                }
                if op.is_commutative() && args[1] < args[0] {
                    args.swap(0, 1);
                    if n < 3 {
                        args[2] = args[0];
                    }
                }
                Node::Op { op, shift, args }
            }
            other => other,
        }
    }
}

/// One stage of the DAG.
#[derive(Clone, Debug)]
pub struct DagStage {
    pub id: StageId,
    pub name: String,
    graph: Graph<Node, u8>,
    interned: HashMap<Node, NodeId>,
    /// `results[i]`: entry `i` from the top of the final stack, where needed.
    pub results: Vec<Option<NodeId>>,
}

impl DagStage {
    pub fn new(id: StageId, name: &str) -> DagStage {
        DagStage {
            id,
            name: name.to_string(),
            graph: Graph::new(),
            interned: HashMap::new(),
            results: Vec::new(),
        }
    }

    /// Add `node` (hash-consed: an equal node already present is returned instead).
    /// Its operands must be nodes of this stage.
    pub fn add(&mut self, node: Node) -> NodeId {
        let node = node.canonical();
        if let Some(&id) = self.interned.get(&node) {
            return id;
        }
        let id = NodeId(self.graph.add_node(node));
        for (pos, &arg) in node.operands().iter().enumerate() {
            self.graph.add_edge(arg.0, id.0, pos as u8);
        }
        self.interned.insert(node, id);
        id
    }

    pub fn node(&self, id: NodeId) -> &Node {
        &self.graph[id.0]
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.graph.node_count()
    }

    pub fn is_empty(&self) -> bool {
        self.graph.node_count() == 0
    }

    /// Every node, in topological (index) order.
    pub fn ids(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.graph.node_indices().map(NodeId)
    }

    /// Number of computing nodes (ops, swizzles, masks).
    pub fn op_count(&self) -> usize {
        self.graph
            .node_weights()
            .filter(|n| !n.operands().is_empty())
            .count()
    }

    pub fn graph(&self) -> &Graph<Node, u8> {
        &self.graph
    }

    /// Which nodes reach a result.
    pub fn live(&self) -> Vec<bool> {
        let mut live = vec![false; self.len()];
        for r in self.results.iter().flatten() {
            live[r.index()] = true;
        }
        for id in self.ids().collect::<Vec<_>>().into_iter().rev() {
            if live[id.index()] {
                for a in self.node(id).operands() {
                    live[a.index()] = true;
                }
            }
        }
        live
    }

    /// Build a new stage by visiting the nodes in order: `f` gets the new stage and the
    /// old node with its operands already mapped, and returns the node that stands for
    /// it (usually `stage.add(node)`). Nodes for which `keep` is false are skipped (no
    /// kept node may use them). The results are mapped.
    pub fn rewrite(
        &self,
        keep: &[bool],
        mut f: impl FnMut(&mut DagStage, Node) -> NodeId,
    ) -> DagStage {
        let mut out = DagStage::new(self.id, &self.name);
        let mut map: Vec<Option<NodeId>> = vec![None; self.len()];
        for id in self.ids() {
            if !keep.get(id.index()).copied().unwrap_or(true) {
                continue;
            }
            // Operands of a kept node are kept and earlier, so already mapped; the
            // fallback only guards against a caller breaking that rule.
            let node = self
                .node(id)
                .map_operands(|a| map[a.index()].unwrap_or(NodeId(NodeIndex::new(0))));
            map[id.index()] = Some(f(&mut out, node));
        }
        out.results = self
            .results
            .iter()
            .map(|r| r.and_then(|r| map[r.index()]))
            .collect();
        out
    }
}

/// The whole program as DAG stages, in the order they run.
#[derive(Clone, Debug)]
pub struct Dag {
    pub stages: Vec<DagStage>,
    /// Index into `stages` of the stage whose result 0 is the fragment colour.
    pub output: usize,
    /// Texture and param names, for printing.
    pub textures: Vec<String>,
    pub params: Vec<String>,
}

impl Dag {
    /// The position in `stages` of program stage `id`.
    pub fn position(&self, id: StageId) -> Option<usize> {
        self.stages.iter().position(|s| s.id == id)
    }

    /// Total nodes over all stages.
    pub fn node_count(&self) -> usize {
        self.stages.iter().map(DagStage::len).sum()
    }

    /// Total computing nodes over all stages.
    pub fn op_count(&self) -> usize {
        self.stages.iter().map(DagStage::op_count).sum()
    }
}

impl Dag {
    /// Keep only what reaches the fragment colour: a result no later stage reads (and that
    /// is not the output) becomes `None`, and a stage none of whose results is needed is
    /// dropped. Nodes are left alone (dead-code elimination removes them). Returns the
    /// number of stages dropped.
    pub fn prune_stages(&mut self) -> usize {
        let mut needed: HashMap<StageId, Vec<u32>> = HashMap::new();
        if let Some(out) = self.stages.get(self.output) {
            needed.insert(out.id, vec![0]);
        }
        let mut keep = vec![false; self.stages.len()];
        for pos in (0..self.stages.len()).rev() {
            let stage = &mut self.stages[pos];
            let Some(want) = needed.get(&stage.id) else {
                continue;
            };
            keep[pos] = true;
            for (i, r) in stage.results.iter_mut().enumerate() {
                if !want.contains(&(i as u32)) {
                    *r = None;
                }
            }
            let live = stage.live();
            for id in stage.ids() {
                if let (
                    true,
                    Node::Input {
                        coords: Some(CoordSource::Stage { stage: s, index }),
                        ..
                    },
                ) = (live[id.index()], *stage.node(id))
                {
                    let e = needed.entry(s).or_default();
                    if !e.contains(&index) {
                        e.push(index);
                    }
                }
            }
        }
        let out_id = self.stages.get(self.output).map(|s| s.id);
        let before = self.stages.len();
        let mut i = 0;
        self.stages.retain(|_| {
            i += 1;
            keep[i - 1]
        });
        self.output = out_id.and_then(|id| self.position(id)).unwrap_or(0);
        before - self.stages.len()
    }
}
