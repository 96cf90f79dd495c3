//! texshade-compiler: from shader text to VLIW bytecode.
//!
//! The data flows through the modules in this order:
//!
//! * [`front`]: the front ends (concise text, the paper's listing, infix `expr`, the Rust
//!   builder) producing a checked [`texshade_vm::Program`].

pub mod front;
