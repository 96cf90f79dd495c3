//! Lower bounds on II and on the length of one fragment, and the critical-path heights
//! the list and modulo schedulers order by. Every bound is a bound of the machine model
//! of SPEC section 3 (module doc of [`super`]): no schedule the verifier accepts beats
//! one. Each comes with the argument that makes it valid.
//!
//! II bounds (cycles per fragment per PE), each a resource's demand per fragment over its
//! capacity per cycle:
//!
//! * slots: `ceil(ops / issue_slots)`;
//! * read ports, before allocation (any bank): `ceil(reads / (banks x read_ports))`, where
//!   `reads` is the fewest read events per fragment that the port broadcast allows (see
//!   `read_facts`), and at least the rows that the ops reading a preload need when one
//!   cycle's ports must carry each one's private operands (`row_bound`);
//! * write ports: `ceil((ops + landed input components) / (banks x write_ports))`;
//! * input bus: `ceil(inputs x PEs / input_bus)`. A PE's transfer at local cycle `t` is
//!   a transfer in each of the global cycles `t .. t + PEs - 1` (one per PE), so in the
//!   steady state the II rows of the modulo circle carry `inputs x PEs` transfers in
//!   all, at most `input_bus` in a row;
//! * output bus: `ceil(results x PEs / output_bus)`, likewise.
//!
//! The bound is the largest; II steps by 1 (no cycle is owned, so II need not be a
//! multiple of the PEs). The length bound (`length_bound`) takes the inputs in the
//! order that suits the bound best, and from their landings the latencies along every
//! chain, the issue slots and read ports that late ops compete for, and the output
//! transfers from their earliest ready cycles.

use super::{distinct, is_preload, BoundPart, Resource};
use crate::entity::SecondaryMap;
use crate::machine::Machine;
use crate::scalar::{Operand, ScalarStage, Value, Values};

/// The lower bounds of a stage on a machine, and the heights used as priorities.
#[derive(Clone, Debug, PartialEq)]
pub struct Bounds {
    pub ii: u32,
    pub binding: Resource,
    pub parts: Vec<BoundPart>,
    pub length: u32,
    /// Cycles from issuing node i to the end of the fragment, at best.
    pub node_height: Vec<u32>,
    /// Cycles from starting the transfer of input i to the end of the fragment, at best.
    pub input_height: Vec<u32>,
}

/// Bit i set: component i of the input is read by some node or result.
pub(crate) fn input_reads(stage: &ScalarStage) -> Vec<u8> {
    let mut mask = vec![0u8; stage.inputs.len()];
    let mut note = |o: Operand| {
        if let Operand::Input { input, comp } = o {
            if let Some(m) = mask.get_mut(input as usize) {
                *m |= 1 << (comp & 3);
            }
        }
    };
    for n in &stage.nodes {
        n.args[..n.op.arity()].iter().for_each(|&a| note(a));
    }
    stage
        .results
        .iter()
        .flatten()
        .flatten()
        .for_each(|&o| note(o));
    mask
}

/// Critical-path heights: an output transfer takes 1 cycle; a node adds its latency; an
/// input transfer adds 1 (it lands the cycle after).
pub(crate) fn heights(stage: &ScalarStage, machine: &Machine) -> (Vec<u32>, Vec<u32>) {
    let lat: Vec<u32> = stage.nodes.iter().map(|n| machine.latency(n.op)).collect();
    let mut node = lat.clone();
    let mut input = vec![1u32; stage.inputs.len()];
    let raise = |node: &mut Vec<u32>, input: &mut Vec<u32>, o: Operand, below: u32| match o {
        Operand::Node(j) => {
            let j = j as usize;
            node[j] = node[j].max(lat[j] + below);
        }
        Operand::Input { input: i, .. } => {
            let i = i as usize;
            input[i] = input[i].max(1 + below);
        }
        _ => {}
    };
    for res in &stage.results {
        for &o in res.iter().flatten() {
            raise(&mut node, &mut input, o, 1);
        }
    }
    for i in (0..stage.nodes.len()).rev() {
        let below = node[i];
        let n = &stage.nodes[i];
        for &a in &n.args[..n.op.arity()] {
            raise(&mut node, &mut input, a, below);
        }
    }
    (node, input)
}

/// Compute the bounds. The stage must have passed [`super::validate`].
pub fn compute(stage: &ScalarStage, machine: &Machine) -> Bounds {
    let pes = machine.processing_elements;
    let ops = stage.nodes.len() as u32;
    let facts = read_facts(stage, machine);
    let reads = facts.reads;
    let landed: u32 = input_reads(stage).iter().map(|m| m.count_ones()).sum();
    let inputs = stage.inputs.len() as u32;
    let results = stage.results.len() as u32;
    // Ties go to the first listed: the buses are the paper's point.
    let parts = vec![
        BoundPart {
            resource: Resource::InputBus,
            cycles: (inputs * pes).div_ceil(machine.input_bus),
        },
        BoundPart {
            resource: Resource::OutputBus,
            cycles: (results * pes).div_ceil(machine.output_bus),
        },
        BoundPart {
            resource: Resource::Slots,
            cycles: ops.div_ceil(machine.issue_slots),
        },
        BoundPart {
            resource: Resource::ReadPorts,
            cycles: reads
                .div_ceil(machine.register_banks * machine.read_ports)
                .max(row_bound(stage, machine, &facts.private)),
        },
        BoundPart {
            resource: Resource::WritePorts,
            cycles: (ops + landed).div_ceil(machine.register_banks * machine.write_ports),
        },
    ];
    let mut top = parts[0];
    for p in &parts[1..] {
        if p.cycles > top.cycles {
            top = *p;
        }
    }
    let ii = top.cycles.max(1);
    let (node_height, input_height) = heights(stage, machine);
    let length = length_bound(stage, machine, &node_height, &input_height, &facts.private);
    Bounds {
        ii,
        binding: top.resource,
        parts,
        length,
        node_height,
        input_height,
    }
}

/// What the read-port bounds know about a fragment's reads.
pub(crate) struct ReadFacts {
    /// The fewest read events per fragment ([`read_facts`]).
    pub reads: u32,
    /// Per-fragment values whose readers all depend on one another (one dependence path
    /// through every reader), so that no two of its readers ever issue in one cycle and
    /// each reader pays its own read event for it.
    pub private: Vec<Operand>,
}

/// The fewest read events one fragment needs, summed over its values.
///
/// A read event is one register read through a bank port in one cycle; the port
/// broadcasts it to every consumer of that register in that cycle (module doc of
/// [`super`]). For each value read by `k` ops (and maybe output transfers):
///
/// * it needs at least 1 event;
/// * at least `ceil(k / slots)`: one event serves consumers of one cycle of one PE, and
///   at most `slots` ops issue per cycle (per fragment's worth of II cycles in the steady
///   state, even when events of a preload serve ops of several fragments at once);
/// * for a per-fragment value (not a preload), at least the longest chain of its readers
///   in which each depends on the one before: those ops issue in distinct cycles, and an
///   event serves only one fragment's value (a register holds one value in a cycle, and a
///   per-fragment value is never shared by two fragments), whether the op reads the value
///   itself or a scheduled copy of it.
///
/// Events of different values are distinct (two values read in one cycle are live at once,
/// so they sit in different registers). Copies ([`super::Origin::Copy`]) add none: a copy may read
/// its source in a cycle where a consumer already reads it. Each term is a lower bound on
/// its own value's events, so the sum is a lower bound on a fragment's read events, and
/// over many fragments `II x banks x read_ports` must cover them.
///
/// A value whose longest reader chain is all of its readers is *private* to each reader
/// (listed in [`ReadFacts::private`], used by [`row_bound`]).
pub(crate) fn read_facts(stage: &ScalarStage, machine: &Machine) -> ReadFacts {
    // readers[v]: ops reading v (each op once), outputs: values read by some transfer;
    // `None` for a value nothing reads. Walked in value (= operand) order.
    let values = Values::new(stage);
    let mut readers: SecondaryMap<Value, Option<Vec<usize>>> =
        SecondaryMap::with_len(values.len(), None);
    for (i, n) in stage.nodes.iter().enumerate() {
        for &a in &n.args[..n.op.arity()] {
            let list = readers[values.of(a)].get_or_insert_with(Vec::new);
            if list.last() != Some(&i) {
                list.push(i);
            }
        }
    }
    for o in stage.results.iter().flatten().flatten() {
        readers[values.of(*o)].get_or_insert_with(Vec::new);
    }
    let slots = machine.issue_slots.max(1);
    let mut total = 0u32;
    let mut private = Vec::new();
    let mut chain = vec![0u32; stage.nodes.len()];
    for (k, list) in readers.iter() {
        let Some(list) = list else {
            continue;
        };
        let v = values.operand(k);
        let mut need = (list.len() as u32).div_ceil(slots).max(1);
        if !is_preload(v) && list.len() == 1 {
            private.push(v);
        } else if !is_preload(v) && list.len() > 1 {
            // chain[i]: most readers of v on one dependence path ending at node i. Nodes
            // before the first reader have none.
            let (first, last) = (list[0], list[list.len() - 1]);
            let mut longest = 0;
            let mut next = 0;
            // Up to the last reader: past it no chain gains a reader (walking to the end of
            // the stage for every value was quadratic in the stage's length).
            for i in first..=last {
                let n = &stage.nodes[i];
                let mut c = n.args[..n.op.arity()]
                    .iter()
                    .filter_map(|a| match a {
                        Operand::Node(j) if (*j as usize) >= first && (*j as usize) < i => {
                            Some(chain[*j as usize])
                        }
                        _ => None,
                    })
                    .max()
                    .unwrap_or(0);
                if list.get(next) == Some(&i) {
                    c += 1;
                    next += 1;
                }
                chain[i] = c;
                longest = longest.max(c);
            }
            need = need.max(longest);
            if longest as usize == list.len() {
                private.push(v);
            }
        }
        total += need;
    }
    ReadFacts {
        reads: total,
        private,
    }
}

/// A bound on II from the read ports of one cycle, for ops that read a preload.
///
/// Every op reading a constant or param needs, in its cycle, one read event for each of
/// its private operands (values of [`ReadFacts::private`]: no other op of its cycle reads
/// them; other fragments' copies are other values in other registers) and at least one
/// event for a preload. So a cycle (a row of the modulo table, all fragments together)
/// holding `k` such ops reads at least the sum of their private counts plus one, which
/// must fit the `banks x read_ports` ports, and `k <= slots`. With `kmax` the largest `k`
/// for which even the `k` ops with the fewest private operands fit, the `n` preload
/// readers of a fragment need at least `ceil(n / kmax)` of the II rows. Copies only add
/// ops and reads, so the bound holds for every schedule. (Stress-chain: 160 mads, each
/// with a private accumulator and a private input component read by a chain, 2 x 3 + 1
/// <= 8 < 2 x 4 + 1, so `kmax = 3` and II >= 54.)
pub(crate) fn row_bound(stage: &ScalarStage, machine: &Machine, private: &[Operand]) -> u32 {
    let ports = machine.register_banks * machine.read_ports;
    let mut costs: Vec<u32> = Vec::new();
    for n in &stage.nodes {
        let args = &n.args[..n.op.arity()];
        if !args.iter().any(|&a| is_preload(a)) {
            continue;
        }
        let own = distinct(args.iter().copied())
            .into_iter()
            .filter(|a| private.binary_search(a).is_ok())
            .count() as u32;
        costs.push(own);
    }
    if costs.is_empty() {
        return 0;
    }
    costs.sort_unstable();
    let mut kmax = 0u32;
    let mut used = 1u32;
    for &c in &costs {
        if kmax >= machine.issue_slots || used + c > ports {
            break;
        }
        used += c;
        kmax += 1;
    }
    if kmax == 0 {
        // Not even one fits: placement will say why; no claim here.
        return 0;
    }
    (costs.len() as u32).div_ceil(kmax)
}

/// Input orders [`length_bound`] evaluates, at most (5! = 120: every order of up to five
/// inputs).
const MAX_ORDERS: usize = 120;

/// The earliest cycle at which the transfer in position `pos` (from 0) of a bus order
/// can start: `PEs x floor(pos / width)` (see [`length_bound`]).
fn slot(pos: usize, pes: u32, width: u32) -> u32 {
    pes * (pos as u32 / width.max(1))
}

/// A lower bound on the length of one fragment.
///
/// **The bus order.** Sort one fragment's input transfers by cycle, `c_0 <= c_1 <= ...`.
/// Transfers `j < k` with `c_k - c_j < PEs` meet in global cycle `c_k`: PE `c_k - c_j`
/// runs transfer `j` there while PE 0 runs transfer `k` (each PE's fragment starts at
/// the same local cycle). So at most `input_bus` of them start in any `PEs` consecutive
/// cycles, `c_k >= c_(k - input_bus) + PEs`, and `c_k >= slot(k) = PEs x floor(k /
/// input_bus)`: the input in position `k` lands at `slot(k) + 1` or later. Other
/// fragments only take more of the bus.
///
/// Given lower bounds on the landing cycles, three terms bound the length (one more
/// than the last cycle in use):
///
/// 1. **Chains.** With `h_i` input `i`'s height ([`heights`]: its transfer, the
///    latencies of its longest chain and the output transfer), length >= `land_i - 1 +
///    h_i`. Over all orders at once: giving the tallest input the first position, and so
///    on, minimises the largest `slot(k) + h` (exchanging two inputs that are not so
///    paired never lowers it), so `max_k slot(k) + h_(k)`, heights in decreasing order,
///    holds for every order.
/// 2. **Slots and read ports** ([`issue_bound`]). With `e_i` the earliest issue of node
///    `i` by dependences and latencies from the landings (0 from preloads alone) and
///    `q_i` its height, the nodes `S` with `e_i >= t` and `q_i >= q` issue in at least
///    `cycles(S)` distinct cycles from `t` on, the last at `t + cycles(S) - 1` or later,
///    and that one's height gives length >= `t + cycles(S) - 1 + q`. `cycles(S)` is at
///    least `|S| / kmax` and `private(S) / ports`, rounded up: in its cycle a node needs
///    its own read event for each of its private operands ([`ReadFacts::private`]: no
///    other node of the cycle reads them, and distinct values read in one cycle are in
///    distinct registers), the cycle has `ports = banks x read_ports` events, and `kmax`
///    is the most nodes of `S` one cycle can hold: the cheapest first while they fit the
///    slots and the ports. (Four last mads of three private operands each, on 8 ports:
///    two a cycle, so two cycles.) Other fragments' ops only take more.
/// 3. **Outputs** ([`output_bound`]). Result `r` cannot be sent before its components are
///    ready: `e_j + latency_j` for a node, the landing for an input, 0 for a preload. By
///    the argument of the bus order, at most `output_bus` transfers start in any `PEs`
///    consecutive cycles, so the sorted transfers are `output_bus` machines that take
///    `PEs` cycles a job; with equal job times, sending in order of readiness, each at
///    the earliest cycle that allows, gives the least last cycle of all schedules
///    (release-date order is optimal for the makespan of equal jobs), so length >= that
///    cycle + 1.
///
/// Each term grows with the landings, so it holds for every schedule whose landings are
/// no earlier than those assumed. Every schedule moves its inputs in some order, so the
/// least, over orders, of the largest term is a bound. With `k` inputs the orders are
/// enumerated up to [`MAX_ORDERS`]: every choice of the inputs in the last `m` positions,
/// in order, for the largest `m` with `k! / (k - m)!` within the limit (every order
/// when `k <= 5`; which input arrives last, at least, for any `k`). The inputs not
/// placed are taken to land at cycle 1, which weakens the bound but keeps it valid.
pub(crate) fn length_bound(
    stage: &ScalarStage,
    machine: &Machine,
    node_height: &[u32],
    input_height: &[u32],
    private: &[Operand],
) -> u32 {
    let (pes, width) = (machine.processing_elements, machine.input_bus);
    let k = stage.inputs.len();
    let mut sorted = input_height.to_vec();
    sorted.sort_unstable_by(|a, b| b.cmp(a));
    let chains = sorted
        .iter()
        .enumerate()
        .map(|(pos, h)| slot(pos, pes, width) + h)
        .max()
        .unwrap_or(0);
    let ctx = Orders::new(stage, machine, node_height, input_height, private);
    let mut m = 0;
    let mut count = 1usize;
    while m < k && count * (k - m) <= MAX_ORDERS {
        count *= k - m;
        m += 1;
    }
    let mut land = vec![1u32; k];
    let mut used = vec![false; k];
    let mut best = u32::MAX;
    ctx.search(k, k - m, &mut land, &mut used, chains, &mut best);
    chains.max(best).max(1)
}

/// What [`length_bound`] evaluates per order of the inputs.
struct Orders<'a> {
    stage: &'a ScalarStage,
    machine: &'a Machine,
    latency: Vec<u32>,
    input_height: &'a [u32],
    /// Per node: its distinct private operands ([`ReadFacts::private`]).
    private: Vec<u32>,
    /// Per node: the index of its height among the distinct heights, tallest first.
    height_rank: Vec<usize>,
    /// The distinct node heights, tallest first.
    heights: Vec<u32>,
    /// The inputs by height, shortest first.
    shortest_first: Vec<usize>,
}

/// The distinct node heights, tallest first, and per node the index of its height among
/// them ([`Orders`]' `heights` and `height_rank`).
fn ranked_heights(node_height: &[u32]) -> (Vec<u32>, Vec<usize>) {
    let mut heights = node_height.to_vec();
    heights.sort_unstable_by(|a, b| b.cmp(a));
    heights.dedup();
    let rank = node_height
        .iter()
        .map(|h| heights.partition_point(|x| x > h))
        .collect();
    (heights, rank)
}

impl<'a> Orders<'a> {
    fn new(
        stage: &'a ScalarStage,
        machine: &'a Machine,
        node_height: &[u32],
        input_height: &'a [u32],
        private: &[Operand],
    ) -> Orders<'a> {
        let (heights, height_rank) = ranked_heights(node_height);
        let private = stage
            .nodes
            .iter()
            .map(|n| {
                distinct(n.args[..n.op.arity()].iter().copied())
                    .into_iter()
                    .filter(|a| private.binary_search(a).is_ok())
                    .count() as u32
            })
            .collect();
        let mut shortest_first: Vec<usize> = (0..input_height.len()).collect();
        shortest_first.sort_by_key(|&i| input_height[i]);
        Orders {
            shortest_first,
            stage,
            machine,
            latency: stage.nodes.iter().map(|n| machine.latency(n.op)).collect(),
            input_height,
            private,
            height_rank,
            heights,
        }
    }

    /// The least bound over the orders that put unused inputs in positions `from..pos`
    /// (`pos` counts down to `from`; the inputs left over land at cycle 1).
    #[cfg(test)]
    fn least(&self, pos: usize, from: usize, land: &mut [u32], used: &mut [bool]) -> u32 {
        let mut best = u32::MAX;
        self.search(pos, from, land, used, 0, &mut best);
        best
    }

    /// [`Orders::least`] by branch and bound: `best` is the least bound found so far.
    /// With some positions still open, the bound of the landings so far (the inputs not
    /// placed landing at cycle 1) is at most that of any completion (every term grows
    /// with the landings), so a branch that already reaches `best` is cut; and once
    /// `best` is at most `floor` (a bound that holds for every order) nothing can lower
    /// the result.
    fn search(
        &self,
        pos: usize,
        from: usize,
        land: &mut [u32],
        used: &mut [bool],
        floor: u32,
        best: &mut u32,
    ) {
        if *best <= floor {
            return;
        }
        let here = self.bound(land);
        if pos == from {
            *best = (*best).min(here);
            return;
        }
        if here >= *best {
            return;
        }
        let m = self.machine;
        let at = slot(pos - 1, m.processing_elements, m.input_bus) + 1;
        // Shortest inputs last first: the order the chain term likes, so that a bound at
        // `floor` is found early and ends the search.
        for &i in &self.shortest_first {
            if used[i] {
                continue;
            }
            used[i] = true;
            land[i] = at;
            self.search(pos - 1, from, land, used, floor, best);
            land[i] = 1;
            used[i] = false;
        }
    }

    /// The largest of the three terms of [`length_bound`] for these landings.
    fn bound(&self, land: &[u32]) -> u32 {
        let mut earliest: Vec<u32> = Vec::with_capacity(self.stage.nodes.len());
        for n in &self.stage.nodes {
            let e = n.args[..n.op.arity()]
                .iter()
                .map(|&a| self.ready(&earliest, land, a))
                .max()
                .unwrap_or(0);
            earliest.push(e);
        }
        let chains = land
            .iter()
            .zip(self.input_height)
            .map(|(l, h)| l - 1 + h)
            .max()
            .unwrap_or(0);
        chains
            .max(self.issue_bound(&earliest))
            .max(self.output_bound(&earliest, land))
    }

    /// When operand `o` can first be read.
    fn ready(&self, earliest: &[u32], land: &[u32], o: Operand) -> u32 {
        match o {
            Operand::Node(j) => earliest[j as usize] + self.latency[j as usize],
            Operand::Input { input, .. } => land[input as usize],
            _ => 0,
        }
    }

    /// Term 2 of [`length_bound`]: slots and read ports of the nodes that cannot issue
    /// before a cycle.
    ///
    /// The largest `t + cycles(S) - 1 + q` over the start cycles `t` (latest first, the
    /// nodes with `e_i >= t` added as `t` falls) and the heights `q` (the nodes of `S`
    /// with `q_i >= q`). `cycles` is the largest of three terms, so the largest sum is
    /// the largest over the terms of each term's largest sum:
    ///
    /// * `ceil(n / slots)`: `q + ceil(n / slots) = ceil((slots x q + n) / slots)`, so the
    ///   largest `slots x q + n` over the heights decides it: a tree over the height
    ///   ranks with that value per rank, a node of rank `r` adding 1 to the ranks from
    ///   `r` on ([`MaxAdd`]);
    /// * `ceil(private / ports)`: likewise with `ports x q + private`;
    /// * `ceil(n / kmax)`: `kmax` depends only on the counts of each private class capped
    ///   at `slots` ([`most_in_a_cycle`] takes at most `slots` of a class), which change
    ///   only at the ranks of the first `slots` nodes of each class: between those
    ///   ranks `kmax` is one `k`, and a tree with `k x q + n` per rank gives the largest
    ///   sum there (`k = slots` is the first term).
    ///
    /// A scan of every rank for every start cycle (what this replaced, kept as a test
    /// oracle) was quadratic in the stage's length.
    fn issue_bound(&self, earliest: &[u32]) -> u32 {
        let m = self.machine;
        let ports = m.register_banks * m.read_ports;
        let slots = m.issue_slots.max(1);
        let ranks = self.heights.len();
        if earliest.is_empty() || ranks == 0 {
            return 0;
        }
        let class = |i: usize| self.private[i].min(3) as usize;
        // The most one cycle can ever hold; `kmax` only grows with the set.
        let mut all = [0u32; 4];
        (0..earliest.len()).for_each(|i| all[class(i)] += 1);
        let most = most_in_a_cycle(&all, slots, ports).min(slots);
        let q = |r: usize| u64::from(self.heights[r]);
        let scaled = |k: u64| -> MaxAdd { MaxAdd::new((0..ranks).map(|r| k * q(r)).collect()) };
        let mut by_slots = scaled(u64::from(slots));
        let port_scale = u64::from(ports.max(1));
        let mut by_ports = scaled(port_scale);
        // by_k[k - 1] for the `kmax` below `slots` that can occur.
        let mut by_k: Vec<MaxAdd> = (1..most.min(slots - 1) + 1)
            .map(|k| scaled(u64::from(k)))
            .collect();
        // Per class, the nodes so far at each rank (to find a class's j-th node by rank).
        let mut per_class: Vec<Fenwick> = (0..4).map(|_| Fenwick::new(ranks)).collect();
        let mut by_start: Vec<usize> = (0..earliest.len()).collect();
        by_start.sort_unstable_by_key(|&i| std::cmp::Reverse(earliest[i]));
        let mut best = 0u64;
        let mut lowest = ranks;
        let mut marks: Vec<(usize, usize)> = Vec::new();
        let mut k = 0;
        while k < by_start.len() {
            let t = u64::from(earliest[by_start[k]]);
            while k < by_start.len() && u64::from(earliest[by_start[k]]) == t {
                let i = by_start[k];
                let (r, c) = (self.height_rank[i], class(i));
                by_slots.add_from(r, 1);
                by_ports.add_from(r, c as u64);
                by_k.iter_mut().for_each(|tree| tree.add_from(r, 1));
                per_class[c].add(r, 1);
                lowest = lowest.min(r);
                k += 1;
            }
            let top = |x: u64, scale: u64| t + x.div_ceil(scale) - 1;
            best = best.max(top(by_slots.max(lowest, ranks), u64::from(slots)));
            best = best.max(top(by_ports.max(lowest, ranks), port_scale));
            if by_k.is_empty() {
                continue;
            }
            // The ranks where a class's capped count changes, and `kmax` between them
            // (it only grows with the ranks: past `slots`, the first term has it).
            marks.clear();
            for (c, f) in per_class.iter().enumerate() {
                let have = f.total().min(u64::from(slots));
                marks.extend((1..=have).map(|j| (f.position(j), c)));
            }
            marks.sort_unstable();
            let mut capped = [0u32; 4];
            let mut open: Option<(usize, u32)> = None;
            let mut at = 0;
            let segment = |lo: usize, hi: usize, kmax: u32, best: &mut u64| {
                if kmax > 0 && kmax < slots {
                    let tree = &by_k[kmax as usize - 1];
                    *best = (*best).max(top(tree.max(lo, hi), u64::from(kmax)));
                }
            };
            while at < marks.len() {
                let r = marks[at].0;
                while at < marks.len() && marks[at].0 == r {
                    capped[marks[at].1] += 1;
                    at += 1;
                }
                let kmax = most_in_a_cycle(&capped, slots, ports);
                match open {
                    Some((_, k)) if k == kmax => {}
                    Some((lo, k)) => {
                        segment(lo, r, k, &mut best);
                        open = Some((r, kmax));
                    }
                    None => open = Some((r, kmax)),
                }
                if kmax >= slots {
                    open = None;
                    break;
                }
            }
            if let Some((lo, k)) = open {
                segment(lo, ranks, k, &mut best);
            }
        }
        best as u32
    }

    /// [`Orders::issue_bound`] as first written: every rank for every start cycle (what
    /// the faster form must agree with).
    #[cfg(test)]
    fn issue_bound_by_scan(&self, earliest: &[u32]) -> u32 {
        let m = self.machine;
        let ports = m.register_banks * m.read_ports;
        let slots = m.issue_slots;
        let mut by_start: Vec<usize> = (0..earliest.len()).collect();
        by_start.sort_unstable_by_key(|&i| std::cmp::Reverse(earliest[i]));
        // count[rank][c]: nodes so far (all with e >= t) of that height and c private
        // operands (at most 3, the largest arity).
        let mut count = vec![[0u32; 4]; self.heights.len()];
        let mut best = 0u32;
        let mut k = 0;
        while k < by_start.len() {
            let t = earliest[by_start[k]];
            while k < by_start.len() && earliest[by_start[k]] == t {
                let i = by_start[k];
                count[self.height_rank[i]][self.private[i].min(3) as usize] += 1;
                k += 1;
            }
            let mut cum = [0u32; 4];
            for (rank, &q) in self.heights.iter().enumerate() {
                for c in 0..4 {
                    cum[c] += count[rank][c];
                }
                let n: u32 = cum.iter().sum();
                if n == 0 {
                    continue;
                }
                let private: u32 = (0..4).map(|c| c as u32 * cum[c]).sum();
                let mut cycles = n.div_ceil(slots).max(private.div_ceil(ports.max(1)));
                let kmax = most_in_a_cycle(&cum, slots, ports);
                if kmax > 0 {
                    cycles = cycles.max(n.div_ceil(kmax));
                }
                best = best.max(t + cycles - 1 + q);
            }
        }
        best
    }

    /// Term 3 of [`length_bound`]: the outputs from their earliest ready cycles.
    fn output_bound(&self, earliest: &[u32], land: &[u32]) -> u32 {
        let m = self.machine;
        let mut release: Vec<u32> = self
            .stage
            .results
            .iter()
            .map(|res| {
                res.iter()
                    .flatten()
                    .map(|&o| self.ready(earliest, land, o))
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        release.sort_unstable();
        let w = m.output_bus.max(1) as usize;
        let mut sent: Vec<u32> = Vec::with_capacity(release.len());
        for (k, &r) in release.iter().enumerate() {
            let after = if k >= w {
                sent[k - w] + m.processing_elements
            } else {
                0
            };
            sent.push(r.max(after));
        }
        sent.iter().map(|c| c + 1).max().unwrap_or(0)
    }
}

/// Values over `0..len` (height ranks) with "add to every value from `r` on" and "the
/// largest value in `lo..hi`", each in `O(log len)`: a segment tree whose node holds the
/// largest of its children plus what was added to all of its range.
struct MaxAdd {
    size: usize,
    /// `max[node]`: the largest value below the node, its own additions included.
    max: Vec<u64>,
    /// `add[node]`: added to every value of the node's range.
    add: Vec<u64>,
}

impl MaxAdd {
    fn new(base: Vec<u64>) -> MaxAdd {
        let size = base.len().next_power_of_two().max(1);
        let mut max = vec![0; 2 * size];
        max[size..size + base.len()].copy_from_slice(&base);
        for v in (1..size).rev() {
            max[v] = max[2 * v].max(max[2 * v + 1]);
        }
        MaxAdd {
            size,
            max,
            add: vec![0; 2 * size],
        }
    }

    /// Add `x` to the values at `r..len` (the padding past `len` too: never asked for).
    fn add_from(&mut self, r: usize, x: u64) {
        self.add_in(1, 0, self.size, r, x);
    }

    fn add_in(&mut self, v: usize, lo: usize, hi: usize, r: usize, x: u64) {
        if hi <= r {
            return;
        }
        if r <= lo {
            self.max[v] += x;
            self.add[v] += x;
            return;
        }
        let mid = (lo + hi) / 2;
        self.add_in(2 * v, lo, mid, r, x);
        self.add_in(2 * v + 1, mid, hi, r, x);
        self.max[v] = self.max[2 * v].max(self.max[2 * v + 1]) + self.add[v];
    }

    /// The largest value in `lo..hi` (`lo < hi`).
    fn max(&self, lo: usize, hi: usize) -> u64 {
        self.max_in(1, 0, self.size, lo, hi)
    }

    fn max_in(&self, v: usize, a: usize, b: usize, lo: usize, hi: usize) -> u64 {
        if lo <= a && b <= hi {
            return self.max[v];
        }
        let mid = (a + b) / 2;
        let mut best = 0;
        if lo < mid {
            best = best.max(self.max_in(2 * v, a, mid, lo, hi));
        }
        if hi > mid {
            best = best.max(self.max_in(2 * v + 1, mid, b, lo, hi));
        }
        best + self.add[v]
    }
}

/// Counts over `0..len` with prefix sums and "the position of the `j`-th", each in
/// `O(log len)` (a Fenwick tree).
struct Fenwick {
    tree: Vec<u64>,
    total: u64,
}

impl Fenwick {
    fn new(len: usize) -> Fenwick {
        Fenwick {
            tree: vec![0; len + 1],
            total: 0,
        }
    }

    fn add(&mut self, r: usize, x: u64) {
        self.total += x;
        let mut i = r + 1;
        while i < self.tree.len() {
            self.tree[i] += x;
            i += i & i.wrapping_neg();
        }
    }

    fn total(&self) -> u64 {
        self.total
    }

    /// The least `r` whose prefix sum reaches `j` (`1 <= j <= total`).
    fn position(&self, j: u64) -> usize {
        let n = self.tree.len() - 1;
        let (mut pos, mut left) = (0usize, j);
        let mut step = n.next_power_of_two();
        while step > 0 {
            let next = pos + step;
            if next <= n && self.tree[next] < left {
                pos = next;
                left -= self.tree[next];
            }
            step /= 2;
        }
        pos
    }
}

/// The most nodes one cycle can hold, of `count[c]` nodes with `c` private operands
/// each: the cheapest first, while they fit `slots` and `ports`.
fn most_in_a_cycle(count: &[u32; 4], slots: u32, ports: u32) -> u32 {
    let (mut k, mut used) = (0u32, 0u32);
    for (c, &avail) in count.iter().enumerate() {
        let c = c as u32;
        let by_ports = (ports - used).checked_div(c).unwrap_or(u32::MAX);
        let take = avail.min(slots - k).min(by_ports);
        k += take;
        used += take * c;
        if take < avail {
            break;
        }
    }
    k
}

/// Three inputs summed (`bounds::tests`, `verify::tests`).
#[cfg(test)]
pub(crate) fn three_on_a_wide_bus() -> ScalarStage {
    use crate::scalar::fixtures::{inp, node, tex};
    use texshade_vm::ScalarOp;
    let mut st = ScalarStage {
        name: "three".into(),
        inputs: (0..3).map(tex).collect(),
        ..ScalarStage::default()
    };
    st.nodes
        .push(node(ScalarOp::Add, &[inp(0, 0), inp(1, 0)], None));
    st.nodes
        .push(node(ScalarOp::Add, &[Operand::Node(0), inp(2, 0)], None));
    st.results = vec![[Some(Operand::Node(1)); 4]];
    st
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scalar::fixtures::{inp, node, tex};
    use crate::scalar::ScalarStage;
    use texshade_vm::ScalarOp;

    fn stage(inputs: u16) -> ScalarStage {
        ScalarStage {
            name: "t".into(),
            inputs: (0..inputs).map(tex).collect(),
            ..ScalarStage::default()
        }
    }

    /// The length of the compiler's schedule, no better than the bounds (the verifier,
    /// which sits above the scheduler, checks such schedules in `verify.rs`'s tests and
    /// the compiler's `tests/sched.rs`).
    fn scheduled_length(st: &ScalarStage, m: &Machine) -> u32 {
        let s = crate::sched::schedule(st, m).unwrap();
        assert!(s.ii >= s.ii_lower_bound && s.length >= s.length_lower_bound);
        s.length
    }

    #[test]
    fn late_ops_with_private_operands_share_the_read_ports() {
        // Inputs land at 1, 5, 9; then four mads, each of three private components (8
        // ports hold two of them a cycle): mads at 9 and 10, the last lands at 13, out at
        // 13, length 14. The slots alone would allow all four at 9 (length 13).
        let mut st = stage(3);
        for c in 0..4 {
            st.nodes.push(node(
                ScalarOp::Mad,
                &[inp(0, c), inp(1, c), inp(2, c)],
                None,
            ));
        }
        st.results = vec![[0, 1, 2, 3].map(|i| Some(Operand::Node(i)))];
        let m = Machine::default();
        assert_eq!(compute(&st, &m).length, 14);
        assert_eq!(scheduled_length(&st, &m), 14);
    }

    #[test]
    fn outputs_count_from_their_earliest_ready_cycle() {
        // One input landing at 1, three adds (the last lands at 4), two results of it:
        // sent at 4 and 8 at the earliest (4 PEs share a 1-wide output bus), length 9.
        // From cycle 0 the output bus alone would say 5.
        let mut st = stage(1);
        st.nodes
            .push(node(ScalarOp::Add, &[inp(0, 0), inp(0, 1)], None));
        for i in 0..2 {
            st.nodes
                .push(node(ScalarOp::Add, &[Operand::Node(i), inp(0, 2)], None));
        }
        st.results = vec![[Some(Operand::Node(2)); 4]; 2];
        let m = Machine::default();
        assert_eq!(compute(&st, &m).length, 9);
        assert_eq!(scheduled_length(&st, &m), 9);
    }

    #[test]
    fn beyond_five_inputs_the_last_arrival_still_counts() {
        // Six inputs, eight muls on each; a 16-wide output bus takes the outputs out of
        // the picture. Whichever input is last lands at 21 and its eight muls need two
        // cycles of four slots: the last issues at 22, lands at 24, length 25. With every
        // input taken to land at 1 (all that was claimed beyond five inputs), only the
        // chains count: 20 + 4 = 24.
        let mut st = stage(6);
        for i in 0..6 {
            for j in 0..8u8 {
                let args = [inp(i, j % 4), inp(i, (j + 1) % 4)];
                st.nodes.push(node(ScalarOp::Mul, &args, None));
                if j % 4 == 3 {
                    let n = st.nodes.len() as u32;
                    let res = [n - 4, n - 3, n - 2, n - 1].map(|k| Some(Operand::Node(k)));
                    st.results.push(res);
                }
            }
        }
        let m = Machine::from_toml("output_bus = 16").unwrap();
        let b = compute(&st, &m);
        assert_eq!(b.length, 25);
        let facts = read_facts(&st, &m);
        let orders = Orders::new(&st, &m, &b.node_height, &b.input_height, &facts.private);
        // Every input at 1: slots give 1 + 12 - 1 + 3 = 15, below the chains' 24.
        let (mut land, mut used) = (vec![1; 6], vec![false; 6]);
        assert_eq!(orders.least(6, 6, &mut land, &mut used), 15);
        assert!(scheduled_length(&st, &m) >= 25);
    }

    /// The issue term by trees gives what a scan of every rank for every start cycle
    /// gives: random earliest cycles, heights and private counts, on machines of 1 to
    /// 8 slots and 0 to 16 read ports.
    #[test]
    fn the_issue_term_by_trees_is_the_scan() {
        let mut seed = 4242u32;
        let mut below = |m: u32| {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) % m
        };
        let st = stage(0);
        let mut differ = 0;
        for case in 0..400 {
            let slots = [1, 2, 4, 8][case % 4];
            let m = Machine {
                issue_slots: slots,
                read_ports: [0, 1, 2][case / 4 % 3],
                register_banks: [1, 3, 8][case / 12 % 3],
                ..Machine::default()
            };
            let n = 1 + below(120) as usize;
            let spread = 1 + below(40);
            let node_height: Vec<u32> = (0..n).map(|_| 1 + below(spread)).collect();
            let late = 1 + below(60);
            let earliest: Vec<u32> = (0..n).map(|_| below(late)).collect();
            let private: Vec<u32> = (0..n).map(|_| below(5)).collect();
            let (heights, height_rank) = ranked_heights(&node_height);
            let orders = Orders {
                stage: &st,
                machine: &m,
                latency: vec![1; n],
                input_height: &[],
                private,
                height_rank,
                heights,
                shortest_first: Vec::new(),
            };
            let (fast, scan) = (
                orders.issue_bound(&earliest),
                orders.issue_bound_by_scan(&earliest),
            );
            assert_eq!(fast, scan, "case {case}");
            differ += usize::from(fast > earliest.iter().max().copied().unwrap_or(0) + 1);
        }
        assert!(differ > 100, "{differ}");
    }

    #[test]
    fn the_bus_bounds_are_not_rounded_to_the_pes() {
        // Three inputs on a 2-wide bus: 12 transfer-cycles over 2 a row, II >= 6 (a
        // multiple of the 4 PEs would say 8), and the compiler schedules at 6 (verified
        // in `verify.rs`'s tests).
        let m = Machine::from_toml("input_bus = 2").unwrap();
        let b = compute(&three_on_a_wide_bus(), &m);
        assert_eq!((b.ii, b.binding), (6, Resource::InputBus));
        let s = crate::sched::schedule(&three_on_a_wide_bus(), &m).unwrap();
        assert_eq!(s.ii, 6);
    }
}
