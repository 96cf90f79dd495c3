//! The disassembler and the assembler: a text form of the bytecode that round-trips
//! (`assemble(&disassemble(bc)) == bc`).
//!
//! ```text
//! texshade bytecode 1
//! machine banks 8 regs 8 latency 1 2 3 input 1
//! texture a
//! texture shadow depth
//! param tint
//! stage fig2 ii 20 length 14
//!   const b7r7 = 0.5
//!   param b6r7 = tint.r
//!   input @0 texture a set 0 -> b0r0 b1r0 b2r0 -
//!   input @4 texcoord stage 0 result 1 -> b0r1 - - -
//!   @3 mul.s0 b0r2, b0r0, b1r0 | sub.raw b1r2, b7r7, b2r0
//!   result @13 -> b0r3 b1r3 b2r3 -
//! end
//! output 0
//! ```
//!
//! A stage whose kernel is unrolled (modulo variable expansion, version 2) lists the
//! registers of each further copy after its results, in copy 0's order and shape:
//!
//! ```text
//!   copy 1 input 0 -> b0r4 b1r4 b2r4 -
//!   copy 1 @3 b0r5, b0r4, b1r4 | b1r5, b7r7, b2r4
//!   copy 1 result 0 -> b0r3 b1r3 b2r3 -
//! ```
//!
//! Registers are written `b<bank>r<index>`. An op's suffix is its shift (`.s1`, `.s-2`) or
//! `.raw` for an unclamped intermediate. Constants print in Rust's shortest round-trip form,
//! or as `0x<bits>` when they are not finite.

use std::fmt::Write;

use super::{
    Bundle, Bytecode, Coords, Input, InputSource, Latencies, Opcode, Output, Reg, SlotOp, Stage,
    StageCopy, VERSION, VERSION_EXPANDED,
};
use crate::program::COMPONENTS;
use crate::value::Shift;

fn reg_text(bc: &Bytecode, r: Reg) -> String {
    let (bank, idx) = bc.bank_of(r);
    format!("b{bank}r{idx}")
}

fn regs_text(bc: &Bytecode, regs: &[Option<Reg>; 4]) -> String {
    regs.iter()
        .map(|r| r.map_or("-".to_string(), |r| reg_text(bc, r)))
        .collect::<Vec<_>>()
        .join(" ")
}

fn coords_text(c: Coords) -> String {
    match c {
        Coords::Set(k) => format!("set {k}"),
        Coords::Stage { stage, index } => format!("stage {stage} result {index}"),
    }
}

fn float_text(v: f32) -> String {
    if v.is_finite() {
        format!("{v:?}")
    } else {
        format!("0x{:08x}", v.to_bits())
    }
}

/// The text form of `bc`.
pub fn disassemble(bc: &Bytecode) -> String {
    let mut out = String::new();
    let l = bc.latencies;
    let _ = writeln!(out, "texshade bytecode {}", bc.version());
    let _ = writeln!(
        out,
        "machine banks {} regs {} latency {} {} {} input {}",
        bc.banks, bc.regs_per_bank, l.simple, l.multiply, l.multiply_add, l.input
    );
    for (name, depth) in &bc.textures {
        let _ = writeln!(out, "texture {name}{}", if *depth { " depth" } else { "" });
    }
    for name in &bc.params {
        let _ = writeln!(out, "param {name}");
    }
    for s in &bc.stages {
        let _ = writeln!(out, "stage {} ii {} length {}", s.name, s.ii, s.length);
        for (r, v) in &s.consts {
            let _ = writeln!(out, "  const {} = {}", reg_text(bc, *r), float_text(*v));
        }
        for (r, p, c) in &s.params {
            let name = bc.params.get(*p as usize).map_or("?", |s| s);
            let _ = writeln!(
                out,
                "  param {} = {name}.{}",
                reg_text(bc, *r),
                COMPONENTS[*c as usize & 3]
            );
        }
        for inp in &s.inputs {
            let src = match inp.source {
                InputSource::Texture { tex, coords } => {
                    let name = bc.textures.get(tex as usize).map_or("?", |t| &t.0);
                    format!("texture {name} {}", coords_text(coords))
                }
                InputSource::TexCoord(c) => format!("texcoord {}", coords_text(c)),
                InputSource::Depth(c) => format!("depth {}", coords_text(c)),
                InputSource::Lighting(l) => format!("lighting {l}"),
                InputSource::Color => "color".to_string(),
            };
            let _ = writeln!(
                out,
                "  input @{} {src} -> {}",
                inp.arrival,
                regs_text(bc, &inp.regs)
            );
        }
        for b in &s.bundles {
            let ops: Vec<String> = b
                .ops
                .iter()
                .map(|op| {
                    let suffix = op.shift.map_or("raw".to_string(), |s| format!("s{s}"));
                    let srcs: Vec<String> = op.src[..op.opcode.arity()]
                        .iter()
                        .map(|r| reg_text(bc, *r))
                        .collect();
                    format!(
                        "{}.{suffix} {}, {}",
                        op.opcode.mnemonic(),
                        reg_text(bc, op.dst),
                        srcs.join(", ")
                    )
                })
                .collect();
            let _ = writeln!(out, "  @{} {}", b.cycle, ops.join(" | "));
        }
        for r in &s.results {
            let _ = writeln!(out, "  result @{} -> {}", r.cycle, regs_text(bc, &r.regs));
        }
        for (j, c) in s.copies.iter().enumerate() {
            copy_text(bc, s, j + 1, c, &mut out);
        }
        let _ = writeln!(out, "end");
    }
    let _ = writeln!(out, "output {}", bc.output);
    out
}

/// The lines of copy `j` of `s`'s kernel.
fn copy_text(bc: &Bytecode, s: &Stage, j: usize, c: &StageCopy, out: &mut String) {
    for (i, regs) in c.inputs.iter().enumerate() {
        let _ = writeln!(out, "  copy {j} input {i} -> {}", regs_text(bc, regs));
    }
    for (b, regs) in s.bundles.iter().zip(&c.ops) {
        let ops: Vec<String> = b
            .ops
            .iter()
            .zip(regs)
            .map(|(op, (dst, src))| {
                std::iter::once(dst)
                    .chain(&src[..op.opcode.arity()])
                    .map(|r| reg_text(bc, *r))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .collect();
        let _ = writeln!(out, "  copy {j} @{} {}", b.cycle, ops.join(" | "));
    }
    for (i, regs) in c.results.iter().enumerate() {
        let _ = writeln!(out, "  copy {j} result {i} -> {}", regs_text(bc, regs));
    }
}

/// An assembler error: 1-based line and the reason.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AsmError {
    pub line: usize,
    pub reason: String,
}

impl std::fmt::Display for AsmError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: {}", self.line, self.reason)
    }
}

impl std::error::Error for AsmError {}

struct Asm {
    banks: u8,
    regs_per_bank: u8,
    line: usize,
}

type A<T> = Result<T, AsmError>;

impl Asm {
    fn err<T>(&self, reason: impl Into<String>) -> A<T> {
        Err(AsmError {
            line: self.line,
            reason: reason.into(),
        })
    }
    fn num<T: std::str::FromStr>(&self, s: Option<&str>, what: &str) -> A<T> {
        match s.and_then(|s| s.parse().ok()) {
            Some(v) => Ok(v),
            None => self.err(format!("expected {what}, found `{}`", s.unwrap_or(""))),
        }
    }
    fn reg(&self, s: &str) -> A<Reg> {
        let s = s.trim().trim_end_matches(',');
        let parsed = s
            .strip_prefix('b')
            .and_then(|s| s.split_once('r'))
            .and_then(|(b, r)| Some((b.parse::<u8>().ok()?, r.parse::<u8>().ok()?)));
        match parsed {
            Some((b, r)) if b < self.banks && r < self.regs_per_bank => {
                Ok(Reg(b * self.regs_per_bank + r))
            }
            _ => self.err(format!("bad register `{s}`")),
        }
    }
    fn regs(&self, words: &[&str]) -> A<[Option<Reg>; 4]> {
        if words.len() != 4 {
            return self.err("expected four registers or `-`");
        }
        let mut regs = [None; 4];
        for (slot, w) in regs.iter_mut().zip(words) {
            if *w != "-" {
                *slot = Some(self.reg(w)?);
            }
        }
        Ok(regs)
    }
    fn cycle(&self, s: Option<&str>) -> A<u16> {
        match s
            .and_then(|s| s.strip_prefix('@'))
            .and_then(|s| s.parse().ok())
        {
            Some(c) => Ok(c),
            None => self.err(format!("expected @cycle, found `{}`", s.unwrap_or(""))),
        }
    }
    fn coords(&self, w: &[&str]) -> A<Coords> {
        match w {
            ["set", k] => Ok(Coords::Set(self.num(Some(k), "a coordinate set")?)),
            ["stage", s, "result", i] => Ok(Coords::Stage {
                stage: self.num(Some(s), "a stage index")?,
                index: self.num(Some(i), "a result index")?,
            }),
            _ => self.err("expected `set K` or `stage S result I`"),
        }
    }
    fn float(&self, s: &str) -> A<f32> {
        if let Some(hex) = s.strip_prefix("0x") {
            return match u32::from_str_radix(hex, 16) {
                Ok(bits) => Ok(f32::from_bits(bits)),
                Err(_) => self.err(format!("bad float bits `{s}`")),
            };
        }
        self.num(Some(s), "a number")
    }
}

/// Parse the text form back into bytecode. The result is not validated beyond the
/// syntax: encode it and [`decode`](fn@super::decode) it to check it.
pub fn assemble(src: &str) -> Result<Bytecode, AsmError> {
    let mut asm = Asm {
        banks: 0,
        regs_per_bank: 0,
        line: 0,
    };
    let mut bc = Bytecode {
        banks: 0,
        regs_per_bank: 0,
        latencies: Latencies::default(),
        textures: Vec::new(),
        params: Vec::new(),
        stages: Vec::new(),
        output: 0,
    };
    let mut stage: Option<Stage> = None;
    for (i, line) in src.lines().enumerate() {
        asm.line = i + 1;
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        match (stage.as_mut(), words.as_slice()) {
            (None, ["texshade", "bytecode", v]) => {
                if *v != VERSION.to_string() && *v != VERSION_EXPANDED.to_string() {
                    return asm.err(format!(
                        "version {v}, this build reads {VERSION} and {VERSION_EXPANDED}"
                    ));
                }
            }
            (None, ["machine", "banks", b, "regs", r, "latency", s, m, ma, "input", inp]) => {
                bc.banks = asm.num(Some(b), "a bank count")?;
                bc.regs_per_bank = asm.num(Some(r), "a register count")?;
                if bc.banks as usize * bc.regs_per_bank as usize > super::MAX_REGISTERS {
                    return asm.err(format!("more than {} registers", super::MAX_REGISTERS));
                }
                asm.banks = bc.banks;
                asm.regs_per_bank = bc.regs_per_bank;
                bc.latencies = Latencies {
                    simple: asm.num(Some(s), "a latency")?,
                    multiply: asm.num(Some(m), "a latency")?,
                    multiply_add: asm.num(Some(ma), "a latency")?,
                    input: asm.num(Some(inp), "a latency")?,
                };
            }
            (None, ["texture", name]) => bc.textures.push((name.to_string(), false)),
            (None, ["texture", name, "depth"]) => bc.textures.push((name.to_string(), true)),
            (None, ["param", name]) => bc.params.push(name.to_string()),
            (None, ["stage", name, "ii", ii, "length", len]) => {
                stage = Some(Stage {
                    name: name.to_string(),
                    ii: asm.num(Some(ii), "an II")?,
                    length: asm.num(Some(len), "a length")?,
                    inputs: Vec::new(),
                    consts: Vec::new(),
                    params: Vec::new(),
                    bundles: Vec::new(),
                    results: Vec::new(),
                    copies: Vec::new(),
                });
            }
            (None, ["output", o]) => bc.output = asm.num(Some(o), "a stage index")?,
            (Some(s), ["end"]) => {
                let whole = |c: &StageCopy| {
                    c.inputs.len() == s.inputs.len()
                        && c.ops.len() == s.bundles.len()
                        && c.results.len() == s.results.len()
                };
                if let Some(j) = s.copies.iter().position(|c| !whole(c)) {
                    return asm.err(format!("copy {} of the kernel is incomplete", j + 1));
                }
                if let Some(s) = stage.take() {
                    bc.stages.push(s);
                }
            }
            (Some(s), ["copy", j, rest @ ..]) => asm_copy(&asm, s, j, rest, line)?,
            (Some(s), ["const", r, "=", v]) => s.consts.push((asm.reg(r)?, asm.float(v)?)),
            (Some(s), ["param", r, "=", pc]) => {
                let Some((name, comp)) = pc.rsplit_once('.') else {
                    return asm.err("expected NAME.c");
                };
                let Some(p) = bc.params.iter().position(|n| n == name) else {
                    return asm.err(format!("unknown param `{name}`"));
                };
                let Some(c) = COMPONENTS.iter().position(|c| c.to_string() == comp) else {
                    return asm.err(format!("bad component `{comp}`"));
                };
                s.params.push((asm.reg(r)?, p as u16, c as u8));
            }
            (Some(s), ["input", at, rest @ ..]) => {
                let arrival = asm.cycle(Some(at))?;
                let Some(arrow) = rest.iter().position(|w| *w == "->") else {
                    return asm.err("expected `->` and four registers");
                };
                let (what, regs) = (&rest[..arrow], &rest[arrow + 1..]);
                let source = match what {
                    ["texture", name, c @ ..] => {
                        let Some(t) = bc.textures.iter().position(|t| t.0 == *name) else {
                            return asm.err(format!("unknown texture `{name}`"));
                        };
                        InputSource::Texture {
                            tex: t as u16,
                            coords: asm.coords(c)?,
                        }
                    }
                    ["texcoord", c @ ..] => InputSource::TexCoord(asm.coords(c)?),
                    ["depth", c @ ..] => InputSource::Depth(asm.coords(c)?),
                    ["lighting", l] => InputSource::Lighting(asm.num(Some(l), "a light")?),
                    ["color"] => InputSource::Color,
                    _ => return asm.err("unknown input source"),
                };
                s.inputs.push(Input {
                    source,
                    arrival,
                    regs: asm.regs(regs)?,
                });
            }
            (Some(s), ["result", at, "->", regs @ ..]) => {
                let cycle = asm.cycle(Some(at))?;
                s.results.push(Output {
                    cycle,
                    regs: asm.regs(regs)?,
                });
            }
            (Some(s), [at, ..]) if at.starts_with('@') => {
                let cycle = asm.cycle(Some(at))?;
                let body = line[at.len()..].trim();
                let mut ops = Vec::new();
                for text in body.split('|') {
                    ops.push(asm_op(&asm, text.trim())?);
                }
                s.bundles.push(Bundle { cycle, ops });
            }
            _ => return asm.err(format!("cannot read `{line}`")),
        }
    }
    if stage.is_some() {
        return asm.err("missing `end`");
    }
    Ok(bc)
}

/// A `copy J ...` line of stage `s`: copy `J`'s registers of the next input, bundle or
/// result, in copy 0's order and shape.
fn asm_copy(asm: &Asm, s: &mut Stage, j: &str, rest: &[&str], line: &str) -> A<()> {
    let j: usize = asm.num(Some(j), "a copy number")?;
    if j == 0 || j > s.copies.len() + 1 {
        return asm.err(format!(
            "copy {j} after {} copies (copies are numbered from 1, in order)",
            s.copies.len()
        ));
    }
    if j == s.copies.len() + 1 {
        s.copies.push(StageCopy {
            inputs: Vec::new(),
            ops: Vec::new(),
            results: Vec::new(),
        });
    }
    let c = &mut s.copies[j - 1];
    let like = |regs: &[Option<Reg>; 4], got: [Option<Reg>; 4]| -> A<[Option<Reg>; 4]> {
        if regs.map(|r| r.is_some()) == got.map(|r| r.is_some()) {
            Ok(got)
        } else {
            asm.err("a copy's registers must be present where copy 0's are")
        }
    };
    match rest {
        ["input", i, "->", regs @ ..] => {
            let i: usize = asm.num(Some(i), "an input index")?;
            let Some(base) = s.inputs.get(i).filter(|_| i == c.inputs.len()) else {
                return asm.err(format!("copy {j}: input {i} out of order"));
            };
            c.inputs.push(like(&base.regs, asm.regs(regs)?)?);
        }
        ["result", i, "->", regs @ ..] => {
            let i: usize = asm.num(Some(i), "a result index")?;
            let Some(base) = s.results.get(i).filter(|_| i == c.results.len()) else {
                return asm.err(format!("copy {j}: result {i} out of order"));
            };
            c.results.push(like(&base.regs, asm.regs(regs)?)?);
        }
        [at, ..] if at.starts_with('@') => {
            let cycle = asm.cycle(Some(at))?;
            let Some(base) = s.bundles.get(c.ops.len()).filter(|b| b.cycle == cycle) else {
                return asm.err(format!("copy {j}: no bundle @{cycle} next in copy 0"));
            };
            let body = line[line.find(at).unwrap_or(0) + at.len()..].trim();
            let texts: Vec<&str> = body.split('|').map(str::trim).collect();
            if texts.len() != base.ops.len() {
                return asm.err(format!(
                    "copy {j} @{cycle}: {} ops, copy 0 has {}",
                    texts.len(),
                    base.ops.len()
                ));
            }
            let mut ops = Vec::with_capacity(texts.len());
            for (op, text) in base.ops.iter().zip(texts) {
                let regs: Vec<&str> = text.split(',').map(str::trim).collect();
                if regs.len() != 1 + op.opcode.arity() {
                    return asm.err(format!(
                        "copy {j} @{cycle}: `{}` takes a destination and {} source(s)",
                        op.opcode.mnemonic(),
                        op.opcode.arity()
                    ));
                }
                let dst = asm.reg(regs[0])?;
                let mut src = [Reg(0); 3];
                for (k, r) in regs[1..].iter().enumerate() {
                    src[k] = asm.reg(r)?;
                }
                for k in op.opcode.arity()..3 {
                    src[k] = src[0];
                }
                ops.push((dst, src));
            }
            c.ops.push(ops);
        }
        _ => return asm.err(format!("cannot read `{line}`")),
    }
    Ok(())
}

fn asm_op(asm: &Asm, text: &str) -> A<SlotOp> {
    let Some((head, operands)) = text.split_once(' ') else {
        return asm.err(format!("bad op `{text}`"));
    };
    let Some((mnemonic, suffix)) = head.split_once('.') else {
        return asm.err(format!("op `{head}` needs a .sN or .raw suffix"));
    };
    let Some(opcode) = Opcode::from_mnemonic(mnemonic) else {
        return asm.err(format!("unknown opcode `{mnemonic}`"));
    };
    let shift = if suffix == "raw" {
        None
    } else {
        let n: i32 = asm.num(suffix.strip_prefix('s'), "a shift")?;
        match Shift::new(n) {
            Some(s) => Some(s),
            None => return asm.err(format!("shift {n} out of range")),
        }
    };
    let regs: Vec<&str> = operands.split(',').map(str::trim).collect();
    if regs.len() != 1 + opcode.arity() {
        return asm.err(format!(
            "`{mnemonic}` takes a destination and {} source(s)",
            opcode.arity()
        ));
    }
    let dst = asm.reg(regs[0])?;
    let mut src = [Reg(0); 3];
    for (i, r) in regs[1..].iter().enumerate() {
        src[i] = asm.reg(r)?;
    }
    for i in opcode.arity()..3 {
        src[i] = src[0];
    }
    Ok(SlotOp {
        opcode,
        shift,
        dst,
        src,
    })
}
