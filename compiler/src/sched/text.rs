//! The text and JSON forms of a [`Schedule`], both stable (golden-testable).
//!
//! The text form follows llvm-mca's `-timeline` view: a summary block, the preload table,
//! a cycle x slot table of one fragment (a ruler line every 10 cycles, the bus transfers
//! in the last column), and a resource-pressure table per II. In the table an op reads
//! `dst = op srcs`, with the result rule's shift as `<<n` / `>>n` and `~` marking a raw
//! intermediate (no clamp). `in k -> regs` is the transfer of input `k` (its components
//! land the next cycle), `out k <- regs` the transfer of result `k`.

use std::collections::BTreeSet;
use std::fmt::Write;

use super::{PreloadValue, Reg, Schedule, ScheduledOp};
use texshade_vm::program::COMPONENTS;

fn op_text(o: &ScheduledOp) -> String {
    let shift = match o.shift {
        None => "~".to_string(),
        Some(0) => String::new(),
        Some(s) if s > 0 => format!("<<{s}"),
        Some(s) => format!(">>{}", -i32::from(s)),
    };
    let srcs: Vec<String> = o.srcs.iter().map(Reg::to_string).collect();
    format!("{} = {}{} {}", o.dst, o.op.name(), shift, srcs.join(", "))
}

fn regs_text(regs: impl Iterator<Item = Option<Reg>>) -> String {
    regs.map(|r| r.map_or("-".to_string(), |r| r.to_string()))
        .collect::<Vec<_>>()
        .join(" ")
}

fn pct(part: f64, whole: f64) -> String {
    if whole > 0.0 {
        format!("{:.1}%", 100.0 * part / whole)
    } else {
        "-".into()
    }
}

impl Schedule {
    /// Per bank: distinct registers read per cycle, summed over the fragment; writes.
    fn port_uses(&self) -> (Vec<u32>, Vec<u32>) {
        let banks = self.machine.register_banks as usize;
        let mut reads = vec![0u32; banks];
        let mut writes = vec![0u32; banks];
        for c in 0..self.length {
            let mut regs: BTreeSet<Reg> = BTreeSet::new();
            for b in self.bundles.iter().filter(|b| b.cycle == c) {
                regs.extend(b.ops.iter().flat_map(|o| o.srcs.iter().copied()));
            }
            for o in self.outputs.iter().filter(|o| o.cycle == c) {
                regs.extend(o.components.iter().flatten().copied());
            }
            for r in regs {
                if let Some(x) = reads.get_mut(r.bank as usize) {
                    *x += 1;
                }
            }
        }
        let dsts = self
            .bundles
            .iter()
            .flat_map(|b| b.ops.iter().map(|o| o.dst))
            .chain(
                self.arrivals
                    .iter()
                    .flat_map(|a| a.components.iter().map(|c| c.1)),
            );
        for r in dsts {
            if let Some(x) = writes.get_mut(r.bank as usize) {
                *x += 1;
            }
        }
        (reads, writes)
    }

    fn summary(&self, out: &mut String) {
        let m = &self.machine;
        let ops: usize = self.bundles.iter().map(|b| b.ops.len()).sum();
        let _ = writeln!(out, "schedule {} on machine {m}", self.stage);
        let raised = self
            .ii_raised_by
            .map_or(String::new(), |r| format!(", raised by {r}"));
        let _ = writeln!(
            out,
            "  II                {:>4} cycles per fragment per PE (lower bound {}, bound by {}{raised})",
            self.ii, self.ii_lower_bound, self.ii_binding
        );
        let bounds: Vec<String> = self
            .ii_bounds
            .iter()
            .map(|b| format!("{} {}", b.resource, b.cycles))
            .collect();
        let _ = writeln!(out, "  II bounds         {}", bounds.join(", "));
        let _ = writeln!(
            out,
            "  length            {:>4} cycles (lower bound {})",
            self.length, self.length_lower_bound
        );
        let _ = writeln!(
            out,
            "  registers         {:>4} live at peak (MaxLive), {} used of {}",
            self.registers,
            self.registers_used,
            m.registers()
        );
        if let Some(e) = &self.expansion {
            let _ = writeln!(
                out,
                "  unroll            {:>4} copies of the kernel (modulo variable expansion: fragment f runs copy f mod {}; the {} registers used are all copies')",
                e.unroll, e.unroll, self.registers_used
            );
        } else if let Some(why) = &self.expansion_refused {
            let _ = writeln!(
                out,
                "  unroll               1 (modulo variable expansion refused {why}; II raised instead)"
            );
        }
        let _ = writeln!(out, "  passes            {:>4}", self.passes);
        let slots = f64::from(self.ii) * f64::from(m.issue_slots);
        let _ = writeln!(
            out,
            "  slot utilisation  {:>6} ({ops} ops in {} x {} slots)",
            pct(ops as f64, slots),
            self.ii,
            m.issue_slots
        );
        let _ = writeln!(
            out,
            "  throughput        {:.3} fragments per cycle ({} PEs / II {}); {} fragments in flight per PE",
            self.fragments_per_cycle,
            m.processing_elements,
            self.ii,
            self.length.div_ceil(self.ii.max(1))
        );
    }

    fn preload_table(&self, out: &mut String) {
        if self.preloads.is_empty() {
            return;
        }
        let _ = writeln!(out, "\npreloads (loaded when the shader is bound)");
        for p in &self.preloads {
            let what = match p.value {
                PreloadValue::Const { index, value } => format!("const {index} ({value:?})"),
                PreloadValue::Param { param, comp } => {
                    format!("param {param}.{}", COMPONENTS[comp as usize & 3])
                }
            };
            let _ = writeln!(out, "  {} = {what}", p.reg);
        }
    }

    fn timeline(&self, out: &mut String) {
        let slots = self.machine.issue_slots as usize;
        let mut cells: Vec<Vec<String>> =
            vec![vec![String::new(); slots + 1]; self.length as usize];
        for b in &self.bundles {
            for o in &b.ops {
                if let Some(c) = cells
                    .get_mut(b.cycle as usize)
                    .and_then(|r| r.get_mut(o.slot as usize))
                {
                    *c = op_text(o);
                }
            }
        }
        let mut bus = |cycle: u32, text: String| {
            if let Some(c) = cells.get_mut(cycle as usize).and_then(|r| r.last_mut()) {
                if !c.is_empty() {
                    c.push_str("; ");
                }
                c.push_str(&text);
            }
        };
        for a in &self.arrivals {
            bus(
                a.cycle,
                format!(
                    "in {} -> {}",
                    a.input,
                    regs_text(a.components.iter().map(|c| Some(c.1)))
                ),
            );
        }
        for o in &self.outputs {
            bus(
                o.cycle,
                format!(
                    "out {} <- {}",
                    o.result,
                    regs_text(o.components.iter().copied())
                ),
            );
        }
        let mut width = vec![0usize; slots + 1];
        for (k, w) in width.iter_mut().enumerate() {
            let head = if k < slots {
                format!("slot {k}")
            } else {
                "bus".into()
            };
            *w = cells
                .iter()
                .map(|r| r[k].len())
                .chain([head.len()])
                .max()
                .unwrap_or(0);
        }
        let _ = writeln!(
            out,
            "\ntimeline (one fragment; the next starts II = {} cycles later)",
            self.ii
        );
        let mut head = format!("{:>5} ", "cycle");
        for (k, w) in width.iter().enumerate() {
            let name = if k < slots {
                format!("slot {k}")
            } else {
                "bus".into()
            };
            let _ = write!(head, "| {name:<w$} ");
        }
        let total = head.trim_end().len();
        let _ = writeln!(out, "{}", head.trim_end());
        for (c, row) in cells.iter().enumerate() {
            if c % 10 == 0 {
                let label = format!("{c:->5}-");
                let _ = writeln!(
                    out,
                    "{label}{}",
                    "-".repeat(total.saturating_sub(label.len()))
                );
            }
            let mut line = format!("{c:>5} ");
            for (k, w) in width.iter().enumerate() {
                let _ = write!(line, "| {:<w$} ", row[k]);
            }
            let _ = writeln!(out, "{}", line.trim_end());
        }
    }

    fn pressure(&self, out: &mut String) {
        let m = &self.machine;
        let ii = f64::from(self.ii);
        let ops: usize = self.bundles.iter().map(|b| b.ops.len()).sum();
        let _ = writeln!(out, "\nresource pressure per II = {} cycles", self.ii);
        let _ = writeln!(
            out,
            "  {:<16} {:>6} {:>9} {:>7}",
            "resource", "uses", "capacity", "busy"
        );
        let mut row = |name: String, uses: f64, cap: f64| {
            let _ = writeln!(out, "  {name:<16} {uses:>6} {cap:>9} {:>7}", pct(uses, cap));
        };
        row(
            "issue slots".into(),
            ops as f64,
            ii * f64::from(m.issue_slots),
        );
        let (reads, writes) = self.port_uses();
        for b in 0..m.register_banks as usize {
            row(
                format!("bank {b} read"),
                f64::from(reads[b]),
                ii * f64::from(m.read_ports),
            );
            row(
                format!("bank {b} write"),
                f64::from(writes[b]),
                ii * f64::from(m.write_ports),
            );
        }
        // A transfer occupies the bus in one cycle per PE (SPEC section 3).
        let pes = f64::from(m.processing_elements);
        row(
            "input bus".into(),
            self.arrivals.len() as f64 * pes,
            ii * f64::from(m.input_bus),
        );
        row(
            "output bus".into(),
            self.outputs.len() as f64 * pes,
            ii * f64::from(m.output_bus),
        );
    }

    /// The human-readable timeline.
    pub fn text(&self) -> String {
        let mut out = String::new();
        self.summary(&mut out);
        self.preload_table(&mut out);
        self.timeline(&mut out);
        self.pressure(&mut out);
        out
    }

    /// The JSON form: every field of the schedule, pretty-printed.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }
}
