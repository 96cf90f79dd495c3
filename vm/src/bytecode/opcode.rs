//! The opcodes: generated, with [`crate::ScalarOp`], from the one table of
//! [`crate::isa`] (a byte, a mnemonic and an arity per op). The executors dispatch on
//! [`Opcode::scalar_op`].

pub use crate::isa::{LatencyClass, Opcode};
