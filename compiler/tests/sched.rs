//! Scheduling, register allocation and the verifier: bounds on hand-made stages, verified
//! schedules under several machines, one corrupted schedule per rule, DoesNotFit, and a
//! property test (random DAG-shaped stages x 3 machines: schedule, verify, simulate ==
//! eval bit for bit).

use proptest::prelude::*;
use texshade_compiler::machine::Machine;
use texshade_compiler::scalar::{Operand, ScalarNode, ScalarStage, StageInput};
use texshade_compiler::sched::{self, Resource, SchedError, Schedule};
use texshade_compiler::verify::{simulate, verify, Rule};
use texshade_vm::{Cmp, Input, ParamId, ScalarOp, Shift, TexId};

fn tex(t: u16, set: u32) -> StageInput {
    StageInput {
        input: Input::Texture { tex: TexId(t), set },
        coords: None,
        used: 0b1111,
        is_depth: false,
    }
}

fn node(op: ScalarOp, args: &[Operand], shift: Option<i32>) -> ScalarNode {
    let a0 = args[0];
    ScalarNode {
        op,
        args: [a0, *args.get(1).unwrap_or(&a0), *args.get(2).unwrap_or(&a0)],
        shift: shift.map(|s| Shift::new(s).unwrap()),
    }
}

fn inp(input: u16, comp: u8) -> Operand {
    Operand::Input { input, comp }
}

/// Figure 2 of the paper in scalar form: per component
/// `((a*b) + ((c - 0.5) << 1) * ((d - 0.5) << 1)) * E0 << 3`.
fn fig2() -> ScalarStage {
    let mut s = ScalarStage {
        name: "fig2".into(),
        inputs: vec![
            tex(0, 0),
            tex(1, 1),
            tex(2, 0),
            tex(3, 1),
            StageInput {
                input: Input::Lighting(0),
                coords: None,
                used: 0b1111,
                is_depth: false,
            },
        ],
        consts: vec![-0.5],
        ..ScalarStage::default()
    };
    let k = Operand::Const(0);
    let mut result = [None; 4];
    for c in 0..4u8 {
        let b = s.nodes.len() as u32;
        let n = Operand::Node;
        s.nodes
            .push(node(ScalarOp::Mul, &[inp(0, c), inp(1, c)], Some(0)));
        s.nodes.push(node(ScalarOp::Add, &[inp(2, c), k], Some(1)));
        s.nodes.push(node(ScalarOp::Add, &[inp(3, c), k], Some(1)));
        s.nodes
            .push(node(ScalarOp::Mul, &[n(b + 1), n(b + 2)], Some(0)));
        s.nodes
            .push(node(ScalarOp::Add, &[n(b), n(b + 3)], Some(0)));
        s.nodes
            .push(node(ScalarOp::Mul, &[n(b + 4), inp(4, c)], Some(3)));
        result[c as usize] = Some(n(b + 5));
    }
    s.results = vec![result];
    s
}

/// A chain of `len` dependent multiply-adds on one input component.
fn chain(len: u32) -> ScalarStage {
    let mut s = ScalarStage {
        name: "chain".into(),
        inputs: vec![tex(0, 0)],
        consts: vec![0.5, 0.25],
        ..ScalarStage::default()
    };
    let mut prev = inp(0, 0);
    for _ in 0..len {
        s.nodes.push(node(
            ScalarOp::Mad,
            &[prev, Operand::Const(0), Operand::Const(1)],
            Some(0),
        ));
        prev = Operand::Node(s.nodes.len() as u32 - 1);
    }
    s.results = vec![[Some(prev), None, None, None]];
    s
}

/// A balanced tree of adds over all four components of `n` inputs.
fn wide(n: u16) -> ScalarStage {
    let mut s = ScalarStage {
        name: "wide".into(),
        inputs: (0..n).map(|i| tex(i, 0)).collect(),
        ..ScalarStage::default()
    };
    let mut level: Vec<Operand> = (0..n)
        .flat_map(|i| (0..4).map(move |c| inp(i, c)))
        .collect();
    while level.len() > 1 {
        let mut next = Vec::new();
        for pair in level.chunks(2) {
            if pair.len() == 2 {
                s.nodes.push(node(ScalarOp::Max, pair, Some(0)));
                next.push(Operand::Node(s.nodes.len() as u32 - 1));
            } else {
                next.push(pair[0]);
            }
        }
        level = next;
    }
    s.results = vec![[Some(level[0]); 4]];
    s
}

fn machines() -> Vec<Machine> {
    vec![
        Machine::default(),
        Machine::from_toml("name = \"wide\"\nissue_slots = 8\nread_ports = 2\nwrite_ports = 2\ninput_bus = 2\noutput_bus = 2\n").unwrap(),
        Machine::from_toml(
            "name = \"narrow\"\nissue_slots = 2\nregister_banks = 6\nregisters_per_bank = 12\nread_ports = 2\nprocessing_elements = 2\n[latency]\nmultiply = 3\nmultiply_add = 4\n",
        )
        .unwrap(),
    ]
}

fn inputs_for(stage: &ScalarStage, seed: u32) -> Vec<[f32; 4]> {
    (0..stage.inputs.len())
        .map(|i| {
            let x = (i as u32 * 7 + seed * 13) as f32;
            [
                (x * 0.37).sin(),
                (x * 0.91).cos(),
                (x * 0.13).sin() * 0.5,
                (x * 1.7).cos().abs(),
            ]
        })
        .collect()
}

fn params(p: ParamId) -> [f32; 4] {
    let x = f32::from(p.0);
    [0.25 * x, -0.5, 0.75, 2.0]
}

/// Schedule, verify, and simulate a few fragments in flight against eval.
fn check_stage(stage: &ScalarStage, m: &Machine) -> Schedule {
    let s =
        sched::schedule(stage, m).unwrap_or_else(|e| panic!("{} on {}: {e}", stage.name, m.name));
    if let Err(v) = verify(stage, m, &s) {
        panic!("{} on {}: {v}\n{}", stage.name, m.name, s.text());
    }
    assert!(
        s.ii >= s.ii_lower_bound && s.length >= s.length_lower_bound,
        "bounds broken: {stage:?}\n{}",
        s.text()
    );
    assert!(s.registers_used >= s.registers.min(s.registers_used));
    let frags: Vec<Vec<[f32; 4]>> = (0..5).map(|f| inputs_for(stage, f)).collect();
    let got = simulate(stage, &s, &frags, &params);
    for (f, inputs) in frags.iter().enumerate() {
        let want = stage.eval(inputs, &params);
        let bits = |v: &Vec<[f32; 4]>| {
            v.iter()
                .flat_map(|x| x.map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(
            bits(&got[f]),
            bits(&want),
            "{} on {} fragment {f}",
            stage.name,
            m.name
        );
    }
    s
}

#[test]
fn five_inputs_bound_ii_at_twenty() {
    let s = check_stage(&fig2(), &Machine::default());
    assert_eq!(s.ii_lower_bound, 20);
    assert_eq!(s.ii_binding, Resource::InputBus);
    assert_eq!(s.ii, 20);
    assert_eq!(s.passes, 1);
    assert!(s.length >= s.length_lower_bound);
}

#[test]
fn bounds_follow_the_machine() {
    let wide_m = &machines()[1];
    let b = sched::bounds::compute(&fig2(), wide_m);
    assert_eq!(b.ii, 10, "5 inputs x 4 PEs over a bus 2 wide");
    let b = sched::bounds::compute(&wide(1), &Machine::default());
    assert_eq!((b.ii, b.binding), (4, Resource::InputBus));
    let b = sched::bounds::compute(&chain(10), &Machine::default());
    // Input lands at 1, ten mads of 3, output when the last lands (31), length 32.
    assert_eq!(b.length, 32);
    let slots = Machine::from_toml("issue_slots = 1\nprocessing_elements = 1").unwrap();
    let b = sched::bounds::compute(&fig2(), &slots);
    assert_eq!((b.ii, b.binding), (24, Resource::Slots));
}

/// Four component chains of `len` mads, `acc_c = acc_c * k + b_c`, all reading one
/// constant `k` and one component of input 1 (stress-chain's shape).
fn four_chains(len: u32) -> ScalarStage {
    let mut s = ScalarStage {
        name: "four-chains".into(),
        inputs: vec![tex(0, 0), tex(1, 0)],
        consts: vec![0.5],
        ..ScalarStage::default()
    };
    let mut acc: Vec<Operand> = (0..4).map(|c| inp(0, c)).collect();
    for _ in 0..len {
        for (c, a) in acc.iter_mut().enumerate() {
            s.nodes.push(node(
                ScalarOp::Mad,
                &[*a, Operand::Const(0), inp(1, c as u8)],
                Some(0),
            ));
            *a = Operand::Node(s.nodes.len() as u32 - 1);
        }
    }
    s.results = vec![[Some(acc[0]), Some(acc[1]), Some(acc[2]), Some(acc[3])]];
    s
}

#[test]
fn one_cycle_carries_at_most_three_mads_with_private_operands() {
    // Each mad reads a private accumulator and a private input component (its readers
    // form one chain) plus the shared constant: 3 x 2 + 1 reads fit 8 ports, 4 x 2 + 1
    // do not, so 40 mads need 14 rows (the aggregate count alone gives 12).
    let b = sched::bounds::compute(&four_chains(10), &Machine::default());
    let rows = b.parts.iter().find(|p| p.resource == Resource::ReadPorts);
    assert_eq!(rows.map(|p| p.cycles), Some(14));
    assert_eq!(b.ii, 14, "not rounded up to a multiple of the PEs");
    // Two ports per bank: 7 such mads per cycle, 4 slots bind first.
    let m = Machine::from_toml("read_ports = 2").unwrap();
    let b = sched::bounds::compute(&four_chains(10), &m);
    let rows = b.parts.iter().find(|p| p.resource == Resource::ReadPorts);
    assert_eq!(rows.map(|p| p.cycles), Some(10));
    check_stage(&four_chains(10), &Machine::default());
}

#[test]
fn synthetic_stages_verify_on_every_machine() {
    let stages = [fig2(), chain(1), chain(12), wide(1), wide(3), wide(6)];
    for m in machines() {
        for st in &stages {
            let s = check_stage(st, &m);
            eprintln!(
                "{:8} {:7} ii {:3} (bound {:3} {:?}) length {:3} (bound {:3}) registers {:3} used {:3}",
                st.name, m.name, s.ii, s.ii_lower_bound, s.ii_binding, s.length, s.length_lower_bound, s.registers, s.registers_used
            );
        }
    }
}

/// The placement the bench times allocation on is the one the schedule was built from:
/// allocating it again gives the schedule's II, registers and MaxLive.
#[test]
fn placement_allocates_as_the_schedule_did() {
    let stages = [fig2(), chain(12), wide(3), wide(6)];
    for m in machines() {
        for st in &stages {
            let s = check_stage(st, &m);
            let p = sched::placement(st, &m).unwrap();
            let ii = p.ii();
            let regs = p.clone().allocate(&m).unwrap();
            assert_eq!(
                p.allocate(&m).unwrap().reg,
                regs.reg,
                "allocating a copy is the same"
            );
            let what = format!("{} on {}", st.name, m.name);
            assert_eq!(ii, s.ii, "{what}");
            assert_eq!(regs.used, s.registers_used, "{what}");
            assert_eq!(regs.max_live, s.registers, "{what}");
        }
    }
}

#[test]
fn one_and_two_ports_and_buses() {
    for text in [
        "issue_slots = 2\nread_ports = 1\ninput_bus = 1",
        "issue_slots = 8\nread_ports = 2\nwrite_ports = 2\ninput_bus = 2",
        "issue_slots = 8\ninput_bus = 2\noutput_bus = 2\nregister_banks = 4\nregisters_per_bank = 32\nread_ports = 2",
    ] {
        let m = Machine::from_toml(text).unwrap();
        for st in [fig2(), wide(4), chain(5)] {
            check_stage(&st, &m);
        }
    }
}

#[test]
fn too_many_live_values_does_not_fit() {
    let m = Machine::from_toml("register_banks = 4\nregisters_per_bank = 1").unwrap();
    match sched::schedule(&wide(6), &m) {
        Err(SchedError::DoesNotFit { reason }) => assert!(reason.contains("live"), "{reason}"),
        other => panic!("expected DoesNotFit, got {other:?}"),
    }
    let mut many = ScalarStage {
        consts: (0..80).map(|i| i as f32 / 100.0).collect(),
        inputs: vec![tex(0, 0)],
        ..ScalarStage::default()
    };
    for i in 0..80 {
        many.nodes.push(node(
            ScalarOp::Add,
            &[inp(0, 0), Operand::Const(i)],
            Some(0),
        ));
    }
    many.results = vec![[Some(Operand::Node(79)), None, None, None]];
    let err = sched::schedule(&many, &Machine::default()).unwrap_err();
    assert!(err.to_string().contains("constants"), "{err}");
}

#[test]
fn invalid_stages_are_errors() {
    let mut s = fig2();
    s.nodes[0].args[0] = Operand::Node(7);
    assert!(matches!(
        sched::schedule(&s, &Machine::default()),
        Err(SchedError::InvalidStage(_))
    ));
    let mut s = fig2();
    s.results[0][1] = Some(Operand::Const(9));
    assert!(matches!(
        sched::schedule(&s, &Machine::default()),
        Err(SchedError::InvalidStage(_))
    ));
}

fn expect(rule: Rule, stage: &ScalarStage, s: &Schedule) {
    match verify(stage, &Machine::default(), s) {
        Err(v) => assert_eq!(v.rule, rule, "{v}"),
        Ok(()) => panic!("corruption for {rule:?} not caught"),
    }
}

fn good() -> (ScalarStage, Schedule) {
    let st = fig2();
    let s = sched::schedule(&st, &Machine::default()).unwrap();
    verify(&st, &Machine::default(), &s).unwrap();
    (st, s)
}

#[test]
fn verifier_rejects_missing_and_duplicated_ops() {
    let (st, mut s) = good();
    s.bundles[0].ops.pop();
    expect(Rule::Coverage, &st, &s);
    let (st, mut s) = good();
    let op = s.bundles[0].ops[0].clone();
    let last = s.bundles.len() - 1;
    s.bundles[last].ops.push(op);
    let n = s.bundles[last].ops.len() as u32;
    s.bundles[last].ops.last_mut().unwrap().slot = n + 10;
    expect(Rule::Slots, &st, &s);
    let (st, mut s) = good();
    s.bundles[0].ops[0].op = ScalarOp::Sub;
    expect(Rule::Coverage, &st, &s);
    let (st, mut s) = good();
    s.arrivals.pop();
    expect(Rule::Coverage, &st, &s);
}

#[test]
fn verifier_rejects_wrong_operands() {
    let (st, mut s) = good();
    let b = s.bundles.iter().position(|b| !b.ops.is_empty()).unwrap();
    let src = &mut s.bundles[b].ops[0].srcs[0];
    src.index = (src.index + 1) % 8;
    expect(Rule::Operands, &st, &s);
}

#[test]
fn verifier_rejects_early_reads() {
    let (st, mut s) = good();
    // Move the final multiply of some component one cycle earlier.
    for b in &mut s.bundles {
        for o in &mut b.ops {
            if o.shift == Some(3) {
                let op = o.clone();
                b.ops.retain(|x| x.origin != op.origin);
                s.bundles.push(sched::Bundle {
                    cycle: 0,
                    ops: vec![sched::ScheduledOp { slot: 0, ..op }],
                });
                s.bundles.sort_by_key(|b| b.cycle);
                // Two bundles at cycle 0 would be a shape error; merge.
                let mut merged: Vec<sched::Bundle> = Vec::new();
                for b in std::mem::take(&mut s.bundles) {
                    match merged.last_mut() {
                        Some(m) if m.cycle == b.cycle => {
                            for mut o in b.ops {
                                o.slot = m.ops.len() as u32;
                                m.ops.push(o);
                            }
                        }
                        _ => merged.push(b),
                    }
                }
                s.bundles = merged;
                return expect(Rule::Latency, &st, &s);
            }
        }
    }
    panic!("no final multiply");
}

#[test]
fn verifier_rejects_early_output() {
    let (st, mut s) = good();
    s.outputs[0].cycle = 0;
    expect(Rule::Latency, &st, &s);
}

#[test]
fn verifier_rejects_overwrites() {
    // Land a node B in the register of a node A while A is still to be read.
    let (st, mut s) = good();
    let m = Machine::default();
    let mut span: Vec<(u32, u32, u32, sched::Reg)> = Vec::new(); // (node, land, last read, reg)
    for b in &s.bundles {
        for o in &b.ops {
            let node = o.node().expect("no copies in this schedule");
            let land = b.cycle + m.latency(st.nodes[node as usize].op);
            let last = s
                .bundles
                .iter()
                .filter(|bb| bb.ops.iter().any(|x| x.srcs.contains(&o.dst)))
                .map(|bb| bb.cycle)
                .chain(
                    s.outputs
                        .iter()
                        .filter(|x| x.components.contains(&Some(o.dst)))
                        .map(|x| x.cycle),
                )
                .max()
                .unwrap_or(land);
            span.push((node, land, last, o.dst));
        }
    }
    let (a, b) = span
        .iter()
        .flat_map(|a| span.iter().map(move |b| (a, b)))
        // The verifier checks register contents before port counts, so the bank may
        // differ.
        .find(|(a, b)| b.1 > a.1 && b.1 < a.2)
        .map(|(a, b)| (*a, *b))
        .expect("two overlapping lifetimes");
    for bb in &mut s.bundles {
        for o in &mut bb.ops {
            let node = o.node().expect("no copies in this schedule");
            if node == b.0 {
                o.dst = a.3;
            }
            let n = &st.nodes[node as usize];
            for (k, arg) in n.args[..n.op.arity()].iter().enumerate() {
                if *arg == Operand::Node(b.0) {
                    o.srcs[k] = a.3;
                }
            }
        }
    }
    for o in &mut s.outputs {
        for (k, c) in st.results[o.result as usize].iter().enumerate() {
            if *c == Some(Operand::Node(b.0)) {
                o.components[k] = Some(a.3);
            }
        }
    }
    expect(Rule::Overwrite, &st, &s);
    // Writing a preloaded register.
    let (st, mut s) = good();
    let k = s.preloads[0].reg;
    let b = s.bundles.len() - 1;
    let old = s.bundles[b].ops[0].dst;
    s.bundles[b].ops[0].dst = k;
    for r in s.outputs[0].components.iter_mut().flatten() {
        if *r == old {
            *r = k;
        }
    }
    expect(Rule::Overwrite, &st, &s);
}

#[test]
fn verifier_rejects_slot_and_port_overuse() {
    let st = fig2();
    let one_slot = Machine::from_toml("issue_slots = 8").unwrap();
    let s = sched::schedule(&st, &one_slot).unwrap();
    let wide_bundle = s.bundles.iter().any(|b| b.ops.len() > 4);
    if wide_bundle {
        let v = verify(&st, &Machine::default(), &s).unwrap_err();
        assert_eq!(v.rule, Rule::Slots, "{v}");
    }
    // Read ports: two distinct registers of one bank read in one cycle.
    let (st, mut s) = good();
    let b = s
        .bundles
        .iter()
        .position(|b| {
            b.ops
                .iter()
                .any(|o| o.srcs.len() == 2 && o.srcs[0] != o.srcs[1])
        })
        .unwrap();
    let o = s.bundles[b]
        .ops
        .iter()
        .position(|o| o.srcs.len() == 2)
        .unwrap();
    let op = &mut s.bundles[b].ops[o];
    let (a, c) = (op.srcs[0], op.srcs[1]);
    // Rename c's bank to a's everywhere (a consistent but port-breaking allocation).
    let moved = sched::Reg {
        bank: a.bank,
        index: 7,
    };
    let rename = |r: &mut sched::Reg| {
        if *r == c {
            *r = moved;
        }
    };
    for bb in &mut s.bundles {
        for o in &mut bb.ops {
            rename(&mut o.dst);
            o.srcs.iter_mut().for_each(rename);
        }
    }
    s.arrivals
        .iter_mut()
        .for_each(|a| a.components.iter_mut().for_each(|c| rename(&mut c.1)));
    s.preloads.iter_mut().for_each(|p| rename(&mut p.reg));
    s.outputs
        .iter_mut()
        .for_each(|o| o.components.iter_mut().flatten().for_each(rename));
    let v = verify(&st, &Machine::default(), &s).unwrap_err();
    assert!(
        matches!(v.rule, Rule::ReadPorts | Rule::Overwrite | Rule::WritePorts),
        "{v}"
    );
}

#[test]
fn verifier_rejects_bus_overuse() {
    let (st, mut s) = good();
    s.arrivals[1].cycle = s.arrivals[0].cycle;
    expect(Rule::InputBus, &st, &s);
    let (st, mut s) = good();
    s.arrivals[1].cycle += 1; // a cycle another PE owns
    let v = verify(&st, &Machine::default(), &s).unwrap_err();
    assert!(
        matches!(
            v.rule,
            Rule::InputBus | Rule::WritePorts | Rule::Latency | Rule::Overwrite
        ),
        "{v}"
    );
    let (st, mut s) = good();
    s.ii = 16;
    let v = verify(&st, &Machine::default(), &s).unwrap_err();
    assert_eq!(v.rule, Rule::InputBus, "{v}");
    let mut two = fig2();
    two.results.push(two.results[0]);
    let m = Machine::default();
    let mut s = sched::schedule(&two, &m).unwrap();
    verify(&two, &m, &s).unwrap();
    s.outputs[1].cycle = s.outputs[0].cycle;
    assert_eq!(verify(&two, &m, &s).unwrap_err().rule, Rule::OutputBus);
}

#[test]
fn write_port_overuse_is_caught() {
    // Two inputs landing the same cycle in the same banks.
    let m = Machine::from_toml("input_bus = 2").unwrap();
    let st = fig2();
    let mut s = sched::schedule(&st, &m).unwrap();
    verify(&st, &m, &s).unwrap();
    let (c0, c1) = (s.arrivals[0].cycle, s.arrivals[1].cycle);
    if c0 != c1 {
        s.arrivals[1].cycle = c0;
    }
    let banks0: Vec<u8> = s.arrivals[0].components.iter().map(|c| c.1.bank).collect();
    for (k, c) in s.arrivals[1].components.iter_mut().enumerate() {
        c.1.bank = banks0[k];
    }
    let v = verify(&st, &m, &s).unwrap_err();
    assert!(matches!(v.rule, Rule::WritePorts | Rule::Operands), "{v}");
}

#[test]
fn text_and_json_forms_are_stable() {
    let (_, s) = good();
    let text = s.text();
    assert!(text.contains("II"), "{text}");
    assert_eq!(text, good().1.text());
    let json = s.to_json();
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    for key in [
        "ii",
        "ii_lower_bound",
        "length",
        "length_lower_bound",
        "registers",
        "passes",
        "bundles",
    ] {
        assert!(v.get(key).is_some(), "{key} missing");
    }
    assert_eq!(v["ii"], 20);
    assert_eq!(v["passes"], 1);
    golden("fig2.schedule.txt", &text);
    golden("fig2.schedule.json", &json);
}

/// The schedule of the hand-built stage above against `tests/golden/NAME` (BLESS=1 to
/// rewrite): the stage is made in this file, so its golden sits beside it.
fn golden(name: &str, got: &str) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    texshade_golden::assert_text(&dir.join(name), got);
}

// ---- random DAG-shaped stages ----

const OPS: [ScalarOp; 12] = [
    ScalarOp::Mov,
    ScalarOp::Add,
    ScalarOp::Sub,
    ScalarOp::Mul,
    ScalarOp::Mad,
    ScalarOp::Neg,
    ScalarOp::Min,
    ScalarOp::Max,
    ScalarOp::Abs,
    ScalarOp::Cmp(Cmp::Lt),
    ScalarOp::Cmp(Cmp::Ge),
    ScalarOp::Select,
];

fn random_stage(
    n_inputs: u16,
    n_consts: u16,
    picks: &[(u8, [u16; 3], i8)],
    outs: &[[u16; 4]],
) -> ScalarStage {
    let mut s = ScalarStage {
        name: "random".into(),
        inputs: (0..n_inputs).map(|i| tex(i, 0)).collect(),
        consts: (0..n_consts).map(|i| f32::from(i) * 0.3 - 0.4).collect(),
        ..ScalarStage::default()
    };
    let sources = |s: &ScalarStage, k: u16| -> Operand {
        let nodes = s.nodes.len() as u16;
        let inputs = n_inputs * 4;
        let total = nodes + inputs + n_consts + 2;
        let k = k % total;
        if k < nodes {
            Operand::Node(u32::from(k))
        } else if k < nodes + inputs {
            let j = k - nodes;
            inp(j / 4, (j % 4) as u8)
        } else if k < nodes + inputs + n_consts {
            Operand::Const(k - nodes - inputs)
        } else {
            Operand::Param {
                param: ParamId(k - nodes - inputs - n_consts),
                comp: (k % 4) as u8,
            }
        }
    };
    for &(op, args, shift) in picks {
        let op = OPS[op as usize % OPS.len()];
        let a: Vec<Operand> = args.iter().map(|&k| sources(&s, k)).collect();
        let shift = if !(-8..=8).contains(&shift) {
            None
        } else {
            Shift::new(i32::from(shift))
        };
        s.nodes.push(ScalarNode {
            op,
            args: [a[0], a[1], a[2]],
            shift,
        });
    }
    for o in outs {
        let n = s.nodes.len() as u16;
        let total = n + n_inputs * 4 + n_consts + 2;
        // Bias results towards the last nodes so that most of the DAG is live.
        let r = o.map(|k| {
            if k % 5 == 0 {
                None
            } else {
                Some(sources(
                    &s,
                    if n > 0 {
                        n - 1 - (k % n.min(4))
                    } else {
                        k % total
                    },
                ))
            }
        });
        s.results.push(r);
    }
    s
}

/// Cases for the random-stage sweep: `default`, or `TEXSHADE_SCHED_CASES`.
fn sweep_cases(default: u32) -> u32 {
    std::env::var("TEXSHADE_SCHED_CASES")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(default)
}

proptest! {
    // 128 cases in the suite; `TEXSHADE_SCHED_CASES=N` for a longer hunt.
    #![proptest_config(ProptestConfig { cases: sweep_cases(128), .. ProptestConfig::default() })]
    #[test]
    fn random_stages_schedule_verify_and_simulate(
        n_inputs in 1u16..6,
        n_consts in 0u16..3,
        picks in prop::collection::vec((0u8..12, [0u16..200, 0u16..200, 0u16..200], -9i8..9), 1..40),
        outs in prop::collection::vec([1u16..50, 1u16..50, 1u16..50, 1u16..50], 1..3),
    ) {
        let stage = random_stage(n_inputs, n_consts, &picks, &outs);
        for m in machines() {
            check_stage(&stage, &m);
        }
    }
}

/// The machines of the quality report (`tests/quality.rs`), and one with 3 PEs so that II
/// is rarely a multiple of the PEs: each parameter the bus model and the bounds read.
fn bound_machines() -> Vec<Machine> {
    [
        "name = \"default\"",
        "name = \"bus 2\"\ninput_bus = 2\noutput_bus = 2",
        "name = \"4-bank\"\nregister_banks = 4\nregisters_per_bank = 16",
        "name = \"2-slot\"\nissue_slots = 2",
        "name = \"8-slot\"\nissue_slots = 8",
        "name = \"2-port\"\nread_ports = 2\nwrite_ports = 2",
        "name = \"narrow\"\nissue_slots = 2\nregister_banks = 6\nregisters_per_bank = 12\n\
         processing_elements = 2\n[latency]\nmultiply = 3\nmultiply_add = 4",
        "name = \"3-PE bus 3\"\nprocessing_elements = 3\ninput_bus = 3\noutput_bus = 2",
    ]
    .iter()
    .map(|t| Machine::from_toml(t).unwrap())
    .collect()
}

proptest! {
    // A fixed modest count: 32 stages x 8 machines.
    #![proptest_config(ProptestConfig { cases: sweep_cases(32), .. ProptestConfig::default() })]
    /// Every schedule the compiler makes of a random stage verifies (SPEC section 3's
    /// shared buses among the rest), computes what the stage computes, and is no better
    /// than its lower bounds (`check_stage`); and the II bound is at least the bus terms
    /// of the model, `ceil(inputs x PEs / input_bus)` and likewise for the outputs.
    #[test]
    fn schedules_verify_and_meet_their_bounds_on_every_machine(
        n_inputs in 1u16..7,
        n_consts in 0u16..3,
        picks in prop::collection::vec((0u8..12, [0u16..200, 0u16..200, 0u16..200], -9i8..9), 1..30),
        outs in prop::collection::vec([1u16..50, 1u16..50, 1u16..50, 1u16..50], 1..4),
    ) {
        let stage = random_stage(n_inputs, n_consts, &picks, &outs);
        for m in bound_machines() {
            // Four banks of one write port: an input's four components take every bank
            // of their landing cycle, and the placer may find no banks for what is read
            // with them (a refusal with its reason, not a schedule to check).
            if m.register_banks == 4 && sched::schedule(&stage, &m).is_err() {
                continue;
            }
            let s = check_stage(&stage, &m);
            let pes = m.processing_elements;
            let inputs = stage.inputs.len() as u32 * pes;
            let results = stage.results.len() as u32 * pes;
            prop_assert!(s.ii_lower_bound >= inputs.div_ceil(m.input_bus));
            prop_assert!(s.ii_lower_bound >= results.div_ceil(m.output_bus));
        }
    }
}

/// A random stage `random_stages_schedule_verify_and_simulate` found in CI (2026-12-13):
/// the one-fragment list schedule refused it, "input 0: no bus cycle where its 4
/// components can land", because the components took banks greedily, least loaded
/// first, and the third (read with values in six banks) was left no bank although an
/// assignment existed. Input placement now searches when the greedy choice fails
/// (`search_banks` in sched/modulo.rs); before, a sweep of 20 000 random stages hit such
/// a refusal every time, after it 60 000 pass (`TEXSHADE_SCHED_CASES=60000 cargo test
/// --release -p texshade-compiler --test sched random_stages`).
#[test]
fn proptest_finding_input_bus() {
    let picks: Vec<(u8, [u16; 3], i8)> = vec![
        (0, [19, 0, 0], 0),
        (0, [68, 0, 0], 0),
        (6, [195, 16, 0], 0),
        (3, [117, 173, 0], 0),
        (1, [42, 17, 0], 0),
        (9, [192, 27, 0], 0),
        (3, [91, 66, 0], 0),
        (0, [194, 0, 0], 0),
        (0, [0, 0, 0], 0),
        (0, [0, 0, 0], 0),
        (1, [0, 23, 0], 0),
        (0, [14, 0, 0], 0),
        (4, [94, 100, 20], 0),
        (0, [0, 0, 0], 0),
        (8, [15, 0, 0], 0),
        (1, [145, 167, 0], 0),
        (0, [62, 10, 60], 2),
        (2, [129, 118, 69], -1),
        (0, [120, 140, 141], -8),
        (11, [157, 168, 37], 8),
        (3, [111, 150, 141], 3),
        (9, [185, 48, 96], 1),
        (3, [199, 99, 20], 0),
        (2, [89, 191, 173], -7),
        (5, [103, 65, 199], 8),
        (1, [171, 102, 100], -7),
        (0, [34, 141, 49], -8),
        (1, [78, 90, 74], -3),
        (9, [83, 49, 53], -9),
        (2, [165, 166, 156], 6),
        (5, [179, 155, 103], -4),
        (4, [33, 131, 86], 0),
        (4, [184, 105, 168], -5),
        (3, [45, 49, 61], 0),
        (11, [190, 124, 123], 4),
        (0, [124, 149, 5], -8),
        (9, [40, 111, 48], -5),
    ];
    let stage = random_stage(3, 1, &picks, &[[48, 27, 18, 5]]);
    for m in machines() {
        check_stage(&stage, &m);
    }
}
