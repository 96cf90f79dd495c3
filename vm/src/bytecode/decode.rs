//! Bytes -> bytecode, validating everything.
//!
//! Every count is checked against the bytes that remain before anything is allocated,
//! every index against what it indexes, so arbitrary input gives a [`DecodeError`] with
//! the byte offset and the reason, never a panic, an out-of-bounds read or a huge
//! allocation.

use std::fmt;

use super::{
    Bundle, Bytecode, Coords, Input, InputSource, Latencies, Opcode, Output, Reg, SlotOp, Stage,
    StageCopy, MAGIC, VERSION, VERSION_EXPANDED,
};
use crate::value::Shift;

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DecodeError {
    pub offset: usize,
    pub reason: String,
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "corrupt bytecode at byte {}: {}",
            self.offset, self.reason
        )
    }
}

impl std::error::Error for DecodeError {}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

type R<T> = Result<T, DecodeError>;

impl<'a> Reader<'a> {
    fn fail<T>(&self, reason: impl Into<String>) -> R<T> {
        Err(DecodeError {
            offset: self.at,
            reason: reason.into(),
        })
    }
    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        match self.bytes.get(self.at..self.at.saturating_add(n)) {
            Some(s) if self.at.checked_add(n).is_some() => {
                self.at += n;
                Ok(s)
            }
            _ => self.fail(format!("unexpected end: {n} more bytes needed")),
        }
    }
    fn u8(&mut self) -> R<u8> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> R<u16> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> R<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    /// A count of items each at least `min_size` bytes long: bounded by what remains.
    fn count(&mut self, what: &str, min_size: usize) -> R<usize> {
        let n = self.u16()? as usize;
        let left = self.bytes.len() - self.at;
        if n.saturating_mul(min_size) > left {
            return self.fail(format!("{n} {what} cannot fit in the {left} bytes left"));
        }
        Ok(n)
    }
    fn str(&mut self) -> R<String> {
        let n = self.u16()? as usize;
        let at = self.at;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec()).map_err(|_| DecodeError {
            offset: at,
            reason: "a name is not UTF-8".into(),
        })
    }
    /// A name the text form can hold: one word, no `#` (the assembler's comment), no
    /// control character. So whatever decodes also disassembles and assembles back.
    fn name(&mut self, what: &str) -> R<String> {
        let at = self.at;
        let s = self.str()?;
        let word = !s.is_empty()
            && !s
                .chars()
                .any(|c| c.is_whitespace() || c.is_control() || c == '#');
        if word {
            Ok(s)
        } else {
            Err(DecodeError {
                offset: at,
                reason: format!("{what} name {s:?} is not one word without `#`"),
            })
        }
    }
}

struct Ctx {
    registers: usize,
    textures: usize,
    params: usize,
}

impl Reader<'_> {
    fn reg(&mut self, ctx: &Ctx) -> R<Reg> {
        let r = self.u8()?;
        if r as usize >= ctx.registers {
            return self.fail(format!(
                "register {r} out of range ({} registers)",
                ctx.registers
            ));
        }
        Ok(Reg(r))
    }
    fn regs(&mut self, ctx: &Ctx) -> R<[Option<Reg>; 4]> {
        let present = self.u8()?;
        if present > 0xF {
            return self.fail(format!("bad component mask {present:#x}"));
        }
        let mut regs = [None; 4];
        for (i, slot) in regs.iter_mut().enumerate() {
            if present & (1 << i) != 0 {
                *slot = Some(self.reg(ctx)?);
            }
        }
        Ok(regs)
    }
    fn coords(&mut self, stages_before: usize, results: &[usize]) -> R<Coords> {
        match self.u8()? {
            0 => Ok(Coords::Set(self.u32()?)),
            1 => {
                let stage = self.u16()?;
                let index = self.u32()?;
                if stage as usize >= stages_before {
                    return self.fail(format!(
                        "coordinates from stage {stage}, which does not run before this one"
                    ));
                }
                if index as usize >= results[stage as usize] {
                    return self.fail(format!(
                        "coordinates from result {index} of stage {stage}, which has {}",
                        results[stage as usize]
                    ));
                }
                Ok(Coords::Stage { stage, index })
            }
            t => self.fail(format!("bad coordinate source tag {t}")),
        }
    }
}

/// Decode and validate a bytecode program.
pub fn decode(bytes: &[u8]) -> Result<Bytecode, DecodeError> {
    let mut r = Reader { bytes, at: 0 };
    if r.take(4)? != MAGIC {
        return Err(DecodeError {
            offset: 0,
            reason: "not texshade bytecode (bad magic)".into(),
        });
    }
    let version = r.u16()?;
    if version != VERSION && version != VERSION_EXPANDED {
        return r.fail(format!(
            "bytecode version {version}, this build reads versions {VERSION} and \
             {VERSION_EXPANDED}"
        ));
    }
    let banks = r.u8()?;
    let regs_per_bank = r.u8()?;
    let registers = banks as usize * regs_per_bank as usize;
    if registers == 0 || registers > super::MAX_REGISTERS {
        return r.fail(format!(
            "{banks} banks x {regs_per_bank} registers: need 1 to {} registers",
            super::MAX_REGISTERS
        ));
    }
    let latencies = Latencies {
        simple: r.u8()?,
        multiply: r.u8()?,
        multiply_add: r.u8()?,
        input: r.u8()?,
    };
    if latencies.simple == 0 || latencies.multiply == 0 || latencies.multiply_add == 0 {
        return r.fail("an op latency of 0");
    }
    let n = r.count("textures", 3)?;
    let mut textures = Vec::with_capacity(n);
    for _ in 0..n {
        let at = r.at;
        let name = r.name("a texture")?;
        if textures.iter().any(|(t, _)| *t == name) {
            return Err(DecodeError {
                offset: at,
                reason: format!("texture `{name}` is named twice"),
            });
        }
        let depth = match r.u8()? {
            0 => false,
            1 => true,
            b => return r.fail(format!("bad depth flag {b}")),
        };
        textures.push((name, depth));
    }
    let n = r.count("params", 2)?;
    let mut params = Vec::with_capacity(n);
    for _ in 0..n {
        let at = r.at;
        let name = r.name("a param")?;
        if params.contains(&name) {
            return Err(DecodeError {
                offset: at,
                reason: format!("param `{name}` is named twice"),
            });
        }
        params.push(name);
    }
    let ctx = Ctx {
        registers,
        textures: textures.len(),
        params: params.len(),
    };
    let n = r.count("stages", 16)?;
    let mut stages: Vec<Stage> = Vec::with_capacity(n);
    let mut results: Vec<usize> = Vec::with_capacity(n);
    for _ in 0..n {
        let mut stage = decode_stage(&mut r, &ctx, &results)?;
        if version == VERSION_EXPANDED {
            stage.copies = decode_copies(&mut r, &ctx, &stage)?;
        }
        results.push(stage.results.len());
        stages.push(stage);
    }
    let output = r.u16()?;
    if output as usize >= stages.len() {
        return r.fail(format!(
            "output stage {output} out of range ({} stages)",
            stages.len()
        ));
    }
    if stages[output as usize].results.is_empty() {
        return r.fail("the output stage has no result");
    }
    if r.at != bytes.len() {
        return r.fail(format!("{} trailing bytes", bytes.len() - r.at));
    }
    Ok(Bytecode {
        banks,
        regs_per_bank,
        latencies,
        textures,
        params,
        stages,
        output,
    })
}

/// The copies of a stage's kernel (version 2), in the shape of copy 0.
fn decode_copies(r: &mut Reader, ctx: &Ctx, s: &Stage) -> R<Vec<StageCopy>> {
    let n = r.u8()? as usize;
    // Each copy names at least one register per op, input component and result
    // component: bound the count by the bytes left before allocating.
    let per_copy = s.bundles.iter().map(|b| b.ops.len()).sum::<usize>()
        + s.inputs
            .iter()
            .map(|i| i.regs.iter().flatten().count())
            .sum::<usize>()
        + s.results
            .iter()
            .map(|o| o.regs.iter().flatten().count())
            .sum::<usize>();
    let left = r.bytes.len() - r.at;
    if n.saturating_mul(per_copy) > left {
        return r.fail(format!(
            "{n} copies of the kernel cannot fit in the {left} bytes left"
        ));
    }
    let mut copies = Vec::with_capacity(n);
    let regs_like = |r: &mut Reader, like: &[Option<Reg>; 4]| -> R<[Option<Reg>; 4]> {
        let mut regs = [None; 4];
        for (slot, mine) in regs.iter_mut().zip(like) {
            if mine.is_some() {
                *slot = Some(r.reg(ctx)?);
            }
        }
        Ok(regs)
    };
    for _ in 0..n {
        let mut c = StageCopy {
            inputs: Vec::with_capacity(s.inputs.len()),
            ops: Vec::with_capacity(s.bundles.len()),
            results: Vec::with_capacity(s.results.len()),
        };
        for inp in &s.inputs {
            c.inputs.push(regs_like(r, &inp.regs)?);
        }
        for b in &s.bundles {
            let mut ops = Vec::with_capacity(b.ops.len());
            for op in &b.ops {
                let dst = r.reg(ctx)?;
                let mut src = [Reg(0); 3];
                for slot in src.iter_mut().take(op.opcode.arity()) {
                    *slot = r.reg(ctx)?;
                }
                for i in op.opcode.arity()..3 {
                    src[i] = src[0];
                }
                ops.push((dst, src));
            }
            c.ops.push(ops);
        }
        for o in &s.results {
            c.results.push(regs_like(r, &o.regs)?);
        }
        copies.push(c);
    }
    Ok(copies)
}

fn decode_stage(r: &mut Reader, ctx: &Ctx, results: &[usize]) -> R<Stage> {
    let name = r.name("a stage")?;
    let ii = r.u16()?;
    let length = r.u16()?;
    let stages_before = results.len();

    let n = r.count("inputs", 4)?;
    let mut inputs = Vec::with_capacity(n);
    for _ in 0..n {
        let source = match r.u8()? {
            0 => {
                let tex = r.u16()?;
                if tex as usize >= ctx.textures {
                    return r.fail(format!(
                        "texture {tex} out of range ({} textures)",
                        ctx.textures
                    ));
                }
                InputSource::Texture {
                    tex,
                    coords: r.coords(stages_before, results)?,
                }
            }
            1 => InputSource::TexCoord(r.coords(stages_before, results)?),
            2 => InputSource::Depth(r.coords(stages_before, results)?),
            3 => InputSource::Lighting(r.u32()?),
            4 => InputSource::Color,
            t => return r.fail(format!("bad input kind {t}")),
        };
        let arrival = r.u16()?;
        let regs = r.regs(ctx)?;
        inputs.push(Input {
            source,
            arrival,
            regs,
        });
    }

    let n = r.count("constants", 5)?;
    let mut consts = Vec::with_capacity(n);
    for _ in 0..n {
        let reg = r.reg(ctx)?;
        consts.push((reg, f32::from_bits(r.u32()?)));
    }

    let n = r.count("params", 4)?;
    let mut params = Vec::with_capacity(n);
    for _ in 0..n {
        let reg = r.reg(ctx)?;
        let p = r.u16()?;
        if p as usize >= ctx.params {
            return r.fail(format!("param {p} out of range ({} params)", ctx.params));
        }
        let c = r.u8()?;
        if c > 3 {
            return r.fail(format!("param component {c} out of range"));
        }
        params.push((reg, p, c));
    }

    let n = r.count("bundles", 3)?;
    let mut bundles: Vec<Bundle> = Vec::with_capacity(n);
    for _ in 0..n {
        let cycle = r.u16()?;
        if let Some(prev) = bundles.last() {
            if cycle <= prev.cycle {
                return r.fail(format!(
                    "bundle cycles must increase: {cycle} after {}",
                    prev.cycle
                ));
            }
        }
        let m = r.u8()? as usize;
        let mut ops = Vec::with_capacity(m);
        for _ in 0..m {
            let b = r.u8()?;
            let Some(opcode) = Opcode::from_byte(b) else {
                return r.fail(format!("unknown opcode {b}"));
            };
            let shift = match r.u8()? {
                0xFF => None,
                s if s <= 16 => Shift::new(s as i32 - 8),
                s => return r.fail(format!("bad shift byte {s}")),
            };
            let dst = r.reg(ctx)?;
            let mut src = [Reg(0); 3];
            for slot in src.iter_mut().take(opcode.arity()) {
                *slot = r.reg(ctx)?;
            }
            // Unused sources repeat the first, so that equal ops compare equal.
            for i in opcode.arity()..3 {
                src[i] = src[0];
            }
            ops.push(SlotOp {
                opcode,
                shift,
                dst,
                src,
            });
        }
        bundles.push(Bundle { cycle, ops });
    }

    let n = r.u8()? as usize;
    let mut outs = Vec::with_capacity(n);
    for _ in 0..n {
        let cycle = r.u16()?;
        let regs = r.regs(ctx)?;
        outs.push(Output { cycle, regs });
    }
    Ok(Stage {
        name,
        ii,
        length,
        inputs,
        consts,
        params,
        bundles,
        results: outs,
        copies: Vec::new(),
    })
}
