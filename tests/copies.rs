//! Schedules with copies (scheduled `mov`s, duplicated preloads) run on the VM exactly
//! like the naive interpreter: the corpus on machines where bank clashes and long
//! lifetimes make the scheduler add them.

mod support;

use support::{assert_vm_matches_naive, corpus, Rng};
use texshade::compiler::machine::Machine;
use texshade::compiler::sched::Origin;
use texshade::compiler::{compile, CompileError};

/// Compile the corpus on `machine`, run every compiled shader on the VM against the
/// interpreter; returns how many schedules contain copies.
fn check(machine: &Machine) -> usize {
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    let mut with_copies = 0;
    for (name, program) in corpus() {
        let compiled = match compile(&program, machine) {
            Ok(c) => c,
            Err(CompileError::Schedule { .. }) => continue,
            Err(e) => panic!("{name} on {}: {e}", machine.name),
        };
        let copies = compiled
            .schedules
            .iter()
            .flat_map(|s| s.bundles.iter().flat_map(|b| &b.ops))
            .filter(|o| o.origin == Origin::Copy)
            .count();
        let dups = compiled.schedules.iter().any(|s| {
            s.preloads
                .iter()
                .enumerate()
                .any(|(i, p)| s.preloads[..i].iter().any(|q| q.value == p.value))
        });
        if copies > 0 || dups {
            with_copies += 1;
        }
        let label = format!("{name} on {}", machine.name);
        assert_vm_matches_naive(&label, &program, &compiled.bytecode, &mut rng, 16);
    }
    with_copies
}

#[test]
fn four_banks_with_copies_match_the_interpreter() {
    let m = Machine::from_toml("name = \"4-bank\"\nregister_banks = 4\nregisters_per_bank = 16")
        .unwrap();
    assert!(check(&m) > 0, "no schedule on 4 banks used a copy");
}

#[test]
fn default_machine_with_copies_matches_the_interpreter() {
    // stress-chain's input outlives II: its lifetime is split by copies.
    assert!(check(&Machine::default()) > 0);
}
