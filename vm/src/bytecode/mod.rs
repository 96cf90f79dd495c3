//! The bytecode: a compiled shader as VLIW bundles of scalar operations on a banked
//! register file, with its input schedule, constant pool and `texgen` links.
//!
//! The compiler emits it ([`encode()`]); the vm owns the format and its loader
//! ([`decode()`]), which validates everything (magic, version, counts, every register,
//! stage, texture and param index) so that no byte string can make a reader go out of
//! bounds. [`text`] is the disassembler and its inverse, the assembler: the text form
//! round-trips.
//!
//! # Timing semantics (what the verifier checks and every executor obeys)
//!
//! * An op in the bundle of cycle `c` reads its source registers at cycle `c`, and its
//!   result lands in its destination register at cycle `c + latency(op)`: an op issued at
//!   `c' >= c + latency` sees it, one issued earlier sees the register's previous value.
//! * An input arriving at cycle `c` lands in its registers at cycle `c + input_latency`.
//! * Constants and params are in their registers before cycle 0.
//! * A result leaving at cycle `c` reads its registers at cycle `c`.
//!
//! # Layout (little-endian)
//!
//! ```text
//! "TSBC" version:u16
//! banks:u8 regs_per_bank:u8 lat_simple:u8 lat_mul:u8 lat_mad:u8 input_latency:u8
//! textures: count:u16 { name:str depth:u8 }   params: count:u16 { name:str }
//! stages: count:u16 { stage }   output:u16
//! stage := name:str ii:u16 length:u16
//!          inputs: count:u16 { kind:u8 fields.. arrival:u16 used:u8 reg:u8 per used comp }
//!          consts: count:u16 { reg:u8 bits:u32 }   params: count:u16 { reg:u8 param:u16 comp:u8 }
//!          bundles: count:u16 { cycle:u16 ops:u8 { opcode:u8 shift:u8 dst:u8 src:u8 x arity } }
//!          results: count:u8 { cycle:u16 present:u8 reg:u8 per present comp }
//!          [version 2] copies: count:u8 { copy }
//! copy  := reg:u8 per present input comp, per input
//!          { dst:u8 src:u8 x arity } per op, per bundle
//!          reg:u8 per present result comp, per result
//! str := len:u16 utf8
//! ```
//!
//! # Modulo variable expansion (version 2)
//!
//! A stage whose kernel is unrolled `k` times (modulo variable expansion: some value
//! lives longer than II, so fragment `f` runs copy `f mod k`, with registers of its own
//! for its long-lived values) lists copies `1..k` after its results: each the same
//! inputs, ops and results with other register names, in the same order and with the
//! same components present as copy 0 (the stage's own fields). Each copy by itself is a
//! complete straight-line program for one fragment ([`Stage::copy`]): an engine that runs
//! fragments one at a time, or a batch of them in lanes, may run any copy; the
//! cycle-by-cycle model of one processing element runs fragment `f` on copy `f mod k`.
//! A program without copies is written as version 1, byte for byte what the format was
//! before; version 1 files decode as before.
//!
//! Empty slots take no bytes (as in VLIW packet encodings); a shift byte of 0xFF marks a
//! raw (unclamped) intermediate, otherwise it is `shift + 8`.

pub mod decode;
pub mod encode;
pub mod opcode;
pub mod text;

pub use decode::{decode, DecodeError};
pub use encode::encode;
pub use opcode::{LatencyClass, Opcode};

use crate::value::Shift;

pub const MAGIC: &[u8; 4] = b"TSBC";
/// The version of a program without modulo variable expansion (and of its text form).
pub const VERSION: u16 = 1;
/// The version of a program in which some stage lists copies of its kernel.
pub const VERSION_EXPANDED: u16 = 2;
/// Registers of one processing element a program can name: a register is one byte.
pub const MAX_REGISTERS: usize = 256;

/// A register: `bank * regs_per_bank + index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Reg(pub u8);

/// Where an input's coordinates come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Coords {
    /// An interpolated coordinate set (absolute index).
    Set(u32),
    /// Result `index` of an earlier stage (bound by `texgen`).
    Stage { stage: u16, index: u32 },
}

/// What an input delivers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum InputSource {
    /// A texture sample (a depth for a depth texture, in component 0).
    Texture { tex: u16, coords: Coords },
    /// The coordinates themselves.
    TexCoord(Coords),
    /// z/w of the coordinates, raw, in component 0.
    Depth(Coords),
    /// The primary colour of a light (absolute index).
    Lighting(u32),
    /// The interpolated vertex colour.
    Color,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Input {
    pub source: InputSource,
    pub arrival: u16,
    /// Destination register of each component; `None` for a component nobody reads.
    pub regs: [Option<Reg>; 4],
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SlotOp {
    pub opcode: Opcode,
    /// `Some(s)`: the result rule `clamp(x * 2^s)` applies; `None`: raw intermediate.
    pub shift: Option<Shift>,
    pub dst: Reg,
    /// The first `opcode.arity()` are meaningful.
    pub src: [Reg; 3],
}

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Bundle {
    pub cycle: u16,
    pub ops: Vec<SlotOp>,
}

/// A value leaving over the output bus: the fragment colour, or a result a later stage
/// reads through `texgen`. A component with no register is 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Output {
    pub cycle: u16,
    pub regs: [Option<Reg>; 4],
}

#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    pub name: String,
    pub ii: u16,
    pub length: u16,
    pub inputs: Vec<Input>,
    pub consts: Vec<(Reg, f32)>,
    /// (register, param index, component): loaded, clamped, when the shader is bound.
    pub params: Vec<(Reg, u16, u8)>,
    pub bundles: Vec<Bundle>,
    pub results: Vec<Output>,
    /// Copies `1..k` of an unrolled kernel (modulo variable expansion; empty: one copy).
    pub copies: Vec<StageCopy>,
}

/// The registers of one copy of an unrolled kernel, in the stage's order: each input's
/// and result's components (present where copy 0's are), each op's destination and
/// sources (the first `arity` meaningful, the rest repeating the first, as in
/// [`SlotOp`]).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct StageCopy {
    pub inputs: Vec<[Option<Reg>; 4]>,
    /// Per bundle, per op: (dst, src).
    pub ops: Vec<Vec<(Reg, [Reg; 3])>>,
    pub results: Vec<[Option<Reg>; 4]>,
}

impl Stage {
    /// Copies of the kernel (1 without modulo variable expansion).
    pub fn unroll(&self) -> usize {
        self.copies.len() + 1
    }

    /// Copy `j mod unroll` of the kernel as a stage of its own (no copies): the program
    /// fragment `j` runs. A copy whose shape does not match copy 0's (the decoder never
    /// makes one) keeps copy 0's registers where it has none.
    pub fn copy(&self, j: usize) -> Stage {
        let mut s = self.clone();
        s.copies = Vec::new();
        let Some(c) = (j % self.unroll())
            .checked_sub(1)
            .and_then(|i| self.copies.get(i))
        else {
            return s;
        };
        for (inp, regs) in s.inputs.iter_mut().zip(&c.inputs) {
            inp.regs = *regs;
        }
        for (b, regs) in s.bundles.iter_mut().zip(&c.ops) {
            for (op, &(dst, src)) in b.ops.iter_mut().zip(regs) {
                op.dst = dst;
                op.src = src;
            }
        }
        for (out, regs) in s.results.iter_mut().zip(&c.results) {
            out.regs = *regs;
        }
        s
    }
}

/// Latencies the bundles were scheduled with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Latencies {
    pub simple: u8,
    pub multiply: u8,
    pub multiply_add: u8,
    pub input: u8,
}

impl Latencies {
    pub fn of(&self, class: LatencyClass) -> u8 {
        match class {
            LatencyClass::Simple => self.simple,
            LatencyClass::Multiply => self.multiply,
            LatencyClass::MultiplyAdd => self.multiply_add,
        }
    }
}

impl Default for Latencies {
    fn default() -> Latencies {
        Latencies {
            simple: 1,
            multiply: 2,
            multiply_add: 3,
            input: 1,
        }
    }
}

/// A whole compiled program.
#[derive(Clone, Debug, PartialEq)]
pub struct Bytecode {
    pub banks: u8,
    pub regs_per_bank: u8,
    pub latencies: Latencies,
    /// Texture names and whether each is a depth texture.
    pub textures: Vec<(String, bool)>,
    pub params: Vec<String>,
    /// In execution order: a stage only reads results of stages before it.
    pub stages: Vec<Stage>,
    /// The stage whose first result is the fragment colour.
    pub output: u16,
}

impl Bytecode {
    /// The format version this program needs: [`VERSION_EXPANDED`] when a stage lists
    /// copies of its kernel, else [`VERSION`].
    pub fn version(&self) -> u16 {
        if self.stages.iter().any(|s| !s.copies.is_empty()) {
            VERSION_EXPANDED
        } else {
            VERSION
        }
    }

    /// The most copies any stage's kernel has (1 without modulo variable expansion).
    pub fn unroll(&self) -> usize {
        self.stages.iter().map(Stage::unroll).max().unwrap_or(1)
    }

    /// The program fragment `j` runs: every stage's copy `j mod` its unroll, no copies.
    pub fn copy(&self, j: usize) -> Bytecode {
        let mut bc = self.clone();
        for s in &mut bc.stages {
            *s = s.copy(j);
        }
        bc
    }

    pub fn register_count(&self) -> usize {
        self.banks as usize * self.regs_per_bank as usize
    }

    /// `(bank, index)` of a register.
    pub fn bank_of(&self, r: Reg) -> (u8, u8) {
        let per = self.regs_per_bank.max(1);
        (r.0 / per, r.0 % per)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `texture a 0`, `lighting 0`, `modulate` with a second copy of the kernel whose
    /// product lands in other registers.
    const EXPANDED: &str = "texshade bytecode 2
machine banks 8 regs 8 latency 1 2 3 input 1
texture a
stage s ii 2 length 5
  input @0 texture a set 0 -> b0r0 b1r0 - -
  input @1 lighting 0 -> b4r0 b5r0 - -
  @2 mul.s0 b0r1, b0r0, b4r0 | mul.s0 b1r1, b1r0, b5r0
  result @4 -> b0r1 b1r1 - -
  copy 1 input 0 -> b0r2 b1r2 - -
  copy 1 input 1 -> b4r2 b5r2 - -
  copy 1 @2 b0r3, b0r2, b4r2 | b1r3, b1r2, b5r2
  copy 1 result 0 -> b0r3 b1r3 - -
end
output 0
";

    #[test]
    fn an_expanded_program_round_trips_as_version_2() {
        let bc = text::assemble(EXPANDED).unwrap();
        assert_eq!((bc.version(), bc.unroll()), (VERSION_EXPANDED, 2));
        let bytes = encode(&bc);
        assert_eq!(bytes[4..6], VERSION_EXPANDED.to_le_bytes());
        assert_eq!(decode(&bytes).unwrap(), bc);
        assert_eq!(text::disassemble(&bc), EXPANDED);
        // Copy 1 by itself: copy 0's program with copy 1's registers, no copies.
        let one = bc.copy(1);
        assert_eq!(one.version(), VERSION);
        let s = &one.stages[0];
        assert_eq!(s.inputs[0].regs[0], Some(Reg(2)));
        assert_eq!(
            (s.bundles[0].ops[1].dst, s.bundles[0].ops[1].src[0]),
            (Reg(11), Reg(10))
        );
        assert_eq!(s.results[0].regs[1], Some(Reg(11)));
        assert_eq!(bc.copy(2), bc.copy(0));
        assert_eq!(bc.copy(0).stages[0].bundles, bc.stages[0].bundles);
    }

    #[test]
    fn a_program_without_copies_is_version_1_byte_for_byte() {
        let mut bc = text::assemble(EXPANDED).unwrap();
        bc.stages[0].copies.clear();
        let v1 = encode(&bc);
        assert_eq!(v1[4..6], VERSION.to_le_bytes());
        assert_eq!(decode(&v1).unwrap(), bc);
        // The version-2 layout of the same program (a zero copy count after the stage)
        // decodes to the same program too.
        let mut v2 = v1.clone();
        v2[4..6].copy_from_slice(&VERSION_EXPANDED.to_le_bytes());
        v2.insert(v2.len() - 2, 0);
        assert_eq!(decode(&v2).unwrap(), bc);
        assert!(text::disassemble(&bc).starts_with("texshade bytecode 1\n"));
    }

    #[test]
    fn copies_that_do_not_match_copy_0_are_refused() {
        let bad = EXPANDED.replace(
            "copy 1 input 1 -> b4r2 b5r2 - -",
            "copy 1 input 1 -> b4r2 - - -",
        );
        assert!(text::assemble(&bad).unwrap_err().reason.contains("present"));
        let bad = EXPANDED.replace("b1r3, b1r2, b5r2\n", "b1r3, b1r2\n");
        assert!(text::assemble(&bad).unwrap_err().reason.contains("source"));
        let bad = EXPANDED.replace("copy 1 @2", "copy 1 @3");
        assert!(text::assemble(&bad).unwrap_err().reason.contains("bundle"));
        // Too many copies for the bytes left: the count before copy 1's 12 register
        // bytes (4 input components, 2 ops of 3, 2 result components) and `output`.
        let bc = text::assemble(EXPANDED).unwrap();
        let mut bytes = encode(&bc);
        let at = bytes.len() - 2 - 12 - 1;
        assert_eq!(bytes[at], 1);
        bytes[at] = 200;
        assert!(decode(&bytes).is_err());
    }
}
