//! The stage as the exact search sees it: items (input transfers, ops, output transfers)
//! in a decision order, the values they produce and read, and the lower bounds that are
//! valid for every schedule of SPEC section 3's model (copies included).

use std::collections::BTreeMap;

use crate::machine::Machine;
use crate::scalar::{Operand, ScalarStage};

/// An operand as the search reads it: a value the schedule writes (a node's result or a
/// landed input component, numbered densely), or a preload (a constant or param,
/// numbered densely, which may sit in several banks).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Src {
    Val(u32),
    Pre(u32),
}

#[derive(Clone, Debug)]
pub(crate) enum Kind {
    /// One input bus transfer; `comps` are the (component, value) it lands.
    Input { input: u16, comps: Vec<(u8, u32)> },
    /// `stage.nodes[node]`, writing value `out`.
    Node {
        node: u32,
        lat: u32,
        srcs: Vec<Src>,
        out: u32,
    },
    /// One output bus transfer of `stage.results[result]`.
    Output { result: u32, comps: Vec<(u8, Src)> },
}

#[derive(Clone, Debug)]
pub(crate) struct Item {
    pub kind: Kind,
    /// Earliest start in any schedule (data dependences only).
    pub est: u32,
    /// Cycles from this item's start to the end of the fragment, at least.
    pub tail: u32,
    /// (producer item, delay): this item starts at least `delay` after the producer.
    pub preds: Vec<(usize, u32)>,
    /// The distinct values it reads.
    pub reads: Vec<u32>,
    /// The distinct preloads it reads.
    pub pres: Vec<u32>,
    /// The values it writes, and the delay from its start to their landing.
    pub writes: Vec<u32>,
    pub delay: u32,
}

#[derive(Clone, Debug)]
pub(crate) struct Problem {
    pub items: Vec<Item>,
    /// The decision order (topological).
    pub order: Vec<usize>,
    /// Producer item of each value.
    pub producer: Vec<usize>,
    /// Items reading each value.
    pub readers: Vec<Vec<usize>>,
    /// The operand of each preload number.
    pub preloads: Vec<Operand>,
    pub values: usize,
    /// Values the search may hand on to a second register by copies (see
    /// [`Problem::allow_copies`]); none by default.
    pub copyable: Vec<bool>,
    /// An estimate of each item's start (bus order, then the critical path), where the
    /// search tries it first.
    pub guess: Vec<u32>,
    /// The connected part (through data edges) of each item.
    pub component: Vec<usize>,
    /// Whether the item is the first of its part in the decision order.
    pub first_of_part: Vec<bool>,
    /// The fewest register cycles each value holds a register for in any schedule: from
    /// its landing through its last read, inclusive (a write lands before the reads of
    /// its cycle), and its last reader starts at least the longest path of delays after
    /// its producer (see [`Problem::min_cells`]).
    pub min_cells: Vec<u32>,
    /// Valid lower bounds (see [`Problem::ii_bound`], [`Problem::length_bound`]).
    pub ii_bound: u32,
    pub length_bound: u32,
}

fn ceil(a: u32, b: u32) -> u32 {
    a.div_ceil(b.max(1))
}

impl Problem {
    /// Number the stage's values and items. `Err` when the preloads alone overflow the
    /// register file.
    pub fn new(stage: &ScalarStage, m: &Machine) -> Result<Problem, String> {
        let mut items = Vec::new();
        let mut producer = Vec::new();
        let mut input_val: BTreeMap<(u16, u8), u32> = BTreeMap::new();
        let mut pre_num: BTreeMap<Operand, u32> = BTreeMap::new();
        let mut preloads = Vec::new();
        // Which input components are read.
        let mut used = vec![0u8; stage.inputs.len()];
        let reads = stage
            .nodes
            .iter()
            .flat_map(|n| n.args[..n.op.arity()].iter().copied())
            .chain(stage.results.iter().flatten().flatten().copied());
        for o in reads {
            match o {
                Operand::Input { input, comp } => used[input as usize] |= 1 << comp,
                Operand::Const(_) | Operand::Param { .. } => {
                    if let std::collections::btree_map::Entry::Vacant(e) = pre_num.entry(o) {
                        e.insert(preloads.len() as u32);
                        preloads.push(o);
                    }
                }
                Operand::Node(_) => {}
            }
        }
        if preloads.len() as u64 > u64::from(m.registers()) {
            return Err(format!(
                "{} constants and params need a register each, the machine has {} registers",
                preloads.len(),
                m.registers()
            ));
        }
        let nodes = stage.nodes.len() as u32;
        let mut next = nodes;
        for (i, &mask) in used.iter().enumerate() {
            let mut comps = Vec::new();
            for c in 0..4u8 {
                if mask & (1 << c) != 0 {
                    input_val.insert((i as u16, c), next);
                    comps.push((c, next));
                    next += 1;
                }
            }
            items.push(Item {
                kind: Kind::Input {
                    input: i as u16,
                    comps: comps.clone(),
                },
                est: 0,
                tail: 0,
                preds: vec![],
                reads: vec![],
                pres: vec![],
                writes: comps.iter().map(|c| c.1).collect(),
                delay: 1,
            });
        }
        let values = next as usize;
        producer.resize(values, 0);
        for (i, it) in items.iter().enumerate() {
            for &v in &it.writes {
                producer[v as usize] = i;
            }
        }
        let n_inputs = items.len();
        let src = |o: Operand| -> Src {
            match o {
                Operand::Node(i) => Src::Val(i),
                Operand::Input { input, comp } => Src::Val(input_val[&(input, comp)]),
                _ => Src::Pre(pre_num[&o]),
            }
        };
        for (i, n) in stage.nodes.iter().enumerate() {
            let srcs: Vec<Src> = n.args[..n.op.arity()].iter().map(|&a| src(a)).collect();
            let lat = m.latency(n.op);
            producer[i] = items.len();
            items.push(Item {
                kind: Kind::Node {
                    node: i as u32,
                    lat,
                    srcs: srcs.clone(),
                    out: i as u32,
                },
                est: 0,
                tail: 0,
                preds: vec![],
                reads: vec![],
                pres: vec![],
                writes: vec![i as u32],
                delay: lat,
            });
        }
        for (r, res) in stage.results.iter().enumerate() {
            let comps: Vec<(u8, Src)> = res
                .iter()
                .enumerate()
                .filter_map(|(c, o)| o.map(|o| (c as u8, src(o))))
                .collect();
            items.push(Item {
                kind: Kind::Output {
                    result: r as u32,
                    comps,
                },
                est: 0,
                tail: 1,
                preds: vec![],
                reads: vec![],
                pres: vec![],
                writes: vec![],
                delay: 0,
            });
        }
        let mut readers = vec![Vec::new(); values];
        for (k, it) in items.iter_mut().enumerate() {
            let srcs: Vec<Src> = match &it.kind {
                Kind::Input { .. } => vec![],
                Kind::Node { srcs, .. } => srcs.clone(),
                Kind::Output { comps, .. } => comps.iter().map(|c| c.1).collect(),
            };
            for s in srcs {
                match s {
                    Src::Val(v) => {
                        if !it.reads.contains(&v) {
                            it.reads.push(v);
                            readers[v as usize].push(k);
                        }
                    }
                    Src::Pre(p) => {
                        if !it.pres.contains(&p) {
                            it.pres.push(p);
                        }
                    }
                }
            }
        }
        for k in 0..items.len() {
            let preds: Vec<(usize, u32)> = items[k]
                .reads
                .iter()
                .map(|&v| {
                    let p = producer[v as usize];
                    (p, items[p].delay)
                })
                .collect();
            items[k].preds = preds;
        }
        // Earliest starts: items are in topological order (inputs, nodes, outputs).
        for k in 0..items.len() {
            let est = items[k]
                .preds
                .iter()
                .map(|&(p, d)| items[p].est + d)
                .max()
                .unwrap_or(0);
            items[k].est = est;
        }
        // Tails, backwards: an item ends the fragment no earlier than each reader's tail
        // after its values land; an op lands one cycle before the end at the latest.
        for k in (0..items.len()).rev() {
            let mut tail = match items[k].kind {
                Kind::Output { .. } => 1,
                Kind::Input { .. } => 2,
                Kind::Node { lat, .. } => lat + 1,
            };
            for &v in &items[k].writes.clone() {
                for &r in &readers[v as usize] {
                    tail = tail.max(items[k].delay + items[r].tail);
                }
            }
            items[k].tail = tail;
        }
        // Decision order: by an estimate of when the item can start (inputs in the bus
        // order that favours long tails), ties by longer tail first; topological since
        // every delay is at least one cycle.
        let mut guess: Vec<u32> = items.iter().map(|it| it.est).collect();
        let mut ins: Vec<usize> = (0..n_inputs).collect();
        ins.sort_by_key(|&i| std::cmp::Reverse(items[i].tail));
        let step = m.processing_elements.div_ceil(m.input_bus);
        for (slot, &i) in ins.iter().enumerate() {
            guess[i] = slot as u32 * step;
        }
        for k in n_inputs..items.len() {
            guess[k] = items[k]
                .preds
                .iter()
                .map(|&(p, d)| guess[p] + d)
                .max()
                .unwrap_or(0);
        }
        let mut order: Vec<usize> = (0..items.len()).collect();
        order.sort_by_key(|&k| (guess[k], std::cmp::Reverse(items[k].tail), k));
        let mut p = Problem {
            items,
            order,
            producer,
            readers,
            preloads,
            values,
            copyable: vec![false; values],
            guess,
            component: vec![],
            first_of_part: vec![],
            min_cells: vec![],
            ii_bound: 0,
            length_bound: 0,
        };
        p.parts();
        p.min_cells = p.min_cells();
        p.ii_bound = p.compute_ii_bound(m);
        p.length_bound = p.compute_length_bound(m);
        Ok(p)
    }

    /// Let the search copy the values read by at least `readers` items (a value read
    /// along a long chain cannot live in one register for the whole chain).
    pub fn allow_copies(&mut self, readers: usize) {
        for (v, r) in self.readers.iter().enumerate() {
            self.copyable[v] = r.len() >= readers;
        }
    }

    /// [`Problem::min_cells`] of every value: with `L(p, r)` the longest path of delays
    /// from producer `p` to reader `r` (items are numbered in topological order),
    /// reader `r` starts at least `L(p, r)` after `p` and the value lands `delay_p` after
    /// `p`, so it is held from landing through `r`'s start: at least
    /// `L(p, r) - delay_p + 1` cycles in every schedule (copies included: at each of
    /// those cycles some register holds it). A value nothing reads still takes its landing cycle.
    fn min_cells(&self) -> Vec<u32> {
        let n = self.items.len();
        let mut cells = vec![1u32; self.values];
        let mut dist: Vec<i64> = vec![-1; n];
        for (p, it) in self.items.iter().enumerate() {
            if it.writes.is_empty() {
                continue;
            }
            let last = it
                .writes
                .iter()
                .flat_map(|&v| self.readers[v as usize].iter().copied())
                .max();
            let Some(last) = last else {
                continue;
            };
            dist[p..=last].iter_mut().for_each(|d| *d = -1);
            dist[p] = 0;
            for k in p + 1..=last {
                dist[k] = self.items[k]
                    .preds
                    .iter()
                    .filter(|&&(q, _)| q >= p && dist[q] >= 0)
                    .map(|&(q, d)| dist[q] + i64::from(d))
                    .max()
                    .unwrap_or(-1);
            }
            for &v in &it.writes {
                for &r in &self.readers[v as usize] {
                    let c = dist[r] - i64::from(it.delay) + 1;
                    cells[v as usize] = cells[v as usize].max(c.max(1) as u32);
                }
            }
        }
        cells
    }

    /// Connected parts by union-find over the data edges.
    fn parts(&mut self) {
        let n = self.items.len();
        let mut up: Vec<usize> = (0..n).collect();
        fn root(up: &mut [usize], mut x: usize) -> usize {
            while up[x] != x {
                up[x] = up[up[x]];
                x = up[x];
            }
            x
        }
        for k in 0..n {
            for &(q, _) in &self.items[k].preds {
                let (a, b) = (root(&mut up, k), root(&mut up, q));
                up[a] = b;
            }
        }
        self.component = (0..n).map(|k| root(&mut up, k)).collect();
        let mut seen = vec![false; n];
        self.first_of_part = vec![false; n];
        for &k in &self.order {
            let c = self.component[k];
            if !seen[c] {
                seen[c] = true;
                self.first_of_part[k] = true;
            }
        }
    }

    pub fn n_inputs(&self) -> u32 {
        self.items
            .iter()
            .filter(|i| matches!(i.kind, Kind::Input { .. }))
            .count() as u32
    }

    pub fn n_outputs(&self) -> u32 {
        self.items
            .iter()
            .filter(|i| matches!(i.kind, Kind::Output { .. }))
            .count() as u32
    }

    pub fn n_ops(&self) -> u32 {
        self.items
            .iter()
            .filter(|i| matches!(i.kind, Kind::Node { .. }))
            .count() as u32
    }

    /// A lower bound on II valid for every schedule the model allows, copies included
    /// (copies only add ops, reads, writes and lifetimes): per fragment, each resource's
    /// demand over its capacity per cycle. Slots: one per op. Write ports: one per op
    /// and per landed input component. Read ports: every value and preload read is read
    /// at least once. Buses: a transfer occupies `PEs` bus cycles of the II circle (one
    /// per processing element). Registers: every written value holds a register for at
    /// least [`Problem::min_cells`] cycles (the register cycles a fragment's values take
    /// in all, over the `II` cycles of a fragment's share of the register file), and the
    /// preloads hold one each for ever.
    fn compute_ii_bound(&self, m: &Machine) -> u32 {
        let ops = self.n_ops();
        let writes = self.values as u32;
        let banks = m.register_banks;
        let read = self.values as u32 + self.preloads.len() as u32;
        let free_regs = m.registers().saturating_sub(self.preloads.len() as u32);
        let parts = [
            ceil(ops, m.issue_slots),
            ceil(writes, banks * m.write_ports),
            ceil(read, banks * m.read_ports),
            ceil(self.n_inputs() * m.processing_elements, m.input_bus),
            ceil(self.n_outputs() * m.processing_elements, m.output_bus),
            if free_regs == 0 {
                u32::MAX / 4
            } else {
                let cells: u64 = self.min_cells.iter().map(|&c| u64::from(c)).sum();
                cells
                    .div_ceil(u64::from(free_regs))
                    .min(u64::from(u32::MAX / 4)) as u32
            },
        ];
        parts.into_iter().max().unwrap_or(1).max(1)
    }

    /// A lower bound on the length valid for every schedule at any II: the critical
    /// path; inputs in the best bus order (at most `input_bus` transfers start in any
    /// `PEs` consecutive cycles, since all of them occupy the last of those cycles'
    /// global bus cycle); outputs likewise after their earliest ready cycles.
    fn compute_length_bound(&self, m: &Machine) -> u32 {
        let path = self
            .items
            .iter()
            .map(|it| it.est + it.tail)
            .max()
            .unwrap_or(0);
        let pes = m.processing_elements;
        let mut tails: Vec<u32> = self
            .items
            .iter()
            .filter(|i| matches!(i.kind, Kind::Input { .. }))
            .map(|i| i.tail)
            .collect();
        tails.sort_unstable_by(|a, b| b.cmp(a));
        let bus_in = tails
            .iter()
            .enumerate()
            .map(|(k, t)| (k as u32 / m.input_bus) * pes + t)
            .max()
            .unwrap_or(0);
        let mut ests: Vec<u32> = self
            .items
            .iter()
            .filter(|i| matches!(i.kind, Kind::Output { .. }))
            .map(|i| i.est)
            .collect();
        ests.sort_unstable();
        let w = m.output_bus as usize;
        let mut at: Vec<u32> = Vec::with_capacity(ests.len());
        for (k, &e) in ests.iter().enumerate() {
            let t = if k >= w { e.max(at[k - w] + pes) } else { e };
            // Keep the sequence non-decreasing (a later-ready output goes no earlier).
            let t = at.last().map_or(t, |&l| t.max(l));
            at.push(t);
        }
        let bus_out = at.last().map_or(0, |&t| t + 1);
        path.max(bus_in).max(bus_out)
    }
}
