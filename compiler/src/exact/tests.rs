//! Tiny hand-made stages whose optima are known by hand.

use std::time::Duration;

use texshade_vm::ScalarOp;

use super::search::colour_arcs;
use super::*;
use crate::scalar::fixtures::{inp, node, tex};
use crate::scalar::StageInput;

fn opts() -> Options {
    Options {
        time_limit: Duration::from_secs(5),
        use_heuristic: false,
        copies: false,
        first_ii: None,
    }
}

fn one_comp(t: u16) -> StageInput {
    StageInput {
        used: 0b0001,
        ..tex(t)
    }
}

/// `out.r = in0.r + c0`.
fn add_const() -> ScalarStage {
    ScalarStage {
        name: "add".into(),
        inputs: vec![one_comp(0)],
        consts: vec![0.5],
        nodes: vec![node(
            ScalarOp::Add,
            &[inp(0, 0), Operand::Const(0)],
            Some(0),
        )],
        results: vec![[Some(Operand::Node(0)), None, None, None]],
        ..ScalarStage::default()
    }
}

/// `out.r = in0.r * in1.r`.
fn mul2() -> ScalarStage {
    ScalarStage {
        name: "mul2".into(),
        inputs: vec![one_comp(0), one_comp(1)],
        nodes: vec![node(ScalarOp::Mul, &[inp(0, 0), inp(1, 0)], Some(0))],
        results: vec![[Some(Operand::Node(0)), None, None, None]],
        ..ScalarStage::default()
    }
}

fn machine(toml: &str) -> Machine {
    Machine::from_toml(toml).unwrap()
}

#[test]
fn one_input_one_add_is_the_bus_bound_and_the_path() {
    let e = solve(&add_const(), &Machine::default(), opts(), None).unwrap();
    // In at 0, lands 1; add at 1 lands 2; out at 2: length 3. One input and one result
    // each occupy 4 bus cycles: II 4.
    assert_eq!((e.report.ii, e.report.length), (4, 3));
    assert!(e.report.optimal(), "{:?}", e.report);
    assert_eq!(e.report.source, Found::Exact);
}

#[test]
fn two_inputs_on_one_bus_arrive_four_cycles_apart() {
    let e = solve(&mul2(), &Machine::default(), opts(), None).unwrap();
    // The second input at 4 lands 5; mul at 5 lands 7; out at 7.
    assert_eq!((e.report.ii, e.report.length), (8, 8));
    assert!(e.report.optimal());
    let wide = machine("input_bus = 2");
    let e = solve(&mul2(), &wide, opts(), None).unwrap();
    assert_eq!((e.report.ii, e.report.length), (4, 4));
    assert!(e.report.optimal());
}

#[test]
fn ii_need_not_be_a_multiple_of_the_pes() {
    // Two transfers of 4 bus cycles each on a bus of width 3: 8 / 3 -> II 3, with the
    // transfers one cycle apart (both at 0 would put 4 on one cycle); then the mul and
    // the output: length 5, which only the exhausted search shows (the bound says 4).
    let m = machine("input_bus = 3\noutput_bus = 2");
    let e = solve(&mul2(), &m, opts(), None).unwrap();
    assert_eq!((e.report.ii, e.report.length), (3, 5), "{:?}", e.report);
    assert!(e.report.optimal(), "{:?}", e.report);
    assert_eq!(e.report.length_resource_bound, 4);
    let arrivals: Vec<u32> = e.schedule.arrivals.iter().map(|a| a.cycle).collect();
    assert_eq!(
        arrivals.iter().max().unwrap() - arrivals.iter().min().unwrap(),
        1
    );
}

#[test]
fn a_stage_no_machine_can_read_is_an_error_not_a_panic() {
    // One bank with one read port: `mul in0.r, in0.g` must read two registers of it in
    // one cycle (and the components land together through one write port).
    let st = ScalarStage {
        name: "clash".into(),
        inputs: vec![StageInput {
            used: 0b0011,
            ..tex(0)
        }],
        nodes: vec![node(ScalarOp::Mul, &[inp(0, 0), inp(0, 1)], Some(0))],
        results: vec![[Some(Operand::Node(0)), None, None, None]],
        ..ScalarStage::default()
    };
    let m = machine("register_banks = 1");
    let o = Options {
        time_limit: Duration::from_millis(300),
        use_heuristic: false,
        copies: false,
        first_ii: None,
    };
    assert!(solve(&st, &m, o, None).is_err());
}

#[test]
fn the_same_constant_read_twice_in_a_cycle_costs_one_port() {
    // Four adds of one constant, one per component: at II 4 and length 4 (input at 0,
    // the four adds at 1, output at 2... 3 with the landing) the constant is read once
    // per cycle by all four, or from copies.
    let st = ScalarStage {
        name: "bias".into(),
        inputs: vec![tex(0)],
        consts: vec![0.25],
        nodes: (0..4)
            .map(|c| node(ScalarOp::Add, &[inp(0, c), Operand::Const(0)], Some(0)))
            .collect(),
        results: vec![[0, 1, 2, 3].map(|i| Some(Operand::Node(i)))],
        ..ScalarStage::default()
    };
    let e = solve(&st, &Machine::default(), opts(), None).unwrap();
    assert_eq!((e.report.ii, e.report.length), (4, 3));
    assert!(e.report.optimal());
}

#[test]
fn arcs_that_wrap_need_more_registers_than_maxlive() {
    // Three arcs of 2 cycles on a circle of 3: every cycle has 2 live, but each pair
    // overlaps.
    let arcs = [(0, 2), (1, 2), (2, 2)];
    let mut steps = 0;
    assert!(colour_arcs(&arcs, 3, 2, &mut steps).is_none());
    let c = colour_arcs(&arcs, 3, 3, &mut steps).unwrap();
    assert_eq!(c, vec![0, 1, 2]);
    // Without wrapping, first fit is enough.
    let c = colour_arcs(&[(0, 1), (1, 1), (0, 2)], 3, 2, &mut steps).unwrap();
    assert_eq!(c.len(), 3);
}

#[test]
fn the_heuristic_is_the_fallback_and_never_beaten_by_a_worse_search() {
    let st = crate::scalar::fixtures::blend();
    let m = Machine::default();
    let h = sched::schedule(&st, &m).unwrap();
    let o = Options {
        time_limit: Duration::from_secs(1),
        use_heuristic: true,
        copies: false,
        first_ii: None,
    };
    let e = solve(&st, &m, o, Some(&h)).unwrap();
    assert!((e.report.ii, e.report.length) <= (h.ii, h.length));
    assert_eq!(e.report.heuristic_ii, Some(h.ii));
}

/// `x` read along a chain `mul, mad, mad, mad` (latencies 2, 3, 3): it lives at least
/// 2 + 3 + 3 + 1 = 9 cycles in one register.
fn long_lived() -> ScalarStage {
    let x = inp(0, 0);
    let c = Operand::Const(0);
    ScalarStage {
        name: "long".into(),
        inputs: vec![one_comp(0)],
        consts: vec![0.5],
        nodes: vec![
            node(ScalarOp::Mul, &[x, c], Some(0)),
            node(ScalarOp::Mad, &[Operand::Node(0), c, x], Some(0)),
            node(ScalarOp::Mad, &[Operand::Node(1), c, x], Some(0)),
            node(ScalarOp::Mad, &[Operand::Node(2), c, x], Some(0)),
        ],
        results: vec![[Some(Operand::Node(3)), None, None, None]],
        ..ScalarStage::default()
    }
}

#[test]
fn copy_free_a_long_lifetime_raises_ii_and_copies_bring_it_down() {
    let st = long_lived();
    let m = Machine::default();
    let e = solve(&st, &m, opts(), None).unwrap();
    // Copy-free: II 9, the lifetime of `x`, proven by exhausting II 4..8.
    assert_eq!((e.report.ii, e.report.length), (9, 13), "{:?}", e.report);
    assert!(e.report.optimal(), "{:?}", e.report);
    let with = Options {
        copies: true,
        ..opts()
    };
    let e = solve(&st, &m, with, None).unwrap();
    // With copies: the bus bound, 4, and the same critical path.
    assert_eq!((e.report.ii, e.report.length), (4, 13), "{:?}", e.report);
    let copies = e
        .schedule
        .bundles
        .iter()
        .flat_map(|b| &b.ops)
        .filter(|o| o.origin == Origin::Copy)
        .count();
    assert!(copies >= 2, "{copies} copies");
}

#[test]
fn a_constant_result_and_an_empty_stage_do_not_panic() {
    let st = ScalarStage {
        name: "const".into(),
        consts: vec![0.5],
        results: vec![[Some(Operand::Const(0)), None, None, None]],
        ..ScalarStage::default()
    };
    let e = solve(&st, &Machine::default(), opts(), None).unwrap();
    // One output transfer of a preloaded register: 4 bus cycles, length 1.
    assert_eq!((e.report.ii, e.report.length), (4, 1));
    let empty = ScalarStage {
        name: "empty".into(),
        ..ScalarStage::default()
    };
    let o = Options {
        time_limit: Duration::from_millis(200),
        ..opts()
    };
    // Nothing to schedule: the empty schedule at II 1, which the verifier accepts.
    let e = solve(&empty, &Machine::default(), o, None).unwrap();
    assert_eq!((e.report.ii, e.report.length), (1, 0));
    assert!(e.report.optimal());
}

#[test]
fn register_cycles_bound_ii_for_every_schedule() {
    // `x` is held from its landing through the last mad: 1 + 2 + 3 + 3 - 1 + 1 = 9
    // cycles; every other value at least its landing cycle: 13 register cycles a
    // fragment. Four registers less the constant's leave 3 a cycle: II >= 5, above the
    // bus's 4 (and above the 5 values over 3 registers the bound counted before).
    let st = long_lived();
    let m = machine("register_banks = 4\nregisters_per_bank = 1");
    let p = Problem::new(&st, &m).unwrap();
    assert_eq!(p.min_cells, vec![1, 1, 1, 1, 9]);
    assert_eq!(p.ii_bound, 5);
    // Valid with copies too: the search that may copy finds nothing below it, and the
    // heuristic's schedule (copies and all), where it has one, is no better.
    let with = Options {
        copies: true,
        ..opts()
    };
    if let Ok(e) = solve(&st, &m, with, None) {
        assert!(e.report.ii >= 5, "{:?}", e.report);
    }
    if let Ok(h) = sched::schedule(&st, &m) {
        verify(&st, &m, &h).unwrap();
        assert!(h.ii >= 5, "heuristic II {}", h.ii);
    }
}

#[test]
fn the_pooled_machine_has_every_bank_in_one() {
    let m = machine("register_banks = 4\nregisters_per_bank = 16\nread_ports = 2");
    let r = relaxed(&m);
    assert_eq!(
        (
            r.register_banks,
            r.registers_per_bank,
            r.read_ports,
            r.write_ports
        ),
        (1, 64, 8, 4)
    );
    assert_eq!(
        (r.issue_slots, r.input_bus, r.processing_elements),
        (4, 1, 4)
    );
}
