//! The opcode list, defined once.
//!
//! `opcodes!` takes one line per opcode (`Name = byte, "mnemonic", arity, scalar op`)
//! and generates the enum, the byte decoder, the mnemonic table (disassembler and
//! assembler) and the mapping to the semantic [`ScalarOp`]. Adding an opcode is one line;
//! the executors dispatch on [`Opcode::scalar_op`], whose semantics live in [`crate::ops`].

use crate::ops::{Cmp, ScalarOp};

macro_rules! opcodes {
    ($($name:ident = $byte:literal, $mnemonic:literal, $arity:literal, $op:expr;)*) => {
        /// One scalar operation of a bundle.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[repr(u8)]
        pub enum Opcode {
            $($name = $byte,)*
        }

        impl Opcode {
            /// Every opcode, in byte order.
            pub const ALL: &'static [Opcode] = &[$(Opcode::$name,)*];

            /// Decode a byte; `None` for an unassigned one.
            pub fn from_byte(b: u8) -> Option<Opcode> {
                match b {
                    $($byte => Some(Opcode::$name),)*
                    _ => None,
                }
            }

            pub fn mnemonic(self) -> &'static str {
                match self {
                    $(Opcode::$name => $mnemonic,)*
                }
            }

            pub fn from_mnemonic(s: &str) -> Option<Opcode> {
                match s {
                    $($mnemonic => Some(Opcode::$name),)*
                    _ => None,
                }
            }

            /// Number of source registers.
            pub fn arity(self) -> usize {
                match self {
                    $(Opcode::$name => $arity,)*
                }
            }

            /// The semantic operation this opcode performs.
            pub fn scalar_op(self) -> ScalarOp {
                match self {
                    $(Opcode::$name => $op,)*
                }
            }
        }
    };
}

opcodes! {
    Mov = 0, "mov", 1, ScalarOp::Mov;
    Add = 1, "add", 2, ScalarOp::Add;
    Sub = 2, "sub", 2, ScalarOp::Sub;
    Mul = 3, "mul", 2, ScalarOp::Mul;
    Mad = 4, "mad", 3, ScalarOp::Mad;
    Neg = 5, "neg", 1, ScalarOp::Neg;
    Min = 6, "min", 2, ScalarOp::Min;
    Max = 7, "max", 2, ScalarOp::Max;
    Abs = 8, "abs", 1, ScalarOp::Abs;
    Lt = 9, "lt", 2, ScalarOp::Cmp(Cmp::Lt);
    Le = 10, "le", 2, ScalarOp::Cmp(Cmp::Le);
    Gt = 11, "gt", 2, ScalarOp::Cmp(Cmp::Gt);
    Ge = 12, "ge", 2, ScalarOp::Cmp(Cmp::Ge);
    Eq = 13, "eq", 2, ScalarOp::Cmp(Cmp::Eq);
    Ne = 14, "ne", 2, ScalarOp::Cmp(Cmp::Ne);
    Select = 15, "select", 3, ScalarOp::Select;
}

impl Opcode {
    /// The opcode performing `op`.
    pub fn from_scalar_op(op: ScalarOp) -> Opcode {
        // The table above is a bijection; the search is over 16 entries.
        Opcode::ALL
            .iter()
            .copied()
            .find(|o| o.scalar_op() == op)
            .unwrap_or(Opcode::Mov)
    }

    /// Which latency class of the machine the opcode belongs to.
    pub fn latency_class(self) -> LatencyClass {
        match self {
            Opcode::Mul => LatencyClass::Multiply,
            Opcode::Mad => LatencyClass::MultiplyAdd,
            _ => LatencyClass::Simple,
        }
    }
}

/// SPEC section 3's latency classes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LatencyClass {
    /// add, sub, min, max, abs, negate, compare, select, move.
    Simple,
    Multiply,
    MultiplyAdd,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_agree() {
        for (i, &op) in Opcode::ALL.iter().enumerate() {
            assert_eq!(op as u8 as usize, i);
            assert_eq!(Opcode::from_byte(op as u8), Some(op));
            assert_eq!(Opcode::from_mnemonic(op.mnemonic()), Some(op));
            assert_eq!(Opcode::from_scalar_op(op.scalar_op()), op);
            assert_eq!(op.arity(), op.scalar_op().arity());
        }
        assert_eq!(Opcode::from_byte(200), None);
    }
}
