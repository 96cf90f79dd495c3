//! Where and when a fragment's values are: the vocabulary the scheduler produces and
//! the rebalancer, the allocator, the verifier and the emitter read. It sits below both
//! the scheduler and the allocator (and names neither), so that the allocator can name
//! registers without importing the scheduler.

use std::fmt;
use std::sync::Arc;

use serde::Serialize;

use crate::entity::SecondaryMap;
use crate::scalar::{Operand, Value, Values};

/// A physical register: bank and index within the bank.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct Reg {
    pub bank: u8,
    pub index: u8,
}

impl fmt::Display for Reg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "b{}r{}", self.bank, self.index)
    }
}

/// A machine resource, as named in bounds and pressure tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Resource {
    Slots,
    ReadPorts,
    WritePorts,
    InputBus,
    OutputBus,
    /// Register lifetimes (no modulo variable expansion) or bank ports after allocation.
    Registers,
}

impl fmt::Display for Resource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Resource::Slots => "issue slots",
            Resource::ReadPorts => "bank read ports",
            Resource::WritePorts => "bank write ports",
            Resource::InputBus => "input bus",
            Resource::OutputBus => "output bus",
            Resource::Registers => "registers",
        })
    }
}

/// When and where every value of one fragment is, before register assignment.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    /// Issue cycle of each node.
    pub issue: Vec<u32>,
    /// Bus cycle of each input transfer (its components land one cycle later).
    pub arrival: Vec<u32>,
    /// Bus cycle of each result's output transfer.
    pub output: Vec<u32>,
    /// The numbering of the stage's values the maps below are keyed by.
    pub values: Arc<Values>,
    /// The bank of every value that has one: nodes, landed input components, preloads.
    pub bank: SecondaryMap<Value, Option<u8>>,
    /// Cycle each non-preload value lands in its register.
    pub land: SecondaryMap<Value, Option<u32>>,
    /// Cycle of each non-preload value's last read.
    pub last_read: SecondaryMap<Value, Option<u32>>,
    pub length: u32,
    /// What delayed the items on the critical path (`None`: nothing was delayed).
    pub length_held_by: Option<Resource>,
}

impl Timing {
    /// The bank of operand `o` of the stage.
    pub fn bank_of(&self, o: Operand) -> Option<u8> {
        self.bank[self.values.of(o)]
    }

    /// The cycle operand `o` of the stage lands (`None` for preloads).
    pub fn land_of(&self, o: Operand) -> Option<u32> {
        self.land[self.values.of(o)]
    }
}
