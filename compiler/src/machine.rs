//! The VLIW machine description (SPEC section 3).
//!
//! A [`Machine`] holds every parameter the scheduler, the register allocator and the
//! verifier need. The default is the file `machines/default.toml`, embedded in the
//! crate; [`Machine::from_toml`] reads another description, where any field left out is
//! inherited from the default. Unknown fields are errors, and every value is range
//! checked, so a [`Machine`] that exists is always usable: no zero-width resource, no
//! latency of 0, nothing absurdly large.
//!
//! # Invariants
//!
//! * Every count and latency is at least 1 and at most the limit in [`LIMITS`].
//! * `register_banks x registers_per_bank` is at most the bytecode's
//!   [`MAX_REGISTERS`] per processing element (a register name is one byte).

use std::fmt;
use std::sync::OnceLock;

use serde::{Deserialize, Serialize};
use texshade_vm::bytecode::MAX_REGISTERS;
use texshade_vm::{LatencyClass, ScalarOp};

/// The embedded default machine description.
pub const DEFAULT_TOML: &str = include_str!("../machines/default.toml");

/// Cycles from issue until the result can be read, per latency class.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Latencies {
    pub simple: u32,
    pub multiply: u32,
    pub multiply_add: u32,
}

/// One machine description. See `machines/default.toml` for the meaning of each field.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Machine {
    pub name: String,
    pub processing_elements: u32,
    pub issue_slots: u32,
    pub register_banks: u32,
    pub registers_per_bank: u32,
    pub stack_depth: u32,
    pub read_ports: u32,
    pub write_ports: u32,
    pub input_bus: u32,
    pub output_bus: u32,
    pub latency: Latencies,
    /// Distinct inputs one pass (stage) may read, as on a machine with few texture units;
    /// `None` (the default) is unlimited. A stage over the limit is split into passes.
    /// Left out of the JSON when unlimited, so schedules of other machines are unchanged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_inputs_per_pass: Option<u32>,
}

/// Upper limits of each field (inclusive); all lower limits are 1.
pub const LIMITS: &[(&str, u32)] = &[
    ("processing_elements", 64),
    ("issue_slots", 64),
    ("register_banks", 64),
    ("registers_per_bank", 128),
    ("stack_depth", 4096),
    ("read_ports", 16),
    ("write_ports", 16),
    ("input_bus", 64),
    ("output_bus", 64),
    ("latency.simple", 64),
    ("latency.multiply", 64),
    ("latency.multiply_add", 64),
    ("max_inputs_per_pass", 4096),
];

/// Why a machine description was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MachineError {
    /// The file is not TOML of the expected shape (includes unknown fields).
    Parse(String),
    /// A required field is missing (only the embedded default must be complete).
    Missing(&'static str),
    /// A field is out of range.
    OutOfRange {
        field: &'static str,
        value: i64,
        min: u32,
        max: u32,
    },
    /// More registers than the bytecode can name.
    TooManyRegisters { banks: u32, per_bank: u32 },
}

/// One line naming the machine and its shape, as schedules and reports print it:
/// `default (4 PEs, 4 slots, 8 banks x 8 registers, 1r/1w ports, bus in 1 out 1)`.
impl fmt::Display for Machine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} ({} PEs, {} slots, {} banks x {} registers, {}r/{}w ports, bus in {} out {})",
            self.name,
            self.processing_elements,
            self.issue_slots,
            self.register_banks,
            self.registers_per_bank,
            self.read_ports,
            self.write_ports,
            self.input_bus,
            self.output_bus
        )?;
        match self.max_inputs_per_pass {
            Some(n) => write!(f, ", at most {n} inputs per pass"),
            None => Ok(()),
        }
    }
}

impl fmt::Display for MachineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MachineError::Parse(msg) => write!(f, "machine description: {}", msg.trim_end()),
            MachineError::Missing(field) => {
                write!(f, "machine description: missing field `{field}`")
            }
            MachineError::OutOfRange {
                field,
                value,
                min,
                max,
            } => write!(
                f,
                "machine description: `{field}` = {value} is out of range (must be {min}..={max})"
            ),
            MachineError::TooManyRegisters { banks, per_bank } => write!(
                f,
                "machine description: {banks} register_banks x {per_bank} registers_per_bank = {} registers, more than the bytecode's {MAX_REGISTERS} per processing element",
                *banks as u64 * *per_bank as u64
            ),
        }
    }
}

impl std::error::Error for MachineError {}

/// The file as written: every field optional, unknown fields refused. Integers are read
/// as i64 so that a negative or huge value gets a range error naming the field rather
/// than a type error.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawMachine {
    name: Option<String>,
    processing_elements: Option<i64>,
    issue_slots: Option<i64>,
    register_banks: Option<i64>,
    registers_per_bank: Option<i64>,
    stack_depth: Option<i64>,
    read_ports: Option<i64>,
    write_ports: Option<i64>,
    input_bus: Option<i64>,
    output_bus: Option<i64>,
    max_inputs_per_pass: Option<i64>,
    latency: Option<RawLatencies>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawLatencies {
    simple: Option<i64>,
    multiply: Option<i64>,
    multiply_add: Option<i64>,
}

fn field(name: &'static str, raw: Option<i64>, base: Option<u32>) -> Result<u32, MachineError> {
    let max = LIMITS
        .iter()
        .find(|(n, _)| *n == name)
        .map_or(u32::MAX, |(_, m)| *m);
    let value = match (raw, base) {
        (Some(v), _) => v,
        (None, Some(b)) => return Ok(b),
        (None, None) => return Err(MachineError::Missing(name)),
    };
    if value < 1 || value > i64::from(max) {
        return Err(MachineError::OutOfRange {
            field: name,
            value,
            min: 1,
            max,
        });
    }
    Ok(value as u32)
}

impl Machine {
    /// Parse a machine description; fields left out come from the default machine.
    pub fn from_toml(text: &str) -> Result<Machine, MachineError> {
        Machine::parse(text, Some(&Machine::default()))
    }

    fn parse(text: &str, base: Option<&Machine>) -> Result<Machine, MachineError> {
        let raw: RawMachine = toml::from_str(text)
            .map_err(|e| MachineError::Parse(texshade_vm::toml_error::render(text, &e)))?;
        let lat = raw.latency.unwrap_or_default();
        let b = |f: fn(&Machine) -> u32| base.map(f);
        let name = match (raw.name, base) {
            (Some(n), _) => n,
            (None, Some(m)) => m.name.clone(),
            (None, None) => return Err(MachineError::Missing("name")),
        };
        let m = Machine {
            name,
            processing_elements: field(
                "processing_elements",
                raw.processing_elements,
                b(|m| m.processing_elements),
            )?,
            issue_slots: field("issue_slots", raw.issue_slots, b(|m| m.issue_slots))?,
            register_banks: field(
                "register_banks",
                raw.register_banks,
                b(|m| m.register_banks),
            )?,
            registers_per_bank: field(
                "registers_per_bank",
                raw.registers_per_bank,
                b(|m| m.registers_per_bank),
            )?,
            stack_depth: field("stack_depth", raw.stack_depth, b(|m| m.stack_depth))?,
            read_ports: field("read_ports", raw.read_ports, b(|m| m.read_ports))?,
            write_ports: field("write_ports", raw.write_ports, b(|m| m.write_ports))?,
            input_bus: field("input_bus", raw.input_bus, b(|m| m.input_bus))?,
            output_bus: field("output_bus", raw.output_bus, b(|m| m.output_bus))?,
            latency: Latencies {
                simple: field("latency.simple", lat.simple, b(|m| m.latency.simple))?,
                multiply: field("latency.multiply", lat.multiply, b(|m| m.latency.multiply))?,
                multiply_add: field(
                    "latency.multiply_add",
                    lat.multiply_add,
                    b(|m| m.latency.multiply_add),
                )?,
            },
            max_inputs_per_pass: match raw.max_inputs_per_pass {
                Some(v) => Some(field("max_inputs_per_pass", Some(v), None)?),
                None => base.and_then(|m| m.max_inputs_per_pass),
            },
        };
        if m.registers() as usize > MAX_REGISTERS {
            return Err(MachineError::TooManyRegisters {
                banks: m.register_banks,
                per_bank: m.registers_per_bank,
            });
        }
        Ok(m)
    }

    /// Cycles from issuing `op` until its result can be read (its latency class is the
    /// vm's instruction table's).
    pub fn latency(&self, op: ScalarOp) -> u32 {
        match op.latency_class() {
            LatencyClass::Simple => self.latency.simple,
            LatencyClass::Multiply => self.latency.multiply,
            LatencyClass::MultiplyAdd => self.latency.multiply_add,
        }
    }

    /// Total scalar registers of one processing element.
    pub fn registers(&self) -> u32 {
        self.register_banks * self.registers_per_bank
    }

    /// The limits the static checks enforce on this machine.
    pub fn limits(&self) -> texshade_vm::Limits {
        texshade_vm::Limits {
            stack_depth: self.stack_depth as usize,
            ..texshade_vm::Limits::default()
        }
    }
}

impl Default for Machine {
    /// The embedded `machines/default.toml`.
    fn default() -> Machine {
        static DEFAULT: OnceLock<Machine> = OnceLock::new();
        DEFAULT
            .get_or_init(|| {
                // The embedded file is part of the crate and tested below; it cannot fail
                // on any user input.
                Machine::parse(DEFAULT_TOML, None).expect("embedded default machine is valid")
            })
            .clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_the_spec_machine() {
        let m = Machine::default();
        assert_eq!(m.processing_elements, 4);
        assert_eq!(m.issue_slots, 4);
        assert_eq!(m.register_banks, 8);
        assert_eq!(m.registers_per_bank, 8);
        assert_eq!(m.stack_depth, 16);
        assert_eq!((m.read_ports, m.write_ports), (1, 1));
        assert_eq!((m.input_bus, m.output_bus), (1, 1));
        assert_eq!(m.latency(ScalarOp::Add), 1);
        assert_eq!(m.latency(ScalarOp::Select), 1);
        assert_eq!(m.latency(ScalarOp::Mul), 2);
        assert_eq!(m.latency(ScalarOp::Mad), 3);
        assert_eq!(m.limits().stack_depth, 16);
        assert_eq!(m.max_inputs_per_pass, None);
    }

    #[test]
    fn input_limit_is_optional_and_checked() {
        let m = Machine::from_toml("max_inputs_per_pass = 2").unwrap();
        assert_eq!(m.max_inputs_per_pass, Some(2));
        assert!(err("max_inputs_per_pass = 0").contains("max_inputs_per_pass"));
    }

    #[test]
    fn partial_files_inherit_the_default() {
        let m = Machine::from_toml("issue_slots = 8\n[latency]\nmultiply = 4\n").unwrap();
        assert_eq!(m.issue_slots, 8);
        assert_eq!(m.latency.multiply, 4);
        assert_eq!(m.latency.multiply_add, 3);
        assert_eq!(m.register_banks, 8);
        assert_eq!(Machine::from_toml("").unwrap(), Machine::default());
    }

    fn err(text: &str) -> String {
        Machine::from_toml(text).unwrap_err().to_string()
    }

    #[test]
    fn a_register_file_the_bytecode_cannot_name_is_refused_at_load() {
        let e = err("register_banks = 16\nregisters_per_bank = 32");
        assert!(
            e.contains("16 register_banks x 32 registers_per_bank = 512"),
            "{e}"
        );
        assert!(e.contains("bytecode's 256"), "{e}");
        let m = Machine::from_toml("register_banks = 16\nregisters_per_bank = 16").unwrap();
        assert_eq!(m.registers(), 256);
    }

    #[test]
    fn bad_files_name_the_field() {
        assert!(err("issue_slots = 0").contains("`issue_slots` = 0"));
        assert!(err("register_banks = 0").contains("register_banks"));
        assert!(err("read_ports = 0").contains("read_ports"));
        assert!(err("input_bus = 0").contains("input_bus"));
        assert!(err("[latency]\nsimple = 0").contains("latency.simple"));
        assert!(err("registers_per_bank = 100000").contains("registers_per_bank"));
        assert!(err("processing_elements = -3").contains("processing_elements"));
        assert!(err("issue_slot = 4").contains("issue_slot"));
        assert!(err("[latency]\ndivide = 9").contains("divide"));
        assert!(err("issue_slots = \"four\"").contains("issue_slots"));
        assert!(err("issue_slots = ").starts_with("machine description"));
    }
}
