//! The stable text form of the DAG (one node per line, for golden tests) and its dot form.

use std::fmt;

use petgraph::dot::Dot;
use petgraph::graph::{Graph, NodeIndex};
use texshade_vm::program::COMPONENTS;
use texshade_vm::{Input, Value};

use super::{CoordSource, Dag, DagStage, Node, NodeId};

/// Formats a [`Dag`]:
///
/// ```text
/// stage fig2
///   %0 = texture a [set 0]
///   %2 = modulate %0, %1
///   %5 = add.s1 %3, %4
///   result 0 = %12
/// output fig2
/// ```
pub struct DagDisplay<'a>(pub &'a Dag);

impl Dag {
    /// The stable text form.
    pub fn to_text(&self) -> String {
        DagDisplay(self).to_string()
    }

    /// A Graphviz rendering of every stage, with the `texgen` edges between stages.
    pub fn to_dot(&self) -> String {
        let mut g: Graph<String, String> = Graph::new();
        let mut index: Vec<Vec<NodeIndex>> = Vec::new();
        for stage in &self.stages {
            let mut ids = Vec::with_capacity(stage.len());
            for id in stage.ids() {
                let label = format!("{}: {}", stage.name, self.node_text(stage, id));
                let n = g.add_node(label);
                for (pos, a) in stage.node(id).operands().iter().enumerate() {
                    g.add_edge(ids[a.index()], n, pos.to_string());
                }
                ids.push(n);
            }
            index.push(ids);
        }
        for (pos, stage) in self.stages.iter().enumerate() {
            for id in stage.ids() {
                let Node::Input {
                    coords: Some(CoordSource::Stage { stage: s, index: i }),
                    ..
                } = *stage.node(id)
                else {
                    continue;
                };
                let from = self.position(s).and_then(|p| {
                    let r = self.stages[p].results.get(i as usize).copied().flatten()?;
                    Some(index[p][r.index()])
                });
                if let Some(from) = from {
                    g.add_edge(from, index[pos][id.index()], format!("texgen {i}"));
                }
            }
        }
        format!("{}", Dot::new(&g))
    }

    fn node_text(&self, stage: &DagStage, id: NodeId) -> String {
        let name = |names: &[String], i: u16| names.get(i as usize).cloned().unwrap_or_default();
        let coord_text = |c: Option<CoordSource>| match c {
            Some(CoordSource::Interpolated(set)) => format!(" [set {set}]"),
            Some(CoordSource::Stage { stage: s, index }) => {
                let n = self
                    .position(s)
                    .map_or(format!("#{}", s.0), |p| self.stages[p].name.clone());
                format!(" [{n} result {index}]")
            }
            None => String::new(),
        };
        let args = |a: &[NodeId]| {
            a.iter()
                .map(|a| format!("%{}", a.index()))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let body = match *stage.node(id) {
            Node::Input {
                input,
                coords,
                depth,
            } => {
                let c = coord_text(coords);
                match input {
                    Input::Texture { tex, .. } if depth => {
                        format!("depth_texture {}{c}", name(&self.textures, tex.0))
                    }
                    Input::Texture { tex, .. } => {
                        format!("texture {}{c}", name(&self.textures, tex.0))
                    }
                    Input::TexCoord(_) => format!("texcoord{c}"),
                    Input::Depth(_) => format!("depth{c}"),
                    Input::Lighting(l) => format!("lighting {l}"),
                    Input::Color => "color".to_string(),
                }
            }
            Node::Const(bits) => format!("const {}", const_text(Value(bits.map(f32::from_bits)))),
            Node::Param(p) => format!("param {}", name(&self.params, p.0)),
            Node::Op {
                op,
                shift,
                args: ref a,
            } => {
                let s = if shift.get() == 0 {
                    String::new()
                } else {
                    format!(".s{}", shift.get())
                };
                format!("{}{s} {}", op.name(), args(&a[..op.arity()]))
            }
            Node::Swizzle { pattern, arg } => {
                let p: String = pattern
                    .iter()
                    .map(|&i| COMPONENTS[i as usize & 3])
                    .collect();
                format!("swizzle.{p} {}", args(&[arg]))
            }
            Node::Mask { mask, args: a } => {
                let p: String = (0..4)
                    .filter(|i| mask & (1 << i) != 0)
                    .map(|i| COMPONENTS[i])
                    .collect();
                format!("mask.{p} {}", args(&a))
            }
        };
        format!("%{} = {body}", id.index())
    }
}

/// `-0.5` for a splat, `(r, g, b, a)` otherwise; Rust's shortest round-trip form, so -0
/// shows as `-0.0`.
fn const_text(v: Value) -> String {
    let [r, g, b, a] = v.0;
    if v.0.iter().all(|x| x.to_bits() == r.to_bits()) {
        format!("{r:?}")
    } else {
        format!("({r:?}, {g:?}, {b:?}, {a:?})")
    }
}

impl fmt::Display for DagDisplay<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let dag = self.0;
        for stage in &dag.stages {
            writeln!(f, "stage {}", stage.name)?;
            for id in stage.ids() {
                writeln!(f, "  {}", dag.node_text(stage, id))?;
            }
            for (i, r) in stage.results.iter().enumerate() {
                if let Some(r) = r {
                    writeln!(f, "  result {i} = %{}", r.index())?;
                }
            }
        }
        if let Some(out) = dag.stages.get(dag.output) {
            writeln!(f, "output {}", out.name)?;
        }
        Ok(())
    }
}
