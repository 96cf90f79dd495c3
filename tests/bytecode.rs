//! The bytecode format: encode/decode and disassemble/assemble round trips over the
//! corpus, and a loader that turns any corruption into an error, never a panic.

use std::path::Path;

use proptest::prelude::*;
use texshade::compiler::compile;
use texshade::compiler::front;
use texshade::compiler::machine::Machine;
use texshade::vm::bytecode::{decode, encode, text};
use texshade::vm::exec::Vm;
use texshade::vm::{ConstantInputs, Limits};

/// Compiled once per test binary: proptest cases reuse it.
fn corpus_bytecode() -> Vec<(String, Vec<u8>)> {
    static CORPUS: std::sync::OnceLock<Vec<(String, Vec<u8>)>> = std::sync::OnceLock::new();
    CORPUS.get_or_init(compile_corpus).clone()
}

fn compile_corpus() -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/shaders");
    let mut out = Vec::new();
    // The shaders, not the golden schedules beside them.
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            matches!(
                p.extension().and_then(|x| x.to_str()),
                Some("tsh" | "paper")
            )
        })
        .collect();
    paths.sort();
    for path in paths {
        let src = std::fs::read_to_string(&path).unwrap();
        let (program, _) = front::parse(&src, &Limits::default()).unwrap();
        if let Ok(c) = compile(&program, &Machine::default()) {
            out.push((path.display().to_string(), encode(&c.bytecode)));
        }
    }
    out
}

#[test]
fn corpus_round_trips_through_bytes_and_text() {
    let corpus = corpus_bytecode();
    assert!(corpus.len() >= 15);
    for (name, bytes) in corpus {
        let bc = decode(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(encode(&bc), bytes, "{name}");
        let asm = text::disassemble(&bc);
        let back = text::assemble(&asm).unwrap_or_else(|e| panic!("{name}: {e}\n{asm}"));
        assert_eq!(back, bc, "{name}");
        assert_eq!(text::disassemble(&back), asm, "{name}");
    }
}

#[test]
fn truncations_and_bad_headers_are_errors() {
    let (_, bytes) = corpus_bytecode().remove(0);
    for n in 0..bytes.len() {
        assert!(decode(&bytes[..n]).is_err(), "prefix of {n} bytes decoded");
    }
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert!(decode(&bad).unwrap_err().reason.contains("magic"));
    let mut bad = bytes.clone();
    bad[4] = 99;
    assert!(decode(&bad).unwrap_err().reason.contains("version"));
    let mut long = bytes.clone();
    long.push(0);
    assert!(decode(&long).unwrap_err().reason.contains("trailing"));
}

/// Whatever the decoder accepts has a text form the assembler reads back to the same
/// program: every single-bit flip of two corpus files, decoded, disassembled, assembled.
#[test]
fn every_decodable_bit_flip_round_trips_through_text() {
    let corpus = corpus_bytecode();
    let mut decoded = 0;
    for (name, bytes) in corpus.iter().take(2) {
        for bit in 0..bytes.len() * 8 {
            let mut b = bytes.clone();
            b[bit / 8] ^= 1 << (bit % 8);
            let Ok(bc) = decode(&b) else { continue };
            decoded += 1;
            let asm = text::disassemble(&bc);
            let back =
                text::assemble(&asm).unwrap_or_else(|e| panic!("{name}, bit {bit}: {e}\n{asm}"));
            assert_eq!(back, bc, "{name}, bit {bit}");
        }
    }
    assert!(
        decoded > 0,
        "some flips decode (an op's register, a constant)"
    );
}

/// Every byte the instruction table does not assign is a decode error in an opcode's
/// place (never read as another op, such as `mov`).
#[test]
fn unassigned_opcode_bytes_are_errors() {
    use texshade::vm::bytecode::Opcode;
    let (name, bytes) = corpus_bytecode().remove(0);
    let bc = decode(&bytes).unwrap();
    // Find the first op's byte: swap it for another opcode of the same arity and diff.
    let mut other = bc.clone();
    let op = &mut other.stages[0].bundles[0].ops[0];
    op.opcode = *Opcode::ALL
        .iter()
        .find(|o| **o != op.opcode && o.arity() == op.opcode.arity())
        .unwrap();
    let swapped = encode(&other);
    assert_eq!(swapped.len(), bytes.len(), "{name}");
    let at: Vec<usize> = (0..bytes.len())
        .filter(|&i| bytes[i] != swapped[i])
        .collect();
    assert_eq!(at.len(), 1, "{name}");
    for b in Opcode::ALL.len() as u8..=u8::MAX {
        let mut bad = bytes.clone();
        bad[at[0]] = b;
        let err = decode(&bad).unwrap_err();
        assert!(err.reason.contains("unknown opcode"), "{b}: {err}");
    }
}

#[test]
fn assembler_errors_name_the_line() {
    let (_, bytes) = corpus_bytecode().remove(0);
    let asm = text::disassemble(&decode(&bytes).unwrap());
    let broken = asm
        .replacen("mul.s0", "mul.s9", 1)
        .replacen("add.s0", "frob.s0", 1);
    let err = text::assemble(&broken).unwrap_err();
    assert!(err.line > 0, "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Flip, overwrite and splice bytes of real bytecode: the loader either rejects it or
    /// gives a program the VM runs without panicking.
    #[test]
    fn corrupted_bytecode_never_panics(
        which in 0usize..15,
        edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
    ) {
        let corpus = corpus_bytecode();
        let (_, mut bytes) = corpus[which % corpus.len()].clone();
        for (at, b) in edits {
            let i = at % bytes.len();
            bytes[i] = b;
        }
        if let Ok(bc) = decode(&bytes) {
            let vm = Vm::new(&bc);
            let inputs = ConstantInputs::default();
            let mut out = [[0.0f32; 4]; 2];
            vm.run(&inputs, 0..2, &mut out).unwrap();
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let mut with_header = b"TSBC\x01\x00".to_vec();
        with_header.extend_from_slice(&bytes);
        let _ = decode(&bytes);
        if let Ok(bc) = decode(&with_header) {
            let vm = Vm::new(&bc);
            let mut out = [[0.0f32; 4]; 1];
            vm.run(&ConstantInputs::default(), 0..1, &mut out).unwrap();
        }
    }

    #[test]
    fn arbitrary_text_never_panics_the_assembler(s in "\\PC{0,300}") {
        let _ = text::assemble(&s);
    }
}
