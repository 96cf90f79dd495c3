//! `texshade explore [SHADERS...] [--sweep FILE.toml] [--machine BASE.toml] [--pes LIST]
//! [--slots LIST] [--banks LIST] [--registers LIST] [--ports LIST] [--write-ports LIST]
//! [--input-bus LIST] [--output-bus LIST] [--latency-mul LIST] [--table FILE] [-o CHART]`:
//! the design space of the paper's hardware sketch (section 6.5), swept.
//!
//! Every combination of the swept machine parameters (the base machine, `--machine` or
//! the default, with the listed values put in) compiles every shader of the set, and
//! each machine becomes one point of a table and a chart: its throughput over the set
//! against its hardware cost, the Pareto front marked, and the resource that binds its
//! II named. A shader that does not fit a machine (even split into passes) is reported
//! with the reason, never fatal; a combination that is no machine at all (more registers
//! than the bytecode names, a latency over its limit) is listed as refused.
//!
//! **The shaders**: the files named, or by default the paper's shaders, embedded (the
//! `tests/shaders` corpus without the synthetic `stress-*` stages: Figure 2 and its
//! `expr` form, equations 7 and 8, the five BRDF shaders, the two bump maps, the two
//! glossy reflections and the four shadow shaders).
//!
//! **Throughput** (`fragments_per_cycle`): with every shader of the set shading the same
//! number of fragments, the fragments the whole machine finishes per cycle,
//! `shaders / sum over shaders of (sum of the IIs of its passes) / PEs`: a harmonic mean
//! of each shader's `PEs / II`. Over the shaders that fit; a point where some do not is
//! on no Pareto front (it did not run the whole set).
//!
//! **Cost** ([`CostModel`], in register-port units: one 32-bit register with one port
//! costs 1): per processing element, `registers x (read + write ports per bank)` for the
//! register file (a cell's area grows with its ports) plus `slot` (64) per issue slot
//! (a scalar multiply-add unit); and `bus` (64) per 4-component sample of input and of
//! output bus width, shared by the processing elements. Latencies do not enter it (a
//! latency multiple shows how much slack the schedules have: II is the same until the
//! lifetimes outgrow the registers). The weights can be changed in the sweep file.
//!
//! **Binding resource**: per stage, what set its II (what raised it above its lower
//! bound, else the bound's resource, [`texshade_compiler::sched::bounds`]); per point,
//! the resource that set the most cycles over the set, with its share.
//!
//! The sweep file (TOML; every key optional; paths relative to the file):
//!
//! ```toml
//! shaders = ["a.tsh", "b.tsh"]
//! machine = "base.toml"
//! [sweep]
//! processing_elements = [2, 4, 8]
//! issue_slots = "2..8:2"       # a list as on the command line
//! register_banks = 8            # one value
//! [cost]
//! slot = 64
//! register_port = 1
//! bus = 64
//! ```
//!
//! A LIST is comma-separated values and inclusive ranges `A..B` or `A..B:STEP`. Options on
//! the command line replace the file's axes. With no axis at all, the default sweep:
//! slots 2, 4, 8 x banks 4, 8 x registers 8, 16 x read ports 1, 2 x input bus 1, 2.

use std::collections::BTreeSet;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use texshade_compiler::machine::{Machine, LIMITS};
use texshade_compiler::timing::Resource;
use texshade_compiler::{compile, front};
use texshade_vm::Program;

use super::output::{self, Batch};
use super::source::Source;
use super::{CmdResult, Failure};

#[derive(clap::Args, Debug)]
pub struct ExploreArgs {
    /// Shader files; default: the paper's shaders (embedded; see `docs/explore.md`).
    pub shaders: Vec<String>,
    /// A sweep file (TOML): axes, shaders, base machine and cost weights.
    #[arg(long)]
    pub sweep: Option<String>,
    /// The base machine (TOML) the swept values are put into; default: the paper's.
    #[arg(long)]
    pub machine: Option<String>,
    /// Processing elements, e.g. `1,2,4` or `1..8`.
    #[arg(long, value_name = "LIST")]
    pub pes: Option<String>,
    /// Issue slots per bundle.
    #[arg(long, value_name = "LIST")]
    pub slots: Option<String>,
    /// Register banks.
    #[arg(long, value_name = "LIST")]
    pub banks: Option<String>,
    /// Registers per bank.
    #[arg(long, value_name = "LIST")]
    pub registers: Option<String>,
    /// Read ports per bank.
    #[arg(long, value_name = "LIST")]
    pub ports: Option<String>,
    /// Write ports per bank.
    #[arg(long, value_name = "LIST")]
    pub write_ports: Option<String>,
    /// Input bus width (4-component samples per cycle).
    #[arg(long, value_name = "LIST")]
    pub input_bus: Option<String>,
    /// Output bus width.
    #[arg(long, value_name = "LIST")]
    pub output_bus: Option<String>,
    /// A factor on every latency of the base machine.
    #[arg(long, value_name = "LIST")]
    pub latency_mul: Option<String>,
    /// The table: `.csv` or `.json` (by the extension); `-` for CSV on standard output
    /// (the default).
    #[arg(long, value_name = "FILE")]
    pub table: Option<String>,
    /// The chart: `.png` or `.svg` (by the extension); `-` for SVG on standard output.
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<String>,
    /// No progress bar and no summary on standard error.
    #[arg(long)]
    pub quiet: bool,
}

/// One swept machine parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Axis {
    Pes,
    Slots,
    Banks,
    Registers,
    ReadPorts,
    WritePorts,
    InputBus,
    OutputBus,
    LatencyMul,
}

/// Largest latency factor (the latencies' own limit applies after it).
pub const MAX_LATENCY_MUL: u32 = 16;
/// Most machines one sweep may have.
pub const MAX_MACHINES: usize = 4096;

impl Axis {
    pub const ALL: [Axis; 9] = [
        Axis::Pes,
        Axis::Slots,
        Axis::Banks,
        Axis::Registers,
        Axis::ReadPorts,
        Axis::WritePorts,
        Axis::InputBus,
        Axis::OutputBus,
        Axis::LatencyMul,
    ];

    /// The command-line option.
    pub fn option(self) -> &'static str {
        match self {
            Axis::Pes => "--pes",
            Axis::Slots => "--slots",
            Axis::Banks => "--banks",
            Axis::Registers => "--registers",
            Axis::ReadPorts => "--ports",
            Axis::WritePorts => "--write-ports",
            Axis::InputBus => "--input-bus",
            Axis::OutputBus => "--output-bus",
            Axis::LatencyMul => "--latency-mul",
        }
    }

    /// The key in a sweep file (the machine description's field name).
    pub fn key(self) -> &'static str {
        match self {
            Axis::Pes => "processing_elements",
            Axis::Slots => "issue_slots",
            Axis::Banks => "register_banks",
            Axis::Registers => "registers_per_bank",
            Axis::ReadPorts => "read_ports",
            Axis::WritePorts => "write_ports",
            Axis::InputBus => "input_bus",
            Axis::OutputBus => "output_bus",
            Axis::LatencyMul => "latency_mul",
        }
    }

    fn max(self) -> u32 {
        match self {
            Axis::LatencyMul => MAX_LATENCY_MUL,
            a => LIMITS
                .iter()
                .find(|(n, _)| *n == a.key())
                .map_or(u32::MAX, |(_, m)| *m),
        }
    }
}

/// A LIST (`2,4,8`, `1..4`, `2..16:2`, or a mix) as sorted distinct values within the
/// axis' range; the message says what is wrong.
pub fn parse_list(axis: Axis, text: &str) -> Result<Vec<u32>, String> {
    let max = axis.max();
    let number = |s: &str| -> Result<u32, String> {
        let s = s.trim();
        let v: i64 = s
            .parse()
            .map_err(|_| format!("`{s}` is not a whole number"))?;
        if v < 1 || v > i64::from(max) {
            return Err(format!("{v} is out of range (must be 1..={max})"));
        }
        Ok(v as u32)
    };
    let mut out = BTreeSet::new();
    if text.trim().is_empty() {
        return Err("the list is empty".into());
    }
    for item in text.split(',') {
        let item = item.trim();
        if let Some((lo, rest)) = item.split_once("..") {
            let (hi, step) = match rest.split_once(':') {
                Some((hi, step)) => (hi, number(step)?),
                None => (rest, 1),
            };
            let (lo, hi) = (number(lo)?, number(hi)?);
            if lo > hi {
                return Err(format!("the range `{item}` is empty ({lo} > {hi})"));
            }
            out.extend((lo..=hi).step_by(step as usize));
        } else {
            out.insert(number(item)?);
        }
    }
    Ok(out.into_iter().collect())
}

/// The weights of the hardware cost (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostModel {
    /// One issue slot (a scalar functional unit), per processing element.
    pub slot: f64,
    /// One port of one register, per processing element.
    pub register_port: f64,
    /// One 4-component sample of bus width (input or output), for the whole machine.
    pub bus: f64,
}

impl Default for CostModel {
    fn default() -> CostModel {
        CostModel {
            slot: 64.0,
            register_port: 1.0,
            bus: 64.0,
        }
    }
}

impl CostModel {
    pub fn cost(&self, m: &Machine) -> f64 {
        let ports = f64::from(m.read_ports + m.write_ports);
        let per_pe = self.slot * f64::from(m.issue_slots)
            + self.register_port * f64::from(m.registers()) * ports;
        f64::from(m.processing_elements) * per_pe + self.bus * f64::from(m.input_bus + m.output_bus)
    }

    fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("slot", self.slot),
            ("register_port", self.register_port),
            ("bus", self.bus),
        ] {
            if !(v.is_finite() && (0.0..=1e9).contains(&v)) {
                return Err(format!("[cost] `{name}` = {v} must be a number in 0..=1e9"));
            }
        }
        Ok(())
    }
}

/// A value of a sweep file's axis: a number, a list of numbers or a LIST string.
#[derive(Deserialize, Debug)]
#[serde(untagged)]
enum AxisValue {
    One(i64),
    Many(Vec<i64>),
    Text(String),
}

#[derive(Deserialize, Default, Debug)]
#[serde(deny_unknown_fields)]
struct SweepAxes {
    processing_elements: Option<AxisValue>,
    issue_slots: Option<AxisValue>,
    register_banks: Option<AxisValue>,
    registers_per_bank: Option<AxisValue>,
    read_ports: Option<AxisValue>,
    write_ports: Option<AxisValue>,
    input_bus: Option<AxisValue>,
    output_bus: Option<AxisValue>,
    latency_mul: Option<AxisValue>,
}

impl SweepAxes {
    fn get(&self, axis: Axis) -> Option<&AxisValue> {
        match axis {
            Axis::Pes => self.processing_elements.as_ref(),
            Axis::Slots => self.issue_slots.as_ref(),
            Axis::Banks => self.register_banks.as_ref(),
            Axis::Registers => self.registers_per_bank.as_ref(),
            Axis::ReadPorts => self.read_ports.as_ref(),
            Axis::WritePorts => self.write_ports.as_ref(),
            Axis::InputBus => self.input_bus.as_ref(),
            Axis::OutputBus => self.output_bus.as_ref(),
            Axis::LatencyMul => self.latency_mul.as_ref(),
        }
    }
}

#[derive(Deserialize, Default, Debug)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    shaders: Option<Vec<String>>,
    machine: Option<String>,
    #[serde(default)]
    sweep: SweepAxes,
    cost: Option<CostModel>,
}

/// What to sweep: the values of each axis (an axis left out keeps the base machine's).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sweep {
    pub axes: Vec<(Axis, Vec<u32>)>,
}

impl Sweep {
    /// The default sweep (module doc).
    pub fn default_axes() -> Sweep {
        Sweep {
            axes: vec![
                (Axis::Slots, vec![2, 4, 8]),
                (Axis::Banks, vec![4, 8]),
                (Axis::Registers, vec![8, 16]),
                (Axis::ReadPorts, vec![1, 2]),
                (Axis::InputBus, vec![1, 2]),
            ],
        }
    }

    /// Machines in the sweep (the product of the axes' lengths).
    pub fn size(&self) -> usize {
        self.axes
            .iter()
            .fold(1usize, |n, (_, v)| n.saturating_mul(v.len()))
    }

    /// Every combination, the first axis slowest: (values in `Axis::ALL` order, where
    /// `None` keeps the base).
    fn combinations(&self) -> Vec<Vec<(Axis, u32)>> {
        let mut out = vec![Vec::new()];
        for (axis, values) in &self.axes {
            out = out
                .into_iter()
                .flat_map(|c| {
                    values.iter().map(move |&v| {
                        let mut c = c.clone();
                        c.push((*axis, v));
                        c
                    })
                })
                .collect();
        }
        out
    }
}

/// A machine of the sweep with its latency factor, or why the combination is no machine.
type Built = Result<(Machine, u32), String>;

/// One machine of the sweep, built from the base, with its label.
fn build(base: &Machine, combo: &[(Axis, u32)]) -> (String, Built) {
    let mut m = base.clone();
    let mut mul = 1u32;
    for &(axis, v) in combo {
        match axis {
            Axis::Pes => m.processing_elements = v,
            Axis::Slots => m.issue_slots = v,
            Axis::Banks => m.register_banks = v,
            Axis::Registers => m.registers_per_bank = v,
            Axis::ReadPorts => m.read_ports = v,
            Axis::WritePorts => m.write_ports = v,
            Axis::InputBus => m.input_bus = v,
            Axis::OutputBus => m.output_bus = v,
            Axis::LatencyMul => mul = v,
        }
    }
    let lat = |x: u32| u64::from(x) * u64::from(mul);
    let label = format!(
        "pe{} s{} b{}x{} r{}w{} in{} out{}{}",
        m.processing_elements,
        m.issue_slots,
        m.register_banks,
        m.registers_per_bank,
        m.read_ports,
        m.write_ports,
        m.input_bus,
        m.output_bus,
        if mul == 1 {
            String::new()
        } else {
            format!(" lat{mul}x")
        }
    );
    // Checked as a machine file would be: the same ranges and the same register limit.
    let text = format!(
        "name = \"{label}\"\nprocessing_elements = {}\nissue_slots = {}\nregister_banks = {}\n\
         registers_per_bank = {}\nstack_depth = {}\nread_ports = {}\nwrite_ports = {}\n\
         input_bus = {}\noutput_bus = {}\n{}[latency]\nsimple = {}\nmultiply = {}\n\
         multiply_add = {}\n",
        m.processing_elements,
        m.issue_slots,
        m.register_banks,
        m.registers_per_bank,
        m.stack_depth,
        m.read_ports,
        m.write_ports,
        m.input_bus,
        m.output_bus,
        m.max_inputs_per_pass
            .map_or(String::new(), |n| format!("max_inputs_per_pass = {n}\n")),
        lat(m.latency.simple),
        lat(m.latency.multiply),
        lat(m.latency.multiply_add),
    );
    let built = Machine::from_toml(&text).map(|m| (m, mul)).map_err(|e| {
        e.to_string()
            .trim_start_matches("machine description: ")
            .to_string()
    });
    (label, built)
}

/// A shader of the set, parsed.
pub struct Shader {
    pub name: String,
    pub program: Program,
}

/// The paper's shaders (module doc), embedded: (name, text).
pub const PAPER_SHADERS: [(&str, &str); 17] = [
    ("fig2", include_str!("../../tests/shaders/fig2.tsh")),
    (
        "fig2-expr",
        include_str!("../../tests/shaders/fig2-expr.tsh"),
    ),
    ("eq7", include_str!("../../tests/shaders/eq7.tsh")),
    ("eq8", include_str!("../../tests/shaders/eq8.tsh")),
    ("brdf1", include_str!("../../tests/shaders/brdf1.tsh")),
    ("brdf2", include_str!("../../tests/shaders/brdf2.tsh")),
    ("brdf3", include_str!("../../tests/shaders/brdf3.tsh")),
    ("brdf4", include_str!("../../tests/shaders/brdf4.tsh")),
    ("brdf5", include_str!("../../tests/shaders/brdf5.tsh")),
    ("bump-env", include_str!("../../tests/shaders/bump-env.tsh")),
    (
        "bump-reflect",
        include_str!("../../tests/shaders/bump-reflect.tsh"),
    ),
    ("glossy", include_str!("../../tests/shaders/glossy.tsh")),
    ("glossy3", include_str!("../../tests/shaders/glossy3.tsh")),
    ("shadow1", include_str!("../../tests/shaders/shadow1.tsh")),
    ("shadow2", include_str!("../../tests/shaders/shadow2.tsh")),
    ("shadow3", include_str!("../../tests/shaders/shadow3.tsh")),
    ("shadow4", include_str!("../../tests/shaders/shadow4.tsh")),
];

/// How one shader did on one machine.
#[derive(Clone, Debug, Serialize)]
pub struct ShaderResult {
    pub shader: String,
    /// Sum of the IIs of its passes (cycles per fragment per processing element); `None`
    /// when it does not fit.
    pub cycles: Option<u32>,
    pub passes: u32,
    /// Why it does not fit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// One machine of the sweep.
#[derive(Clone, Debug, Serialize)]
pub struct Point {
    pub label: String,
    pub processing_elements: u32,
    pub issue_slots: u32,
    pub register_banks: u32,
    pub registers_per_bank: u32,
    pub read_ports: u32,
    pub write_ports: u32,
    pub input_bus: u32,
    pub output_bus: u32,
    pub latency_mul: u32,
    pub cost: f64,
    /// Shaders that fit, of the set.
    pub fit: usize,
    pub shaders: usize,
    /// Over the shaders that fit (module doc); `None` when none does.
    pub fragments_per_cycle: Option<f64>,
    /// The resource that set the most II cycles, and the share it set.
    pub binding: Option<String>,
    pub binding_share: Option<f64>,
    /// Passes over the shaders that fit.
    pub passes: u32,
    pub pareto: bool,
    pub results: Vec<ShaderResult>,
}

impl Point {
    /// Every shader of the set fits.
    pub fn complete(&self) -> bool {
        self.fit == self.shaders && self.fragments_per_cycle.is_some()
    }
}

/// A combination that is no machine.
#[derive(Clone, Debug, Serialize)]
pub struct RefusedMachine {
    pub label: String,
    pub reason: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct Table {
    pub shaders: Vec<String>,
    pub cost_model: CostModel,
    pub points: Vec<Point>,
    pub refused: Vec<RefusedMachine>,
}

/// Marks the complete points no other complete point beats: as cheap or cheaper and as
/// fast or faster, better in one (equal points are all on the front).
pub fn mark_pareto(points: &mut [Point]) {
    let keys: Vec<Option<(f64, f64)>> = points
        .iter()
        .map(|p| {
            p.complete()
                .then(|| (p.cost, p.fragments_per_cycle.unwrap_or(0.0)))
        })
        .collect();
    for (i, p) in points.iter_mut().enumerate() {
        p.pareto = keys[i].is_some_and(|(c, f)| {
            !keys.iter().enumerate().any(|(j, k)| {
                k.is_some_and(|(cj, fj)| j != i && cj <= c && fj >= f && (cj < c || fj > f))
            })
        });
    }
}

/// Compile every shader on `machine` and summarise.
fn measure(
    label: &str,
    machine: &Machine,
    mul: u32,
    shaders: &[Shader],
    cost: &CostModel,
) -> Point {
    let mut results = Vec::with_capacity(shaders.len());
    // Cycles per resource that set them.
    let mut by: Vec<(Resource, u64)> = Vec::new();
    for s in shaders {
        match compile(&s.program, machine) {
            Ok(c) => {
                let mut cycles = 0u32;
                for sch in &c.schedules {
                    cycles += sch.ii;
                    let r = sch.ii_raised_by.unwrap_or(sch.ii_binding);
                    match by.iter_mut().find(|(x, _)| *x == r) {
                        Some((_, n)) => *n += u64::from(sch.ii),
                        None => by.push((r, u64::from(sch.ii))),
                    }
                }
                results.push(ShaderResult {
                    shader: s.name.clone(),
                    cycles: Some(cycles),
                    passes: c.schedules.len() as u32,
                    reason: None,
                });
            }
            Err(e) => results.push(ShaderResult {
                shader: s.name.clone(),
                cycles: None,
                passes: 0,
                reason: Some(e.to_string().lines().next().unwrap_or("").to_string()),
            }),
        }
    }
    let fitted: Vec<u32> = results.iter().filter_map(|r| r.cycles).collect();
    let total: u64 = fitted.iter().map(|&c| u64::from(c)).sum();
    let pes = f64::from(machine.processing_elements);
    let fragments_per_cycle = (total > 0).then(|| fitted.len() as f64 * pes / total as f64);
    // The most cycles; ties to the first resource in the order met.
    let top = by
        .iter()
        .fold(None::<(Resource, u64)>, |best, &(r, n)| match best {
            Some((_, m)) if m >= n => best,
            _ => Some((r, n)),
        });
    Point {
        label: label.to_string(),
        processing_elements: machine.processing_elements,
        issue_slots: machine.issue_slots,
        register_banks: machine.register_banks,
        registers_per_bank: machine.registers_per_bank,
        read_ports: machine.read_ports,
        write_ports: machine.write_ports,
        input_bus: machine.input_bus,
        output_bus: machine.output_bus,
        latency_mul: mul,
        cost: cost.cost(machine),
        fit: fitted.len(),
        shaders: shaders.len(),
        fragments_per_cycle,
        binding: top.map(|(r, _)| r.to_string()),
        binding_share: top.map(|(_, n)| n as f64 / total.max(1) as f64),
        passes: results.iter().map(|r| r.passes).sum(),
        pareto: false,
        results,
    }
}

/// Sweep `machines` over `shaders`: the table, with the Pareto front marked. `bar` ticks
/// once per machine.
pub fn explore(
    base: &Machine,
    sweep: &Sweep,
    shaders: &[Shader],
    cost: &CostModel,
    bar: &ProgressBar,
) -> Table {
    let built: Vec<(String, Built)> = sweep
        .combinations()
        .iter()
        .map(|c| build(base, c))
        .collect();
    let mut refused = Vec::new();
    let mut machines = Vec::new();
    for (label, b) in built {
        match b {
            Ok((m, mul)) => machines.push((label, m, mul)),
            Err(reason) => refused.push(RefusedMachine { label, reason }),
        }
    }
    let mut points: Vec<Point> = machines
        .par_iter()
        .map(|(label, m, mul)| {
            let p = measure(label, m, *mul, shaders, cost);
            bar.inc(1);
            p
        })
        .collect();
    mark_pareto(&mut points);
    Table {
        shaders: shaders.iter().map(|s| s.name.clone()).collect(),
        cost_model: *cost,
        points,
        refused,
    }
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// The table as CSV: one row per machine (refused machines are left out; the JSON lists
/// them), the shaders that do not fit named in the last column, `;`-separated.
pub fn csv(t: &Table) -> String {
    let mut s = String::from(
        "label,processing_elements,issue_slots,register_banks,registers_per_bank,read_ports,\
         write_ports,input_bus,output_bus,latency_mul,cost,fit,shaders,fragments_per_cycle,\
         binding,binding_share,passes,pareto,not_fitting\n",
    );
    for p in &t.points {
        let not: Vec<&str> = p
            .results
            .iter()
            .filter(|r| r.cycles.is_none())
            .map(|r| r.shader.as_str())
            .collect();
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            p.label,
            p.processing_elements,
            p.issue_slots,
            p.register_banks,
            p.registers_per_bank,
            p.read_ports,
            p.write_ports,
            p.input_bus,
            p.output_bus,
            p.latency_mul,
            p.cost,
            p.fit,
            p.shaders,
            opt(p.fragments_per_cycle.map(|x| format!("{x:.6}"))),
            opt(p.binding.as_deref()),
            opt(p.binding_share.map(|x| format!("{x:.3}"))),
            p.passes,
            p.pareto,
            not.join(";"),
        ));
    }
    s
}

/// The table's form, by the path's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TableForm {
    Csv,
    Json,
}

fn extension(path: &str) -> Option<String> {
    Path::new(path)
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
}

fn table_form(path: &str) -> Result<TableForm, Failure> {
    if path == "-" {
        return Ok(TableForm::Csv);
    }
    match extension(path).as_deref() {
        Some("csv") => Ok(TableForm::Csv),
        Some("json") => Ok(TableForm::Json),
        _ => Err(Failure::Usage(format!(
            "error: --table `{path}`: the file name must end in .csv or .json (or be `-` for CSV on standard output)"
        ))),
    }
}

/// true for PNG, false for SVG.
fn chart_is_png(path: &str) -> Result<bool, Failure> {
    if path == "-" {
        return Ok(false);
    }
    match extension(path).as_deref() {
        Some("png") => Ok(true),
        Some("svg") => Ok(false),
        _ => Err(Failure::Usage(format!(
            "error: -o `{path}`: the chart's file name must end in .png or .svg (or be `-` for SVG on standard output)"
        ))),
    }
}

fn usage(msg: String) -> Failure {
    Failure::Usage(format!("error: {msg}"))
}

/// The axis values from a sweep file's entry.
fn file_axis(axis: Axis, v: &AxisValue) -> Result<Vec<u32>, String> {
    let text = match v {
        AxisValue::One(n) => n.to_string(),
        AxisValue::Many(list) if list.is_empty() => return Err("the list is empty".into()),
        AxisValue::Many(list) => list
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(","),
        AxisValue::Text(s) => s.clone(),
    };
    parse_list(axis, &text)
}

/// The sweep, the shader paths (relative ones resolved against the sweep file), the
/// base machine path and the cost model, from the file and the command line.
struct Plan {
    sweep: Sweep,
    shader_paths: Vec<String>,
    machine: Option<String>,
    cost: CostModel,
}

fn plan(args: &ExploreArgs) -> Result<Plan, Failure> {
    let mut file = SweepFile::default();
    let mut dir = PathBuf::new();
    if let Some(path) = &args.sweep {
        let text = super::source::read_description(path)?;
        file = toml::from_str(&text).map_err(|e| {
            Failure::Error(format!(
                "error: {path}: {}",
                texshade_vm::toml_error::render(&text, &e).trim_end()
            ))
        })?;
        dir = Path::new(path)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
    }
    let resolve = |p: &str| -> String {
        if Path::new(p).is_absolute() {
            p.to_string()
        } else {
            dir.join(p).to_string_lossy().into_owned()
        }
    };
    let cli = [
        (Axis::Pes, &args.pes),
        (Axis::Slots, &args.slots),
        (Axis::Banks, &args.banks),
        (Axis::Registers, &args.registers),
        (Axis::ReadPorts, &args.ports),
        (Axis::WritePorts, &args.write_ports),
        (Axis::InputBus, &args.input_bus),
        (Axis::OutputBus, &args.output_bus),
        (Axis::LatencyMul, &args.latency_mul),
    ];
    let mut axes = Vec::new();
    for (axis, given) in cli {
        if let Some(text) = given {
            let values =
                parse_list(axis, text).map_err(|e| usage(format!("{}: {e}", axis.option())))?;
            axes.push((axis, values));
        } else if let Some(v) = file.sweep.get(axis) {
            let values = file_axis(axis, v).map_err(|e| {
                Failure::Error(format!(
                    "error: {}: [sweep] `{}`: {e}",
                    args.sweep.as_deref().unwrap_or(""),
                    axis.key()
                ))
            })?;
            axes.push((axis, values));
        }
    }
    let sweep = if axes.is_empty() {
        Sweep::default_axes()
    } else {
        Sweep { axes }
    };
    if sweep.size() > MAX_MACHINES {
        return Err(usage(format!(
            "the sweep has {} machines, more than {MAX_MACHINES}: narrow an axis",
            sweep.size()
        )));
    }
    let cost = file.cost.unwrap_or_default();
    cost.check().map_err(|e| {
        Failure::Error(format!(
            "error: {}: {e}",
            args.sweep.as_deref().unwrap_or("")
        ))
    })?;
    let shader_paths = if args.shaders.is_empty() {
        file.shaders
            .unwrap_or_default()
            .iter()
            .map(|p| resolve(p))
            .collect()
    } else {
        args.shaders.clone()
    };
    let machine = match &args.machine {
        Some(m) => Some(m.clone()),
        None => file.machine.as_deref().map(resolve),
    };
    Ok(Plan {
        sweep,
        shader_paths,
        machine,
        cost,
    })
}

/// The shaders, parsed and checked against the base machine's limits: a shader that is
/// not a valid program is an error (exit 1), not a point that does not fit.
fn load_shaders(paths: &[String], base: &Machine) -> Result<Vec<Shader>, Failure> {
    let limits = base.limits();
    if paths.is_empty() {
        return PAPER_SHADERS
            .iter()
            .map(|(name, text)| {
                front::parse(text, &limits)
                    .map(|(program, _)| Shader {
                        name: name.to_string(),
                        program,
                    })
                    .map_err(|d| {
                        Failure::Error(format!(
                            "error: the embedded shader {name}: {}",
                            d.first().map_or("", |d| d.message.as_str())
                        ))
                    })
            })
            .collect();
    }
    let mut seen = BTreeSet::new();
    paths
        .iter()
        .map(|p| {
            let source = Source::read(p)?;
            let (program, _) = source.program(&limits)?;
            let stem = Path::new(p)
                .file_stem()
                .map_or(p.clone(), |s| s.to_string_lossy().into_owned());
            // Two files of one stem are told apart by their paths.
            let name = if seen.insert(stem.clone()) {
                stem
            } else {
                p.clone()
            };
            Ok(Shader { name, program })
        })
        .collect()
}

/// Sweeps of this many compiles or more show a bar (on a terminal, without `--quiet`).
pub const LONG_SWEEP_COMPILES: usize = 200;

fn sweep_bar(machines: u64, compiles: usize, quiet: bool) -> ProgressBar {
    let show = !quiet && compiles >= LONG_SWEEP_COMPILES && std::io::stderr().is_terminal();
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(machines), ProgressDrawTarget::stderr());
    if let Ok(style) = ProgressStyle::with_template(
        "exploring [{bar:40}] {pos}/{len} machines, {elapsed} (about {eta} left)",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

pub fn run(args: &ExploreArgs) -> CmdResult {
    // The outputs' forms and places first: a bad name fails before any compile.
    let table_path = args.table.clone().unwrap_or_else(|| "-".to_string());
    let form = table_form(&table_path)?;
    let png = args.output.as_deref().map(chart_is_png).transpose()?;
    let plan = plan(args)?;
    let table_out = output::plan(&table_path)?;
    let chart_out = args.output.as_deref().map(output::plan).transpose()?;
    let mut inputs: Vec<&str> = plan.shader_paths.iter().map(String::as_str).collect();
    inputs.extend(args.sweep.as_deref());
    inputs.extend(plan.machine.as_deref());
    let outs: Vec<&output::Planned> = std::iter::once(&table_out)
        .chain(chart_out.as_ref())
        .collect();
    output::Planned::distinct(&outs, &inputs)?;

    let base = super::compile::machine(plan.machine.as_deref())?;
    let shaders = load_shaders(&plan.shader_paths, &base)?;
    let machines = plan.sweep.size();
    let bar = sweep_bar(machines as u64, machines * shaders.len(), args.quiet);
    let table = explore(&base, &plan.sweep, &shaders, &plan.cost, &bar);
    bar.finish_and_clear();
    if table.points.is_empty() {
        let why = table
            .refused
            .first()
            .map_or(String::new(), |r| format!(" ({}: {})", r.label, r.reason));
        return Err(Failure::Error(format!(
            "error: no machine to explore: every combination of the sweep was refused{why}"
        )));
    }
    if !args.quiet {
        summary(&table);
    }
    let mut batch = Batch::default();
    let text = match form {
        TableForm::Csv => csv(&table).into_bytes(),
        TableForm::Json => {
            let mut s = serde_json::to_string_pretty(&table)
                .map_err(|e| Failure::Error(format!("error: {e}")))?;
            s.push('\n');
            s.into_bytes()
        }
    };
    batch.add(table_out, text);
    if let (Some(out), Some(png)) = (chart_out, png) {
        let (png_bytes, svg, has_text) = super::tradeoff_chart::draw(&chart(&table))
            .map_err(|e| Failure::Error(format!("error: chart: {e}")))?;
        if !has_text && !args.quiet {
            eprintln!("note: no font found (set TEXSHADE_FONT): the chart has no text");
        }
        batch.add(out, if png { png_bytes } else { svg.into_bytes() });
    }
    batch.commit()
}

/// The table as the chart takes it.
fn chart(t: &Table) -> super::explore_chart::Table {
    super::explore_chart::Table {
        points: t
            .points
            .iter()
            .map(|p| super::explore_chart::Point {
                label: p.label.clone(),
                cost: p.cost,
                fragments_per_cycle: p.fragments_per_cycle,
                complete: p.complete(),
                pareto: p.pareto,
                binding: p.binding.clone(),
            })
            .collect(),
        shaders: t.shaders.len(),
        refused: t.refused.len(),
        weights: [
            t.cost_model.slot,
            t.cost_model.register_port,
            t.cost_model.bus,
        ],
    }
}

/// What the sweep found, on standard error: the counts, the machines that are no
/// machine, the shaders that fit nowhere, and the Pareto front.
fn summary(t: &Table) {
    let complete = t.points.iter().filter(|p| p.complete()).count();
    eprintln!(
        "{} machines x {} shaders: every shader fits on {complete} machines",
        t.points.len() + t.refused.len(),
        t.shaders.len()
    );
    for r in &t.refused {
        eprintln!("refused machine {}: {}", r.label, r.reason);
    }
    for (k, name) in t.shaders.iter().enumerate() {
        let misses: Vec<&Point> = t
            .points
            .iter()
            .filter(|p| p.results[k].cycles.is_none())
            .collect();
        if let Some(first) = misses.first() {
            eprintln!(
                "{name} does not fit {} of {} machines (e.g. {}: {})",
                misses.len(),
                t.points.len(),
                first.label,
                first.results[k].reason.as_deref().unwrap_or("")
            );
        }
    }
    let mut front: Vec<&Point> = t.points.iter().filter(|p| p.pareto).collect();
    front.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    for p in front {
        eprintln!(
            "front: {:<32} cost {:>7} {:.4} fragments/cycle, bound by {} ({:.0}%)",
            p.label,
            p.cost,
            p.fragments_per_cycle.unwrap_or(0.0),
            p.binding.as_deref().unwrap_or("-"),
            100.0 * p.binding_share.unwrap_or(0.0)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(cost: f64, fpc: Option<f64>, fit: usize) -> Point {
        Point {
            label: String::new(),
            processing_elements: 4,
            issue_slots: 4,
            register_banks: 8,
            registers_per_bank: 8,
            read_ports: 1,
            write_ports: 1,
            input_bus: 1,
            output_bus: 1,
            latency_mul: 1,
            cost,
            fit,
            shaders: 2,
            fragments_per_cycle: fpc,
            binding: None,
            binding_share: None,
            passes: 0,
            pareto: false,
            results: Vec::new(),
        }
    }

    #[test]
    fn the_front_keeps_the_undominated_complete_points() {
        let mut p = vec![
            point(100.0, Some(0.1), 2),
            point(200.0, Some(0.3), 2),
            point(300.0, Some(0.2), 2), // dominated by the second
            point(200.0, Some(0.3), 2), // equal to the second: both on the front
            point(50.0, Some(0.9), 1),  // faster and cheaper, but not every shader fits
            point(400.0, Some(0.5), 2),
            point(150.0, Some(0.1), 2), // as fast as the first, dearer
            point(10.0, None, 0),
        ];
        mark_pareto(&mut p);
        let front: Vec<bool> = p.iter().map(|p| p.pareto).collect();
        assert_eq!(front, [true, true, false, true, false, true, false, false]);
    }

    #[test]
    fn lists_take_values_and_ranges() {
        assert_eq!(parse_list(Axis::Slots, "2,4,8").unwrap(), [2, 4, 8]);
        assert_eq!(parse_list(Axis::Slots, "1..4").unwrap(), [1, 2, 3, 4]);
        assert_eq!(parse_list(Axis::Slots, "2..9:3, 4").unwrap(), [2, 4, 5, 8]);
        assert_eq!(parse_list(Axis::Pes, "4").unwrap(), [4]);
        let err = |a, s| parse_list(a, s).unwrap_err();
        assert!(err(Axis::Slots, "0").contains("out of range (must be 1..=64)"));
        assert!(err(Axis::Registers, "200").contains("1..=128"));
        assert!(err(Axis::Slots, "4..2").contains("empty"));
        assert!(err(Axis::Slots, "a").contains("not a whole number"));
        assert!(err(Axis::Slots, "1..4:0").contains("out of range"));
        assert!(err(Axis::Slots, "").contains("empty"));
        assert!(err(Axis::LatencyMul, "17").contains("1..=16"));
    }

    #[test]
    fn a_combination_beyond_the_bytecode_is_refused_and_others_build() {
        let base = Machine::default();
        let (label, m) = build(&base, &[(Axis::Banks, 16), (Axis::Registers, 32)]);
        assert!(label.contains("b16x32"));
        assert!(m.unwrap_err().contains("512"));
        let (_, m) = build(&base, &[(Axis::LatencyMul, 2), (Axis::Slots, 8)]);
        let (m, mul) = m.unwrap();
        assert_eq!((m.issue_slots, mul, m.latency.multiply_add), (8, 2, 6));
        let (_, m) = build(&base, &[(Axis::LatencyMul, 16)]);
        assert!(m.is_ok());
        let (_, m) = build(
            &Machine {
                latency: texshade_compiler::machine::Latencies {
                    simple: 5,
                    multiply: 5,
                    multiply_add: 5,
                },
                ..base
            },
            &[(Axis::LatencyMul, 16)],
        );
        assert!(m.unwrap_err().contains("latency.simple"));
    }

    #[test]
    fn the_cost_of_the_default_machine() {
        // 4 x (4 slots x 64 + 64 registers x 2 ports) + 2 bus samples x 64.
        assert_eq!(CostModel::default().cost(&Machine::default()), 1664.0);
    }

    #[test]
    fn sweeps_combine_every_axis() {
        let s = Sweep {
            axes: vec![(Axis::Slots, vec![2, 4]), (Axis::Banks, vec![4, 8, 16])],
        };
        assert_eq!(s.size(), 6);
        let c = s.combinations();
        assert_eq!(c.len(), 6);
        assert_eq!(c[0], [(Axis::Slots, 2), (Axis::Banks, 4)]);
        assert_eq!(c[5], [(Axis::Slots, 4), (Axis::Banks, 16)]);
    }
}
