//! Copies: `mov`s the scheduler adds, and preloads it duplicates.
//!
//! Two things no placement of the stage's own ops can fix need a value in a second
//! register:
//!
//! * **Bank clashes.** With few banks, the operands an op reads together (and the
//!   components of one input, which land in the same cycle) may not fit in distinct
//!   banks. A constant or param read by the clashing op is *duplicated* into a second
//!   preload register (free at run time); otherwise some readers of the value read a
//!   **copy** of it placed in another bank.
//! * **Lifetimes longer than II.** Without modulo variable expansion a register holds
//!   one fragment's value at a time, so a value read more than II cycles after it lands
//!   is handed on through a chain of copies, each living at most II cycles: the poor
//!   man's modulo variable expansion.
//!
//! A [`Plan`] says which copies and duplicates exist and which readers read them, in
//! terms of the original stage (stable across re-planning). [`Plan::materialise`] turns it
//! into an **augmented stage**: a valid [`ScalarStage`] (topological, every value live)
//! whose extra nodes are raw `mov`s placed right after their source and whose extra
//! constants are the duplicates, which evaluates exactly like the original. The placer,
//! the bank rebalancer and the register allocator work on the augmented stage unchanged;
//! the schedule maps its nodes back ([`Augmented::origin`]).

use std::collections::BTreeMap;

use texshade_vm::ScalarOp;

use super::{distinct, is_preload};
use crate::scalar::{Operand, ScalarNode, ScalarStage};
use crate::timing::Timing;

/// A value of the original stage, a copy, or a duplicated preload.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Val {
    Orig(Operand),
    Copy(u32),
    Dup(u32),
}

/// Something that reads values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Reader {
    Node(u32),
    Copy(u32),
    Result(u32),
}

/// Which copies and duplicates exist, and who reads them.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Plan {
    copy_src: Vec<Val>,
    /// Earliest issue cycle of each copy (a lifetime split wants it late).
    not_before: Vec<u32>,
    /// The original preload each duplicate holds.
    dup_of: Vec<Operand>,
    /// (reader, the original operand it names) -> what it reads instead.
    rewire: BTreeMap<(Reader, Operand), Val>,
}

/// A plan applied to a stage.
#[derive(Clone)]
pub(crate) struct Augmented {
    pub stage: ScalarStage,
    /// Per node of `stage`: the original node, or `None` for a copy.
    pub origin: Vec<Option<u32>>,
    /// Per node of `stage`: the earliest cycle it may issue.
    pub not_before: Vec<u32>,
    /// Constants `base_consts..` of `stage` are duplicates of these preloads.
    pub dup_of: Vec<Operand>,
    pub base_consts: usize,
    /// Per node of `stage` that is a copy: its index in the plan.
    copy_of_node: Vec<Option<u32>>,
}

impl Augmented {
    /// The original preload an operand of the augmented stage stands for.
    pub fn original_preload(&self, o: Operand) -> Operand {
        match o {
            Operand::Const(c) if c as usize >= self.base_consts => {
                self.dup_of[c as usize - self.base_consts]
            }
            o => o,
        }
    }

    fn val_of(&self, o: Operand) -> Val {
        match o {
            Operand::Node(j) => match (self.origin[j as usize], self.copy_of_node[j as usize]) {
                (Some(i), _) => Val::Orig(Operand::Node(i)),
                (None, Some(k)) => Val::Copy(k),
                (None, None) => Val::Orig(o),
            },
            Operand::Const(c) if c as usize >= self.base_consts => {
                Val::Dup((c as usize - self.base_consts) as u32)
            }
            o => Val::Orig(o),
        }
    }

    fn reader_of_node(&self, j: usize) -> Reader {
        match (self.origin[j], self.copy_of_node[j]) {
            (Some(i), _) => Reader::Node(i),
            (_, Some(k)) => Reader::Copy(k),
            _ => Reader::Node(j as u32),
        }
    }

    /// Every read of the augmented stage: (value, reader, distinct operands read with it).
    fn reads(&self) -> Vec<(Operand, Reader, Vec<Operand>, Option<usize>)> {
        let mut out = Vec::new();
        for (j, n) in self.stage.nodes.iter().enumerate() {
            let list = distinct(n.args[..n.op.arity()].iter().copied());
            for &o in &list {
                out.push((o, self.reader_of_node(j), list.clone(), Some(j)));
            }
        }
        for (r, res) in self.stage.results.iter().enumerate() {
            let list = distinct(res.iter().flatten().copied());
            for &o in &list {
                out.push((o, Reader::Result(r as u32), list.clone(), None));
            }
        }
        out
    }
}

impl Plan {
    pub fn is_empty(&self) -> bool {
        self.copy_src.is_empty() && self.dup_of.is_empty()
    }

    /// The original operand at the root of a value.
    fn root(&self, mut v: Val) -> Operand {
        loop {
            match v {
                Val::Orig(o) => return o,
                Val::Dup(k) => return self.dup_of[k as usize],
                Val::Copy(k) => v = self.copy_src[k as usize],
            }
        }
    }

    fn resolve(&self, reader: Reader, a: Operand) -> Val {
        self.rewire
            .get(&(reader, a))
            .copied()
            .unwrap_or(Val::Orig(a))
    }

    /// Make `reader` read `to` wherever it now reads `from`.
    fn reroute(&mut self, stage: &ScalarStage, reader: Reader, from: Val, to: Val) {
        let originals: Vec<Operand> = match reader {
            Reader::Copy(k) => {
                if self.copy_src[k as usize] == from {
                    self.copy_src[k as usize] = to;
                }
                return;
            }
            Reader::Node(i) => {
                let n = &stage.nodes[i as usize];
                n.args[..n.op.arity()].to_vec()
            }
            Reader::Result(r) => stage.results[r as usize]
                .iter()
                .flatten()
                .copied()
                .collect(),
        };
        for a in originals {
            if self.resolve(reader, a) == from {
                self.rewire.insert((reader, a), to);
            }
        }
    }

    fn new_copy(&mut self, src: Val, not_before: u32) -> Val {
        self.copy_src.push(src);
        self.not_before.push(not_before);
        Val::Copy(self.copy_src.len() as u32 - 1)
    }

    /// The augmented stage (see the module doc).
    pub fn materialise(&self, stage: &ScalarStage) -> Augmented {
        let n = stage.nodes.len();
        let mut by_root: BTreeMap<Operand, Vec<u32>> = BTreeMap::new();
        for k in 0..self.copy_src.len() as u32 {
            by_root.entry(self.root(Val::Copy(k))).or_default().push(k);
        }
        // Order: copies of inputs and preloads, then each node followed by its copies.
        let mut order: Vec<Val> = Vec::with_capacity(n + self.copy_src.len());
        for (root, ks) in &by_root {
            if !matches!(root, Operand::Node(_)) {
                order.extend(ks.iter().map(|&k| Val::Copy(k)));
            }
        }
        for i in 0..n as u32 {
            order.push(Val::Orig(Operand::Node(i)));
            if let Some(ks) = by_root.get(&Operand::Node(i)) {
                order.extend(ks.iter().map(|&k| Val::Copy(k)));
            }
        }
        let mut new_node = vec![0u32; n];
        let mut new_copy = vec![0u32; self.copy_src.len()];
        for (pos, v) in order.iter().enumerate() {
            match *v {
                Val::Orig(Operand::Node(i)) => new_node[i as usize] = pos as u32,
                Val::Copy(k) => new_copy[k as usize] = pos as u32,
                _ => {}
            }
        }
        let base = stage.consts.len();
        let map = |v: Val| -> Operand {
            match v {
                Val::Orig(Operand::Node(i)) => Operand::Node(new_node[i as usize]),
                Val::Orig(o) => o,
                Val::Copy(k) => Operand::Node(new_copy[k as usize]),
                Val::Dup(k) => Operand::Const((base + k as usize) as u16),
            }
        };
        let mut nodes = Vec::with_capacity(order.len());
        let mut origin = Vec::with_capacity(order.len());
        let mut copy_of_node = Vec::with_capacity(order.len());
        let mut not_before = Vec::with_capacity(order.len());
        for v in &order {
            match *v {
                Val::Orig(Operand::Node(i)) => {
                    let mut node = stage.nodes[i as usize];
                    for a in node.args.iter_mut() {
                        *a = map(self.resolve(Reader::Node(i), *a));
                    }
                    nodes.push(node);
                    origin.push(Some(i));
                    copy_of_node.push(None);
                    not_before.push(0);
                }
                Val::Copy(k) => {
                    let src = map(self.copy_src[k as usize]);
                    nodes.push(ScalarNode {
                        op: ScalarOp::Mov,
                        args: [src; 3],
                        shift: None,
                    });
                    origin.push(None);
                    copy_of_node.push(Some(k));
                    not_before.push(self.not_before[k as usize]);
                }
                _ => {}
            }
        }
        let results = stage
            .results
            .iter()
            .enumerate()
            .map(|(r, res)| res.map(|c| c.map(|o| map(self.resolve(Reader::Result(r as u32), o)))))
            .collect();
        let mut consts = stage.consts.clone();
        consts.extend(self.dup_of.iter().map(|o| match *o {
            Operand::Const(c) => stage.consts[c as usize],
            _ => 0.0,
        }));
        Augmented {
            stage: ScalarStage {
                name: stage.name.clone(),
                id: stage.id,
                inputs: stage.inputs.clone(),
                consts,
                nodes,
                results,
            },
            origin,
            not_before,
            dup_of: self.dup_of.clone(),
            base_consts: base,
            copy_of_node,
        }
    }

    /// Resolve a bank clash around `v` (an operand of `aug`): duplicate the preload read
    /// with `v` most often, for the readers that read both; failing that, give half of
    /// `v`'s readers a copy of it. False when nothing can be done.
    pub fn fix_clash(&mut self, stage: &ScalarStage, aug: &Augmented, v: Operand) -> bool {
        let reads = aug.reads();
        let mut co: BTreeMap<Operand, Vec<Reader>> = BTreeMap::new();
        let clashing: Vec<Operand> = match v {
            // The components of one input land together: any of them may be the clash.
            Operand::Input { input, .. } => (0..4u8)
                .map(|comp| Operand::Input { input, comp })
                .collect(),
            o => vec![o],
        };
        for (o, reader, list, _) in &reads {
            if is_preload(*o) && list.iter().any(|x| clashing.contains(x)) {
                co.entry(*o).or_default().push(*reader);
            }
        }
        let total = |p: Operand| reads.iter().filter(|r| r.0 == p).count();
        let best = co
            .iter()
            .filter(|(p, rs)| rs.len() < total(**p))
            .max_by_key(|(p, rs)| (rs.len(), std::cmp::Reverse(**p)));
        if let Some((&p, readers)) = best {
            let from = aug.val_of(p);
            self.dup_of.push(aug.original_preload(p));
            let to = Val::Dup(self.dup_of.len() as u32 - 1);
            // Only the readers of one clashing value (the first `p` is read with), so
            // the duplicate stays free to sit where that value cannot.
            let first = clashing
                .iter()
                .find(|c| reads.iter().any(|r| r.0 == p && r.2.contains(c)));
            let mine: Vec<Reader> = reads
                .iter()
                .filter(|r| r.0 == p && first.is_some_and(|c| r.2.contains(c)))
                .map(|r| r.1)
                .collect();
            let chosen = if mine.is_empty() {
                readers.clone()
            } else {
                mine
            };
            for r in chosen {
                self.reroute(stage, r, from, to);
            }
            return true;
        }
        if is_preload(v) || self.copy_src.len() > 4 * stage.nodes.len() + 16 {
            return false;
        }
        let readers: Vec<Reader> = reads.iter().filter(|r| r.0 == v).map(|r| r.1).collect();
        if readers.len() < 2 {
            return false;
        }
        let from = aug.val_of(v);
        let to = self.new_copy(from, 0);
        for &r in &readers[readers.len() / 2..] {
            self.reroute(stage, r, from, to);
        }
        true
    }

    /// Split every lifetime longer than `ii` in a placement of `aug` (made without the
    /// lifetime limit) into a chain of copies. Each piece keeps the reads within
    /// `ii - MARGIN` cycles of its landing; the next copy is asked for no later than that,
    /// so the piece's own lifetime stays within II if it is placed where asked. False
    /// when no lifetime is too long.
    pub fn split_lifetimes(
        &mut self,
        stage: &ScalarStage,
        aug: &Augmented,
        timing: &Timing,
        ii: u32,
        mov_latency: u32,
    ) -> bool {
        const MARGIN: u32 = 2;
        let mut by_value: BTreeMap<Operand, Vec<(u32, Reader)>> = BTreeMap::new();
        for (o, reader, _, node) in aug.reads() {
            if is_preload(o) {
                continue;
            }
            let cycle = match (node, reader) {
                (Some(j), _) => timing.issue[j],
                (None, Reader::Result(r)) => timing.output[r as usize],
                _ => continue,
            };
            by_value.entry(o).or_default().push((cycle, reader));
        }
        let reach = ii.saturating_sub(MARGIN).max(mov_latency + 1);
        let mut changed = false;
        for (o, mut reads) in by_value {
            let land = timing.land_of(o).unwrap_or(0);
            reads.sort();
            if reads.last().is_none_or(|&(c, _)| c + 1 - land <= ii) {
                continue;
            }
            changed = true;
            let mut holder = aug.val_of(o);
            let mut held_from = land;
            let mut k = 0;
            while k < reads.len() {
                while k < reads.len() && reads[k].0 < held_from + reach {
                    k += 1;
                }
                if k == reads.len() {
                    break;
                }
                let first = reads[k].0;
                let at = first
                    .saturating_sub(mov_latency)
                    .min(held_from + reach - 1)
                    .max(held_from);
                let copy = self.new_copy(holder, at);
                for &(_, r) in &reads[k..] {
                    self.reroute(stage, r, holder, copy);
                }
                holder = copy;
                held_from = at + mov_latency;
            }
        }
        changed
    }
}
