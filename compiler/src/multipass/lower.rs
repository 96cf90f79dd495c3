//! Partitioning the optimised DAG into passes that fit a [`Target`].
//!
//! The DAG is covered top-down from the fragment colour. Each node becomes either a
//! combiner expression not yet placed in a pass (`Loc::Frag`, still growing into its
//! users' pass) or a buffer some pass has written (`Loc::Buf`). An op whose operands'
//! expressions fit one pass together stays a `Frag`; otherwise an `add` or `modulate`
//! (shift 0) becomes a framebuffer blend of one operand into the other's buffer, and any
//! other op moves its biggest operand into a buffer (a pass of its own) and reads it back
//! as a texture, until it fits; when only bare inputs are left to move and the op's
//! shift is what does not fit (a chain of `replace` stages longer than a pass), the op
//! takes one step of the shift and screen-aligned passes the rest. Operands are lowered biggest first (most texture inputs
//! beneath them), the Sethi-Ullman order, so fewer buffers are live at once.
//!
//! Signed values on an unsigned 8-bit target are stored scaled and biased,
//! x -> (x + 1) / 2, and read back through the expand input mapping 2b - 1 or, on a
//! target without it, an `add-signed` stage with a 2x scale, (b + 0 - 0.5) * 2. Whether a value may be signed is a range analysis: lights and the
//! vertex colour are unsigned, textures are unsigned unless named signed, constants by
//! value; add, modulate, mad, lerp of unsigned values and the complement of an unsigned
//! value are unsigned.

use std::cmp::Reverse;
use std::collections::HashMap;
use std::fmt;

use texshade_vm::{Input, Op, Shift};

use super::plan::{BufId, Expr, Leaf, Map, Pass, Plan, Usage};
use super::target::{BlendOp, BufferFormat, CombinerOp, Target};
use crate::dag::{CoordSource, Dag, DagStage, Node, NodeId};

/// Why a shader has no multipass implementation on a target.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refusal {
    pub reason: String,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.reason)
    }
}

impl std::error::Error for Refusal {}

fn refuse<T>(reason: String) -> Result<T, Refusal> {
    Err(Refusal { reason })
}

/// Which textures sample signed values ([-1, 1]); all others are taken as unsigned.
#[derive(Clone, Debug, Default)]
pub struct Assumptions {
    pub signed_textures: Vec<String>,
}

#[derive(Clone, Debug)]
enum Loc {
    Frag(Expr),
    Buf { buf: BufId, biased: bool },
}

struct Lower<'a> {
    stage: &'a DagStage,
    target: &'a Target,
    uses: Vec<u32>,
    unsigned: Vec<bool>,
    /// Texture inputs at or below each node (for the evaluation order).
    weight: Vec<u32>,
    memo: HashMap<NodeId, Loc>,
    passes: Vec<Pass>,
    next_buf: BufId,
}

/// DAGs beyond this many nodes are refused rather than risk deep recursion.
const MAX_NODES: usize = 2048;

/// Partition the optimised `dag` into passes of `target`.
pub fn plan(dag: &Dag, target: &Target, assume: &Assumptions) -> Result<Plan, Refusal> {
    if dag.stages.len() != 1 {
        return refuse(format!(
            "texgen (a dependent texture lookup through {} stages) needs pixel textures, \
             which target `{}` does not have",
            dag.stages.len(),
            target.name
        ));
    }
    let stage = &dag.stages[0];
    if stage.len() > MAX_NODES {
        return refuse(format!(
            "the shader has {} DAG nodes; the multipass planner takes at most {MAX_NODES}",
            stage.len()
        ));
    }
    let Some(Some(root)) = stage.results.first().copied() else {
        return refuse("the output stage has no result".into());
    };
    let n = stage.len();
    let mut uses = vec![0u32; n];
    let mut unsigned = vec![false; n];
    let mut weight = vec![0u32; n];
    for id in stage.ids() {
        let node = stage.node(id);
        for a in node.operands() {
            uses[a.index()] += 1;
        }
        let u = |a: &NodeId| unsigned[a.index()];
        unsigned[id.index()] = match *node {
            Node::Input {
                input: Input::Texture { tex, .. },
                ..
            } => !dag
                .textures
                .get(tex.0 as usize)
                .is_some_and(|name| assume.signed_textures.contains(name)),
            Node::Input {
                input: Input::Lighting(_) | Input::Color,
                ..
            } => true,
            Node::Input { .. } | Node::Param(_) => false,
            Node::Const(bits) => bits.iter().all(|&b| f32::from_bits(b) >= 0.0),
            Node::Op { op, args, .. } => match op {
                Op::Add | Op::Modulate | Op::Mad | Op::Lerp => args[..op.arity()].iter().all(u),
                Op::Complement | Op::Not => u(&args[0]),
                _ => false,
            },
            Node::Swizzle { .. } | Node::Mask { .. } => false,
        };
        weight[id.index()] = match node {
            Node::Input {
                input: Input::Texture { .. },
                ..
            } => 1,
            other => other.operands().iter().map(|a| weight[a.index()]).sum(),
        };
    }
    uses[root.index()] += 1;
    let mut l = Lower {
        stage,
        target,
        uses,
        unsigned,
        weight,
        memo: HashMap::new(),
        passes: Vec::new(),
        next_buf: 0,
    };
    // Lower in post-order (operands heaviest first) so that `lower` finds its operands
    // memoised and never recurses deeply, however long the chain.
    let order = l.post_order(root);
    for &id in &order {
        l.check_op(id)?;
    }
    for id in order {
        l.lower(id)?;
    }
    let loc = l.lower(root)?;
    let output = match loc {
        Loc::Buf { buf, biased: false } => buf,
        other => {
            let expr = l.read(other)?;
            let dest = l.new_buf();
            l.passes.push(Pass {
                expr,
                blend: None,
                dest,
                biased: false,
            });
            dest
        }
    };
    Ok(Plan {
        target: target.clone(),
        passes: l.passes,
        buffers: l.next_buf,
        output,
    })
}

impl Lower<'_> {
    /// The nodes under `root` in the order `lower` would first reach them.
    fn post_order(&self, root: NodeId) -> Vec<NodeId> {
        let mut seen = vec![false; self.stage.len()];
        let mut order = Vec::new();
        let mut stack = vec![(root, false)];
        while let Some((id, expanded)) = stack.pop() {
            if expanded {
                order.push(id);
                continue;
            }
            if std::mem::replace(&mut seen[id.index()], true) {
                continue;
            }
            stack.push((id, true));
            let mut args: Vec<NodeId> = self.stage.node(id).operands().to_vec();
            // Stable sort: ties keep operand order, as in `lower`.
            args.sort_by_key(|a| Reverse(self.weight[a.index()]));
            stack.extend(args.into_iter().rev().map(|a| (a, false)));
        }
        order
    }

    fn new_buf(&mut self) -> BufId {
        self.next_buf += 1;
        self.next_buf - 1
    }

    fn unorm(&self) -> bool {
        self.target.buffer_format == BufferFormat::Unorm8
    }

    /// A combiner stage under `shift`, split into a chain of stages when the shift is
    /// beyond one stage's scale: clamp(clamp(x * 2^a) * 2^b) = clamp(x * 2^(a+b)) for a,
    /// b of one sign. Scaling up by a power of two is exact in f32 (op results here are
    /// far from overflow), so positive splits are bit-exact; a negative shift beyond
    /// `min_shift` halves in steps, which can round a subnormal result twice (the only
    /// place a float plan may differ from highp, by one subnormal ulp).
    fn stage(&self, op: CombinerOp, shift: Shift, args: Vec<(Map, Expr)>) -> Expr {
        let s = shift.get();
        let first = s.clamp(self.target.min_shift, self.target.max_shift);
        let mut e = Expr::Stage {
            op,
            shift: Shift::new(first.into()).unwrap_or(Shift::ZERO),
            args,
        };
        let mut rest = s - first;
        while rest != 0 {
            let step = rest.clamp(self.target.min_shift, self.target.max_shift);
            if step == 0 {
                break;
            }
            e = Expr::Stage {
                op: CombinerOp::Replace,
                shift: Shift::new(step.into()).unwrap_or(Shift::ZERO),
                args: vec![(Map::Identity, e)],
            };
            rest -= step;
        }
        e
    }

    /// The expression that reads a location inside a pass.
    fn read(&self, loc: Loc) -> Result<Expr, Refusal> {
        Ok(match loc {
            Loc::Frag(e) => e,
            Loc::Buf { buf, biased: false } => Expr::Leaf(Leaf::Buffer(buf)),
            Loc::Buf { buf, biased: true } if self.target.expand_mapping => {
                Expr::Leaf(Leaf::Expanded(buf))
            }
            Loc::Buf { buf, biased: true } => {
                if !self.target.has_op(CombinerOp::AddSigned) {
                    return refuse(format!(
                        "reading back a biased (signed) buffer needs `add-signed`, which \
                         target `{}` does not have",
                        self.target.name
                    ));
                }
                Expr::Stage {
                    op: CombinerOp::AddSigned,
                    shift: Shift::new(1).unwrap_or(Shift::ZERO),
                    args: vec![
                        (Map::Identity, Expr::Leaf(Leaf::Buffer(buf))),
                        (Map::Identity, Expr::Leaf(Leaf::Const([0; 4]))),
                    ],
                }
            }
        })
    }

    /// A pass writing `expr` (the value of `node`) to a new buffer.
    fn materialise(&mut self, expr: Expr, node: NodeId) -> Result<Loc, Refusal> {
        if !expr.fits(self.target) {
            return refuse(format!(
                "a single operation needs more than one pass of target `{}`: it uses {}, a pass has {}",
                self.target.name,
                expr.usage(),
                Usage {
                    textures: self.target.texture_units,
                    colours: self.target.colour_inputs,
                    constants: self.target.constants,
                    stages: self.target.combiner_stages,
                }
            ));
        }
        let biased = self.unorm() && !self.unsigned[node.index()];
        let dest = self.new_buf();
        self.passes.push(Pass {
            expr,
            blend: None,
            dest,
            biased,
        });
        Ok(Loc::Buf { buf: dest, biased })
    }

    /// Refuse an op the combiners cannot do, naming it.
    fn check_op(&self, id: NodeId) -> Result<(), Refusal> {
        match *self.stage.node(id) {
            Node::Swizzle { .. } => {
                return refuse(format!(
                    "`swizzle` is not a combiner operation of target `{}`",
                    self.target.name
                ))
            }
            Node::Mask { .. } => {
                return refuse(format!(
                    "`mask` is not a combiner operation of target `{}`",
                    self.target.name
                ))
            }
            Node::Op { op, args, .. } => {
                if let (Op::Cmp(_), true) = (op, self.stage.node(args[0]).is_depth()) {
                    return refuse(format!(
                        "depth comparison `{}` (a shadow-map test) is not a combiner \
                         operation of target `{}`",
                        op.name(),
                        self.target.name
                    ));
                }
                if !matches!(
                    op,
                    Op::Add
                        | Op::Sub
                        | Op::Modulate
                        | Op::Mad
                        | Op::Lerp
                        | Op::Negate
                        | Op::Complement
                        | Op::Not
                ) {
                    return refuse(format!(
                        "`{}` is not a combiner operation of target `{}` (it has {})",
                        op.name(),
                        self.target.name,
                        self.target
                            .combiner_ops
                            .iter()
                            .map(|o| o.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ));
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn lower(&mut self, id: NodeId) -> Result<Loc, Refusal> {
        if let Some(loc) = self.memo.get(&id) {
            return Ok(loc.clone());
        }
        let loc = match *self.stage.node(id) {
            Node::Input { depth: true, .. } => {
                return refuse(
                    "depth comparison (shadow-map test) is not a combiner operation".into(),
                )
            }
            Node::Input {
                coords: Some(CoordSource::Stage { .. }),
                ..
            } => return refuse("texgen (dependent texture lookup) needs pixel textures".into()),
            Node::Input { input, .. } => Loc::Frag(Expr::Leaf(Leaf::Input(input))),
            Node::Const(bits) => Loc::Frag(Expr::Leaf(Leaf::Const(bits))),
            Node::Param(p) => Loc::Frag(Expr::Leaf(Leaf::Param(p))),
            Node::Swizzle { .. } | Node::Mask { .. } => {
                self.check_op(id)?;
                return refuse("unreachable: check_op refuses swizzles and masks".into());
            }
            Node::Op { op, shift, args } => {
                self.check_op(id)?;
                let args = &args[..op.arity()];
                let mut order: Vec<usize> = (0..args.len()).collect();
                order.sort_by_key(|&i| Reverse(self.weight[args[i].index()]));
                let mut locs: Vec<Option<Loc>> = vec![None; args.len()];
                for i in order {
                    locs[i] = Some(self.lower(args[i])?);
                }
                let locs: Vec<Loc> = locs.into_iter().flatten().collect();
                self.combine(id, op, shift, args, locs)?
            }
        };
        self.memo.insert(id, loc.clone());
        Ok(loc)
    }

    fn build(&self, op: Op, shift: Shift, e: Vec<Expr>) -> Expr {
        let id = |x: &Expr| (Map::Identity, x.clone());
        match op {
            Op::Add => self.stage(CombinerOp::Add, shift, vec![id(&e[0]), id(&e[1])]),
            Op::Sub => self.stage(
                CombinerOp::Add,
                shift,
                vec![id(&e[0]), (Map::Negate, e[1].clone())],
            ),
            Op::Modulate => self.stage(CombinerOp::Modulate, shift, vec![id(&e[0]), id(&e[1])]),
            // a*b is in [-1, 1], so the clamp between the stages is a no-op and the two
            // roundings are mad's own.
            Op::Mad => {
                let m = self.stage(
                    CombinerOp::Modulate,
                    Shift::ZERO,
                    vec![id(&e[0]), id(&e[1])],
                );
                self.stage(CombinerOp::Add, shift, vec![(Map::Identity, m), id(&e[2])])
            }
            Op::Lerp => self.stage(
                CombinerOp::Interpolate,
                shift,
                vec![id(&e[0]), id(&e[1]), id(&e[2])],
            ),
            Op::Negate => self.stage(
                CombinerOp::Replace,
                shift,
                vec![(Map::Negate, e[0].clone())],
            ),
            _ => self.stage(
                CombinerOp::Replace,
                shift,
                vec![(Map::Invert, e[0].clone())],
            ),
        }
    }

    fn combine(
        &mut self,
        node: NodeId,
        op: Op,
        shift: Shift,
        args: &[NodeId],
        mut locs: Vec<Loc>,
    ) -> Result<Loc, Refusal> {
        loop {
            let exprs = locs
                .iter()
                .map(|l| self.read(l.clone()))
                .collect::<Result<Vec<_>, _>>()?;
            let cand = self.build(op, shift, exprs.clone());
            if cand.fits(self.target) {
                return Ok(Loc::Frag(cand));
            }
            if let Some(loc) = self.try_blend(op, shift, args, &locs)? {
                return Ok(loc);
            }
            // Move an expression still inside this pass into a buffer: first one that
            // reads buffers (its pass frees them), then the biggest, then the operand
            // lowered first (its inputs were placed earliest).
            let biggest = locs
                .iter()
                .enumerate()
                .filter_map(|(i, l)| match l {
                    Loc::Frag(Expr::Stage { .. }) | Loc::Frag(Expr::Leaf(Leaf::Input(_))) => {
                        let u = exprs[i].usage();
                        let frees = exprs[i].buffers().len();
                        let size = u.textures * 4 + u.stages + u.colours;
                        Some((frees, size, self.weight[args[i].index()], Reverse(i), i))
                    }
                    _ => None,
                })
                .max()
                .map(|t| t.4);
            // Moving a bare input into a buffer only spends a pass; when that is all
            // that is left, a shift too long for the chain is split over passes instead.
            let only_leaves = biggest.is_none_or(|i| matches!(locs[i], Loc::Frag(Expr::Leaf(_))));
            if only_leaves {
                if let Some(loc) = self.split_shift(node, op, shift, &exprs)? {
                    return Ok(loc);
                }
            }
            let Some(i) = biggest else {
                if op == Op::Mad {
                    return self.split_mad(shift, args, &exprs);
                }
                return refuse(format!(
                    "`{}` of {} pass results does not fit one pass of target `{}` \
                     ({} texture units, {} combiner stages)",
                    op.name(),
                    locs.len(),
                    self.target.name,
                    self.target.texture_units,
                    self.target.combiner_stages
                ));
            };
            locs[i] = self.materialise(exprs[i].clone(), args[i])?;
        }
    }

    /// `op` under a shift whose chain of `replace` stages does not fit one pass (the
    /// generated BRDF shaders scale a term by up to 2^-8): the op with the first step of
    /// the shift in one pass, then as much of the rest as each pass's stages carry, in
    /// screen-aligned passes. The value keeps the op's sign, so each intermediate is
    /// stored as the node is (biased when signed on `unorm8`). Exact on `float32` (the
    /// steps are those [`Lower::stage`] would chain); on `unorm8` every intermediate
    /// store rounds the scaled-down value, which is where small terms lose their bits.
    fn split_shift(
        &mut self,
        node: NodeId,
        op: Op,
        shift: Shift,
        exprs: &[Expr],
    ) -> Result<Option<Loc>, Refusal> {
        let total = shift.get();
        let first = total.clamp(self.target.min_shift, self.target.max_shift);
        if first == total {
            return Ok(None);
        }
        let core = self.build(
            op,
            Shift::new(first.into()).unwrap_or(Shift::ZERO),
            exprs.to_vec(),
        );
        if !core.fits(self.target) {
            return Ok(None);
        }
        let mut loc = self.materialise(core, node)?;
        let mut rest = total - first;
        while rest != 0 {
            // The largest part of the rest one pass carries.
            let step = rest.signum();
            let mut part = rest;
            let expr = loop {
                let read = self.read(loc.clone())?;
                let e = self.stage(
                    CombinerOp::Replace,
                    Shift::new(part.into()).unwrap_or(Shift::ZERO),
                    vec![(Map::Identity, read)],
                );
                if e.fits(self.target) {
                    break e;
                }
                part -= step;
                if part == 0 {
                    return refuse(format!(
                        "a scale by 2^{total} does not fit target `{}`",
                        self.target.name
                    ));
                }
            };
            rest -= part;
            if rest == 0 {
                return Ok(Some(Loc::Frag(expr)));
            }
            loc = self.materialise(expr, node)?;
        }
        Ok(Some(loc))
    }

    /// `mad` of three buffers: the product in a pass of its own (exact: a*b is in
    /// [-1, 1], so storing it unclamped-equal on float, and the add rounds as mad's does),
    /// then the add.
    fn split_mad(&mut self, shift: Shift, args: &[NodeId], e: &[Expr]) -> Result<Loc, Refusal> {
        let m = self.stage(
            CombinerOp::Modulate,
            Shift::ZERO,
            vec![(Map::Identity, e[0].clone()), (Map::Identity, e[1].clone())],
        );
        if !m.fits(self.target) {
            return refuse(format!(
                "`mad` of 3 pass results does not fit target `{}`",
                self.target.name
            ));
        }
        let biased =
            self.unorm() && !(self.unsigned[args[0].index()] && self.unsigned[args[1].index()]);
        let dest = self.new_buf();
        self.passes.push(Pass {
            expr: m,
            blend: None,
            dest,
            biased,
        });
        let m = self.read(Loc::Buf { buf: dest, biased })?;
        let sum = self.stage(
            CombinerOp::Add,
            shift,
            vec![(Map::Identity, m), (Map::Identity, e[2].clone())],
        );
        if !sum.fits(self.target) {
            return refuse(format!(
                "`mad` of 3 pass results does not fit target `{}`",
                self.target.name
            ));
        }
        Ok(Loc::Frag(sum))
    }

    /// `add` / `modulate` at shift 0 as a blend of one operand's pass into the other's
    /// buffer. On unsigned buffers both must be unsigned (a biased value does not add).
    fn try_blend(
        &mut self,
        op: Op,
        shift: Shift,
        args: &[NodeId],
        locs: &[Loc],
    ) -> Result<Option<Loc>, Refusal> {
        let blend = match op {
            Op::Add => BlendOp::Add,
            Op::Modulate => BlendOp::Multiply,
            _ => return Ok(None),
        };
        if shift != Shift::ZERO || !self.target.has_blend(blend) {
            return Ok(None);
        }
        if self.unorm() && !args.iter().all(|a| self.unsigned[a.index()]) {
            return Ok(None);
        }
        // Accumulate into a buffer nobody else reads; prefer one that exists.
        let owned = |i: usize| self.uses[args[i].index()] == 1;
        let acc = (0..2)
            .find(|&i| owned(i) && matches!(locs[i], Loc::Buf { .. }))
            .or_else(|| (0..2).find(|&i| matches!(locs[i], Loc::Frag(_))));
        let Some(acc) = acc else {
            return Ok(None);
        };
        let other = 1 - acc;
        let src = self.read(locs[other].clone())?;
        if !src.fits(self.target) {
            return Ok(None);
        }
        let dest = match &locs[acc] {
            Loc::Buf { buf, .. } if owned(acc) => *buf,
            Loc::Frag(e) => match self.materialise(e.clone(), args[acc])? {
                Loc::Buf { buf, .. } => buf,
                Loc::Frag(_) => return Ok(None),
            },
            Loc::Buf { .. } => return Ok(None),
        };
        self.passes.push(Pass {
            expr: src,
            blend: Some(blend),
            dest,
            biased: false,
        });
        Ok(Some(Loc::Buf {
            buf: dest,
            biased: false,
        }))
    }
}
