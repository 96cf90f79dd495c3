//! Scalarisation: the optimised DAG split into per-component scalar operations, the
//! [`crate::scalar`] IR the scheduler consumes.
//!
//! Every decomposition is exact (each scalar op is one rounded f32 operation of the
//! vector op, in the SPEC's order):
//!
//! * `swizzle` and `mask` are renamings of operands and cost no op;
//! * `dot3` is `mul r, mul g, add` (raw), `mul b, add` (finishing):
//!   `(a.r*b.r + a.g*b.g) + a.b*b.b`; `dot4` makes that last add raw and adds
//!   `a.a*b.a` finishing. The result is one scalar read by all four components, as is a
//!   depth comparison's;
//! * `lerp a b t` is `sub(1, t)`, `mul(a, _)`, `mul(b, t)` (raw) and `add` (finishing);
//! * `complement`/`not` are `sub(1, a)`, `and`/`or` are `min`/`max`, `negate` is `neg`
//!   (not `0 - a`, which would turn -0 into +0);
//! * every other op is its one scalar op, finishing.
//!
//! Scalar nodes are hash-consed, operands of commutative scalar ops are ordered, and a
//! scalar op whose operands are all constants is folded through
//! [`ScalarOp::eval_finished`] into the (deduplicated) constant pool. Only demanded
//! components ([`crate::opt::components`]) get ops; a result component that is directly
//! an input, constant or param component is that operand, with no op.

use std::collections::HashMap;
use std::fmt;

use texshade_vm::{Op, Program, ScalarOp, Shift};

use crate::dag::{self, Dag, DagError, DagStage, Node};
use crate::opt::{self, components, PassStats};
use crate::scalar::{Operand, ResultValue, ScalarNode, ScalarProgram, ScalarStage, StageInput};

/// Why a program could not be lowered.
#[derive(Clone, Debug, PartialEq)]
pub enum LowerError {
    Dag(DagError),
    /// More distinct constants, or more inputs, than the scalar IR's 16-bit indices hold
    /// ([`MAX_INDEXED`]); `what` names which.
    TooLarge {
        stage: String,
        what: &'static str,
    },
}

impl fmt::Display for LowerError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LowerError::Dag(e) => e.fmt(f),
            LowerError::TooLarge { stage, what } => write!(
                f,
                "stage `{stage}` has more than {MAX_INDEXED} distinct scalar {what}, the most the scalar IR indexes (split it into stages joined by `texgen`)"
            ),
        }
    }
}

impl std::error::Error for LowerError {}

impl From<DagError> for LowerError {
    fn from(e: DagError) -> LowerError {
        LowerError::Dag(e)
    }
}

/// Distinct scalar constants, and inputs, one stage of the scalar IR may have: its
/// operands index them with 16 bits. (Nodes are indexed with 32.) The only limit on a
/// stage's size here: it used to be estimated from the DAG's length (20 scalar values
/// per DAG node at most, so 3,276 nodes), which refused stages of a few thousand
/// instructions with a few hundred constants.
pub const MAX_INDEXED: usize = u16::MAX as usize + 1;

/// DAG -> exact optimisation to a fixed point -> scalar IR, for a checked program.
pub fn lower(program: &Program) -> Result<(ScalarProgram, Vec<PassStats>), LowerError> {
    let dag = dag::build(program)?;
    let (dag, stats) = opt::optimise(&dag);
    Ok((scalarise(&dag)?, stats))
}

/// Split every stage of `dag` into scalar operations on its demanded components; a
/// stage over [`MAX_INDEXED`] constants or inputs is refused.
pub fn scalarise(dag: &Dag) -> Result<ScalarProgram, LowerError> {
    let (demands, result_demands) = components::demands_and_results(dag);
    let stages = dag
        .stages
        .iter()
        .zip(&demands)
        .map(|(stage, dem)| {
            let results = |i: u32| result_demands.get(&(stage.id, i)).copied().unwrap_or(0);
            let mut lowering = Lowering::default();
            let mut out = lowering.stage(stage, dem, results);
            if let Some(what) = lowering.over {
                return Err(LowerError::TooLarge {
                    stage: stage.name.clone(),
                    what,
                });
            }
            compact(&mut out);
            Ok(out)
        })
        .collect::<Result<_, _>>()?;
    Ok(ScalarProgram {
        stages,
        output: dag.output,
    })
}

/// The components of one DAG value as scalar operands (`None`: not demanded).
type Lanes = [Option<Operand>; 4];

#[derive(Default)]
struct Lowering {
    out: ScalarStage,
    interned: HashMap<ScalarNode, u32>,
    pool: HashMap<u32, u16>,
    /// Set when the stage has more constants or inputs than the IR indexes (what): the
    /// rest of the lowering goes on with index 0 and its result is dropped.
    over: Option<&'static str>,
}

impl Lowering {
    fn stage(&mut self, stage: &DagStage, dem: &[u8], results: impl Fn(u32) -> u8) -> ScalarStage {
        self.out.name = stage.name.clone();
        self.out.id = Some(stage.id);
        let mut lanes: Vec<Lanes> = Vec::with_capacity(stage.len());
        for id in stage.ids() {
            let d = dem.get(id.index()).copied().unwrap_or(0);
            let l = if d == 0 {
                [None; 4]
            } else {
                self.node(stage, *stage.node(id), d, &lanes)
            };
            lanes.push(l);
        }
        let mut res: Vec<ResultValue> = stage
            .results
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let want = results(i as u32);
                match r {
                    Some(r) => {
                        let l = lanes[r.index()];
                        std::array::from_fn(|c| if want & (1 << c) != 0 { l[c] } else { None })
                    }
                    None => [None; 4],
                }
            })
            .collect();
        while res.last().is_some_and(|r| r.iter().all(Option::is_none)) && res.len() > 1 {
            res.pop();
        }
        self.out.results = res;
        std::mem::take(&mut self.out)
    }

    fn konst(&mut self, x: f32) -> Operand {
        if let Some(&i) = self.pool.get(&x.to_bits()) {
            return Operand::Const(i);
        }
        let Ok(next) = u16::try_from(self.out.consts.len()) else {
            self.over = Some("constants");
            return Operand::Const(0);
        };
        self.pool.insert(x.to_bits(), next);
        self.out.consts.push(x);
        Operand::Const(next)
    }

    fn const_value(&self, o: Operand) -> Option<f32> {
        match o {
            Operand::Const(i) => self.out.consts.get(i as usize).copied(),
            _ => None,
        }
    }

    /// Whether `o` is a finished value (in [-1, 1], never NaN): anything but a raw node.
    fn is_finished(&self, o: Operand) -> bool {
        match o {
            Operand::Node(i) => self
                .out
                .nodes
                .get(i as usize)
                .is_some_and(|n| n.shift.is_some()),
            _ => true,
        }
    }

    /// One scalar op: folded when its operands are constants, simplified by the exact
    /// identities of [`crate::opt::simplify`] applied per component, hash-consed.
    fn emit(&mut self, op: ScalarOp, operands: &[Operand], shift: Option<Shift>) -> Operand {
        let mut args = [operands[0]; 3];
        args[..operands.len()].copy_from_slice(operands);
        if op.is_commutative() && args[1] < args[0] {
            args.swap(0, 1);
            if operands.len() < 3 {
                args[2] = args[0];
            }
        }
        let n = op.arity();
        let consts: Option<Vec<f32>> = args[..n].iter().map(|&a| self.const_value(a)).collect();
        if let Some(c) = consts {
            let get = |i: usize| c.get(i).copied().unwrap_or(c[0]);
            return self.konst(op.eval_finished(get(0), get(1), get(2), shift));
        }
        if shift == Some(Shift::ZERO) {
            let is =
                |o: Operand, x: f32| self.const_value(o).map(f32::to_bits) == Some(x.to_bits());
            let [a, b, _] = args;
            // Same arguments as the vector rules: x * 1, x + -0 and x - +0 are x, and
            // the clamp at shift 0 keeps a finished x.
            let keep = match op {
                ScalarOp::Mul if is(b, 1.0) => Some(a),
                ScalarOp::Mul if is(a, 1.0) => Some(b),
                ScalarOp::Add if is(b, -0.0) => Some(a),
                ScalarOp::Add if is(a, -0.0) => Some(b),
                ScalarOp::Sub if is(b, 0.0) => Some(a),
                _ => None,
            };
            if let Some(x) = keep.filter(|&x| self.is_finished(x)) {
                return x;
            }
        }
        let node = ScalarNode { op, args, shift };
        if let Some(&i) = self.interned.get(&node) {
            return Operand::Node(i);
        }
        let i = self.out.nodes.len() as u32;
        self.out.nodes.push(node);
        self.interned.insert(node, i);
        Operand::Node(i)
    }

    fn node(&mut self, stage: &DagStage, node: Node, d: u8, lanes: &[Lanes]) -> Lanes {
        let zero = self.konst(0.0);
        let lane = |id: dag::NodeId, c: usize| lanes[id.index()][c].unwrap_or(zero);
        match node {
            Node::Input {
                input,
                coords,
                depth,
            } => {
                let i = u16::try_from(self.out.inputs.len()).unwrap_or_else(|_| {
                    self.over = Some("inputs");
                    0
                });
                self.out.inputs.push(StageInput {
                    input,
                    coords,
                    used: if depth { 1 } else { d },
                    is_depth: depth,
                });
                std::array::from_fn(|c| {
                    let comp = if depth { 0 } else { c as u8 };
                    Some(Operand::Input { input: i, comp })
                })
            }
            Node::Const(bits) => bits.map(|b| Some(self.konst(f32::from_bits(b)))),
            Node::Param(param) => std::array::from_fn(|c| {
                Some(Operand::Param {
                    param,
                    comp: c as u8,
                })
            }),
            Node::Swizzle { pattern, arg } => pattern.map(|p| lanes[arg.index()][p as usize & 3]),
            Node::Mask { mask, args: [a, b] } => std::array::from_fn(|c| {
                let from = if mask & (1 << c) != 0 { b } else { a };
                lanes[from.index()][c]
            }),
            Node::Op { op, shift, args } => {
                let splat = |o: Operand| Some([Some(o); 4]);
                let [a, b, c] = args;
                let s = Some(shift);
                if let Some(l) = match op {
                    Op::Dot3 | Op::Dot4 => {
                        let m = |me: &mut Self, k| {
                            me.emit(ScalarOp::Mul, &[lane(a, k), lane(b, k)], None)
                        };
                        let m0 = m(self, 0);
                        let m1 = m(self, 1);
                        let s01 = self.emit(ScalarOp::Add, &[m0, m1], None);
                        let m2 = m(self, 2);
                        let r = if op == Op::Dot3 {
                            self.emit(ScalarOp::Add, &[s01, m2], s)
                        } else {
                            let s012 = self.emit(ScalarOp::Add, &[s01, m2], None);
                            let m3 = m(self, 3);
                            self.emit(ScalarOp::Add, &[s012, m3], s)
                        };
                        splat(r)
                    }
                    Op::Cmp(cmp) if stage.node(a).is_depth() => {
                        splat(self.emit(ScalarOp::Cmp(cmp), &[lane(a, 0), lane(b, 0)], s))
                    }
                    _ => None,
                } {
                    return l;
                }
                std::array::from_fn(|k| {
                    if d & (1 << k) == 0 {
                        return None;
                    }
                    let (x, y, z) = (lane(a, k), lane(b, k), lane(c, k));
                    Some(self.component(op, shift, x, y, z))
                })
            }
        }
    }

    /// One component of a component-wise op.
    fn component(&mut self, op: Op, shift: Shift, a: Operand, b: Operand, c: Operand) -> Operand {
        let s = Some(shift);
        let one = self.konst(1.0);
        let single = |op| (op, 2usize);
        let (sop, n) = match op {
            Op::Add => single(ScalarOp::Add),
            Op::Sub => single(ScalarOp::Sub),
            Op::Modulate => single(ScalarOp::Mul),
            Op::Min | Op::And => single(ScalarOp::Min),
            Op::Max | Op::Or => single(ScalarOp::Max),
            Op::Cmp(cmp) => single(ScalarOp::Cmp(cmp)),
            Op::Mad => (ScalarOp::Mad, 3),
            Op::Select => (ScalarOp::Select, 3),
            Op::Negate => (ScalarOp::Neg, 1),
            Op::Abs => (ScalarOp::Abs, 1),
            Op::Complement | Op::Not => return self.emit(ScalarOp::Sub, &[one, a], s),
            Op::Lerp => {
                let t1 = self.emit(ScalarOp::Sub, &[one, c], None);
                let p = self.emit(ScalarOp::Mul, &[a, t1], None);
                let q = self.emit(ScalarOp::Mul, &[b, c], None);
                return self.emit(ScalarOp::Add, &[p, q], s);
            }
            // Handled as splats by the caller; kept total for safety.
            Op::Dot3 | Op::Dot4 => return a,
        };
        self.emit(sop, &[a, b, c][..n], s)
    }
}

/// Drop scalar nodes and constants no result reads, keeping the order (so the nodes stay
/// topologically sorted) and renumbering the operands.
fn compact(stage: &mut ScalarStage) {
    let mut live = vec![false; stage.nodes.len()];
    let mark = |o: &Operand, live: &mut Vec<bool>| {
        if let Operand::Node(i) = *o {
            if let Some(l) = live.get_mut(i as usize) {
                *l = true;
            }
        }
    };
    for r in &stage.results {
        for o in r.iter().flatten() {
            mark(o, &mut live);
        }
    }
    for i in (0..stage.nodes.len()).rev() {
        if live[i] {
            let n = stage.nodes[i];
            for o in &n.args[..n.op.arity()] {
                mark(o, &mut live);
            }
        }
    }
    let mut node_map = vec![0u32; stage.nodes.len()];
    let mut nodes = Vec::new();
    for (i, n) in stage.nodes.iter().enumerate() {
        if live[i] {
            node_map[i] = nodes.len() as u32;
            nodes.push(*n);
        }
    }
    let mut const_map: HashMap<u16, u16> = HashMap::new();
    let mut consts = Vec::new();
    let mut remap = |o: Operand| match o {
        Operand::Node(i) => Operand::Node(node_map.get(i as usize).copied().unwrap_or(0)),
        Operand::Const(c) => {
            let next = consts.len() as u16;
            let j = *const_map.entry(c).or_insert(next);
            if j == next {
                consts.push(stage.consts.get(c as usize).copied().unwrap_or(0.0));
            }
            Operand::Const(j)
        }
        other => other,
    };
    for n in &mut nodes {
        let arity = n.op.arity();
        for k in 0..3 {
            n.args[k] = if k < arity {
                remap(n.args[k])
            } else {
                n.args[0]
            };
        }
        // `args[0]` was remapped first, so the repeated copies are already renumbered.
    }
    for r in &mut stage.results {
        for o in r.iter_mut().flatten() {
            *o = remap(*o);
        }
    }
    stage.nodes = nodes;
    stage.consts = consts;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front;
    use texshade_vm::Limits;

    /// A stage of more DAG nodes than the old estimate allowed (3,276) lowers: the limit is
    /// the IR's indices of constants and inputs, not the stage's length.
    #[test]
    fn a_long_stage_with_few_constants_lowers() {
        let mut text = String::from("shader long\n  texture a 0\n");
        for k in 0..4000 {
            text.push_str(["  texture b 1\n  modulate\n", "  constant1 0.5\n  add\n"][k % 2]);
        }
        text.push_str("end\n");
        let (program, _) = front::parse(&text, &Limits::default()).unwrap();
        let dag = dag::build(&program).unwrap();
        assert!(opt::optimise(&dag).0.stages[0].len() > 3276);
        let (scalar, _) = lower(&program).unwrap();
        assert!(scalar.stages[0].nodes.len() > 4 * 3000);
        assert!(scalar.stages[0].consts.len() < 10);
    }

    /// The 65,537th distinct constant is refused by name, as is the 65,537th input.
    #[test]
    fn the_ir_index_limits_are_refused_by_name() {
        let mut l = Lowering::default();
        for k in 0..MAX_INDEXED {
            assert_eq!(l.konst(k as f32), Operand::Const(k as u16));
        }
        assert_eq!(l.over, None);
        assert_eq!(l.konst(0.0), Operand::Const(0), "an old constant is found");
        assert_eq!(l.over, None);
        l.konst(-1.5);
        assert_eq!(l.over, Some("constants"));
        let e = LowerError::TooLarge {
            stage: "s".into(),
            what: "constants",
        };
        assert!(e
            .to_string()
            .contains("more than 65536 distinct scalar constants"));
    }
}
