//! Lower bounds on II and on the length of one fragment, and the critical-path heights
//! the list and modulo schedulers order by.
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
//! * input bus: `ceil(inputs / input_bus) x PEs` (each PE owns every PEs-th bus cycle);
//! * output bus: `ceil(results / output_bus) x PEs`.
//!
//! The bound is the largest, rounded up to the II step (a multiple of the PEs when a bus
//! is used). The length bound is the critical path from the bus: inputs arriving in the
//! best possible order (the input with the longest path below it first), the latencies
//! along the longest chain, and the output transfer on an owned cycle; and, because the
//! issue slots are finite, the slot bound of `slot_bound` (ops that cannot start before a
//! cycle need whole bundles after it).

use super::{distinct, ii_step, is_preload, BoundPart, Resource};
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
            cycles: inputs.div_ceil(machine.input_bus) * pes,
        },
        BoundPart {
            resource: Resource::OutputBus,
            cycles: results.div_ceil(machine.output_bus) * pes,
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
    let step = ii_step(stage, machine);
    let ii = top.cycles.max(1).div_ceil(step) * step;

    let (node_height, input_height) = heights(stage, machine);
    let mut order = input_height.clone();
    order.sort_unstable_by(|a, b| b.cmp(a));
    let mut length = 0u32;
    for (k, h) in order.iter().enumerate() {
        length = length.max(pes * (k as u32 / machine.input_bus) + h);
    }
    length = length.max(slot_bound(stage, machine, &node_height));
    for (i, n) in stage.nodes.iter().enumerate() {
        let from_preloads = n.args[..n.op.arity()]
            .iter()
            .all(|a| matches!(a, Operand::Const(_) | Operand::Param { .. }));
        if from_preloads {
            length = length.max(node_height[i]);
        }
    }
    // The last cycle is an output transfer only when everything reaches an output (the
    // scalar IR's invariant); dead code or an unread input may end the fragment instead.
    let mut read = vec![false; stage.nodes.len()];
    for n in &stage.nodes {
        for a in &n.args[..n.op.arity()] {
            if let Operand::Node(j) = a {
                read[*j as usize] = true;
            }
        }
    }
    for o in stage.results.iter().flatten().flatten() {
        if let Operand::Node(j) = o {
            read[*j as usize] = true;
        }
    }
    let all_live = read.iter().all(|&r| r) && input_reads(stage).iter().all(|&m| m != 0);
    if results > 0 && all_live {
        let last_owned = (length.max(1) - 1).div_ceil(pes) * pes;
        let by_bus = pes * (results.div_ceil(machine.output_bus) - 1);
        length = last_owned.max(by_bus) + 1;
    }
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
            let first = list[0];
            let mut longest = 0;
            let mut next = 0;
            for i in first..stage.nodes.len() {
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

/// Orders of the inputs tried exhaustively by [`slot_bound`] (5! = 120).
const MAX_ORDERED_INPUTS: usize = 5;

/// A length bound from the issue slots.
///
/// Fix an order in which the inputs cross the bus. The input in position `j` starts its
/// transfer no earlier than owned cycle `PEs * floor(j / input_bus)` and lands one cycle
/// later, so with `e_i` the earliest start of node `i` by dependences and latencies from
/// those landings (0 for nodes of preloads only), node `i` issues at `e_i` or later.
/// Let `q_i` be node `i`'s height (its latency chain to an output plus the output
/// transfer): the fragment lasts at least `issue_i + q_i` cycles.
///
/// Claim: for every cycle `t` and height `q`, with `n` the number of nodes having
/// `e_i >= t` and `q_i >= q`, the length is at least `t + ceil(n / slots) - 1 + q`.
/// Proof: those `n` nodes all issue in cycles `>= t`, at most `slots` per cycle (a
/// fragment's own ops alone; other fragments only take more slots), so the last of them
/// issues at `t + ceil(n / slots) - 1` or later; it has height `>= q`, so the fragment
/// lasts until at least that cycle plus `q`.
///
/// A real schedule moves its inputs in some order; the bound for that order holds for it,
/// so the minimum over orders is a bound for every schedule. Beyond
/// [`MAX_ORDERED_INPUTS`] inputs the orders are not enumerated and every input is taken
/// to land at cycle 1, which weakens the bound but keeps it valid.
pub(crate) fn slot_bound(stage: &ScalarStage, machine: &Machine, height: &[u32]) -> u32 {
    let k = stage.inputs.len();
    if stage.nodes.is_empty() {
        return 0;
    }
    let bus = machine.input_bus as usize;
    let pes = machine.processing_elements;
    let mut order: Vec<usize> = (0..k).collect();
    if k > MAX_ORDERED_INPUTS {
        return bound_for(stage, machine, height, &vec![1; k]);
    }
    let mut best = u32::MAX;
    loop {
        let mut land = vec![0u32; k];
        for (pos, &i) in order.iter().enumerate() {
            land[i] = pes * (pos / bus) as u32 + 1;
        }
        best = best.min(bound_for(stage, machine, height, &land));
        if !next_permutation(&mut order) {
            break;
        }
    }
    best
}

/// The slot bound for one set of input landing cycles (see [`slot_bound`]).
fn bound_for(stage: &ScalarStage, machine: &Machine, height: &[u32], land: &[u32]) -> u32 {
    let mut earliest: Vec<u32> = Vec::with_capacity(stage.nodes.len());
    for n in &stage.nodes {
        let e = n.args[..n.op.arity()]
            .iter()
            .map(|a| match *a {
                Operand::Node(j) => {
                    earliest[j as usize] + machine.latency(stage.nodes[j as usize].op)
                }
                Operand::Input { input, .. } => land[input as usize],
                _ => 0,
            })
            .max()
            .unwrap_or(0);
        earliest.push(e);
    }
    let top_q = height.iter().copied().max().unwrap_or(0) as usize;
    let mut by_start: Vec<usize> = (0..stage.nodes.len()).collect();
    by_start.sort_unstable_by_key(|&i| std::cmp::Reverse(earliest[i]));
    // count[q]: nodes so far (all with e >= t) of height exactly q.
    let mut count = vec![0u32; top_q + 1];
    let slots = machine.issue_slots;
    let mut best = 0u32;
    let mut k = 0;
    while k < by_start.len() {
        let t = earliest[by_start[k]];
        while k < by_start.len() && earliest[by_start[k]] == t {
            count[height[by_start[k]] as usize] += 1;
            k += 1;
        }
        let mut n = 0u32;
        for q in (1..=top_q).rev() {
            n += count[q];
            if n > 0 {
                best = best.max(t + n.div_ceil(slots) - 1 + q as u32);
            }
        }
    }
    best
}

/// The next permutation in lexicographic order; false after the last.
fn next_permutation(v: &mut [usize]) -> bool {
    let Some(i) = (1..v.len()).rev().find(|&i| v[i - 1] < v[i]) else {
        return false;
    };
    let j = (i..v.len()).rev().find(|&j| v[j] > v[i - 1]).unwrap_or(i);
    v.swap(i - 1, j);
    v[i..].reverse();
    true
}
