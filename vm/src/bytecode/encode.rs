//! Bytecode -> bytes.

use super::{Bytecode, Coords, InputSource, Reg, Stage, MAGIC};

struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// Counts are written as u16; the compiler never emits more (the loader rejects what
    /// it could not index), so saturating here only guards against misuse.
    fn count(&mut self, n: usize) {
        self.u16(n.min(u16::MAX as usize) as u16);
    }
    fn str(&mut self, s: &str) {
        let b = s.as_bytes();
        let n = b.len().min(u16::MAX as usize);
        self.u16(n as u16);
        self.0.extend_from_slice(&b[..n]);
    }
    fn coords(&mut self, c: Coords) {
        match c {
            Coords::Set(k) => {
                self.u8(0);
                self.u32(k);
            }
            Coords::Stage { stage, index } => {
                self.u8(1);
                self.u16(stage);
                self.u32(index);
            }
        }
    }
    fn regs(&mut self, regs: &[Option<Reg>; 4]) {
        let mut present = 0u8;
        for (i, r) in regs.iter().enumerate() {
            if r.is_some() {
                present |= 1 << i;
            }
        }
        self.u8(present);
        for r in regs.iter().flatten() {
            self.u8(r.0);
        }
    }
}

/// Serialise `bc` in the layout documented in [`super`], as the version it needs
/// ([`Bytecode::version`]: a program without copies of a kernel is version 1).
pub fn encode(bc: &Bytecode) -> Vec<u8> {
    let mut w = Writer(Vec::new());
    w.0.extend_from_slice(MAGIC);
    let expanded = bc.version() == super::VERSION_EXPANDED;
    w.u16(bc.version());
    w.u8(bc.banks);
    w.u8(bc.regs_per_bank);
    w.u8(bc.latencies.simple);
    w.u8(bc.latencies.multiply);
    w.u8(bc.latencies.multiply_add);
    w.u8(bc.latencies.input);
    w.count(bc.textures.len());
    for (name, depth) in &bc.textures {
        w.str(name);
        w.u8(*depth as u8);
    }
    w.count(bc.params.len());
    for name in &bc.params {
        w.str(name);
    }
    w.count(bc.stages.len());
    for stage in &bc.stages {
        stage_bytes(&mut w, stage);
        if expanded {
            copy_bytes(&mut w, stage);
        }
    }
    w.u16(bc.output);
    w.0
}

/// The copies of a stage's kernel (version 2): registers only, in the shape of copy 0
/// (the decoder reads them by copy 0's masks and arities).
fn copy_bytes(w: &mut Writer, s: &Stage) {
    w.u8(s.copies.len().min(u8::MAX as usize) as u8);
    for c in s.copies.iter().take(u8::MAX as usize) {
        for (inp, regs) in s.inputs.iter().zip(&c.inputs) {
            for (mine, r) in inp.regs.iter().zip(regs) {
                if mine.is_some() {
                    w.u8(r.map_or(0, |r| r.0));
                }
            }
        }
        for (b, regs) in s.bundles.iter().zip(&c.ops) {
            for (op, (dst, src)) in b.ops.iter().take(u8::MAX as usize).zip(regs) {
                w.u8(dst.0);
                for r in &src[..op.opcode.arity()] {
                    w.u8(r.0);
                }
            }
        }
        for (out, regs) in s.results.iter().take(u8::MAX as usize).zip(&c.results) {
            for (mine, r) in out.regs.iter().zip(regs) {
                if mine.is_some() {
                    w.u8(r.map_or(0, |r| r.0));
                }
            }
        }
    }
}

fn stage_bytes(w: &mut Writer, s: &Stage) {
    w.str(&s.name);
    w.u16(s.ii);
    w.u16(s.length);
    w.count(s.inputs.len());
    for inp in &s.inputs {
        match inp.source {
            InputSource::Texture { tex, coords } => {
                w.u8(0);
                w.u16(tex);
                w.coords(coords);
            }
            InputSource::TexCoord(c) => {
                w.u8(1);
                w.coords(c);
            }
            InputSource::Depth(c) => {
                w.u8(2);
                w.coords(c);
            }
            InputSource::Lighting(l) => {
                w.u8(3);
                w.u32(l);
            }
            InputSource::Color => w.u8(4),
        }
        w.u16(inp.arrival);
        w.regs(&inp.regs);
    }
    w.count(s.consts.len());
    for (r, v) in &s.consts {
        w.u8(r.0);
        w.u32(v.to_bits());
    }
    w.count(s.params.len());
    for (r, p, c) in &s.params {
        w.u8(r.0);
        w.u16(*p);
        w.u8(*c);
    }
    w.count(s.bundles.len());
    for b in &s.bundles {
        w.u16(b.cycle);
        w.u8(b.ops.len().min(u8::MAX as usize) as u8);
        for op in b.ops.iter().take(u8::MAX as usize) {
            w.u8(op.opcode as u8);
            w.u8(op.shift.map_or(0xFF, |s| (s.get() + 8) as u8));
            w.u8(op.dst.0);
            for src in &op.src[..op.opcode.arity()] {
                w.u8(src.0);
            }
        }
    }
    w.u8(s.results.len().min(u8::MAX as usize) as u8);
    for r in s.results.iter().take(u8::MAX as usize) {
        w.u16(r.cycle);
        w.regs(&r.regs);
    }
}
