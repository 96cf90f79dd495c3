//! Long shaders, for the compile-time growth bench (`benches/stages.rs`, group
//! `compile_growth`), its test (`tests/compile_growth.rs`) and the command that writes one
//! to a file (`cargo run --release --example long_shader -- 4000 many`).
//!
//! Realistic in shape rather than random: an accumulated colour on the stack, worked on by
//! blocks of what the paper's shaders do (modulate by a texture or a light, `mad` with a
//! constant, add a product of two samples, a scale-and-bias under a shift, a lerp, an
//! independent sub-term summed in). Two kinds:
//!
//! * [`Kind::Few`]: a handful of textures, coordinate sets, lights and constants reused all
//!   through, every block working on the accumulated colour, so the stage has few inputs,
//!   fits in one pass and its II is set by the slots;
//! * [`Kind::Many`]: every block samples a texture not read before and brings its own
//!   constant, so the inputs and the preloaded constants grow with the length and the
//!   default machine (64 registers) needs the shader split into passes.
//!
//! The text is a function of the length and the kind alone (a fixed pseudo-random
//! sequence), so the bench measures the same shaders on every run.

#![allow(dead_code)]

use std::fmt::Write as _;

/// The lengths the growth is stated over, in instructions.
pub const SIZES: [usize; 5] = [500, 1000, 2000, 4000, 8000];

/// Which inputs a long shader reads (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Few,
    Many,
}

impl Kind {
    pub const ALL: [Kind; 2] = [Kind::Few, Kind::Many];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Few => "few",
            Kind::Many => "many",
        }
    }

    pub fn parse(s: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// A fixed pseudo-random sequence (xorshift64*), so a shader is the same on every run.
struct Sequence(u64);

impl Sequence {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// What the blocks draw their operands from.
struct Operands {
    kind: Kind,
    seq: Sequence,
    /// Textures sampled so far (for [`Kind::Many`], the name of the next new one).
    fresh: usize,
}

impl Operands {
    /// A texture sample: `texture NAME SET`.
    fn texture(&mut self) -> String {
        match self.kind {
            Kind::Few => {
                let name = ["a", "b", "c", "d"][self.seq.below(4) as usize];
                format!("texture {name} {}", self.seq.below(2))
            }
            Kind::Many => {
                self.fresh += 1;
                format!("texture t{} {}", self.fresh, self.fresh % 8)
            }
        }
    }

    /// A constant in [-0.9, 0.9].
    fn constant(&mut self) -> String {
        let hundredths = match self.kind {
            Kind::Few => [-50, 25, 50, 75][self.seq.below(4) as usize],
            Kind::Many => self.seq.below(181) as i64 - 90,
        };
        format!("constant1 {:.2}", hundredths as f64 / 100.0)
    }

    fn light(&mut self) -> String {
        format!("lighting {}", self.seq.below(2))
    }
}

/// One block: instructions taking the accumulated colour on top of the stack to a new
/// one, never more than four entries deep.
fn block(ops: &mut Operands) -> Vec<String> {
    let s = |x: &str| x.to_string();
    match ops.seq.below(7) {
        0 => vec![ops.texture(), s("modulate")],
        1 => vec![ops.texture(), ops.constant(), s("mad")],
        2 if ops.kind == Kind::Few => vec![ops.texture(), s("add"), ops.texture(), s("modulate")],
        2 => vec![ops.texture(), ops.texture(), s("modulate"), s("add")],
        3 => vec![ops.constant(), s("shift 1"), s("add"), s("shift 0")],
        4 => vec![ops.light(), s("modulate")],
        5 => vec![ops.texture(), ops.constant(), s("lerp")],
        // With few inputs an independent sub-term would be one of a few, computed once
        // and held all through the stage; work it from the accumulated colour instead.
        _ if ops.kind == Kind::Few => vec![
            s("dup"),
            ops.texture(),
            s("modulate"),
            ops.light(),
            s("mad"),
        ],
        _ => vec![
            ops.texture(),
            ops.texture(),
            ops.constant(),
            s("mad"),
            ops.light(),
            s("modulate"),
            s("add"),
        ],
    }
}

/// A shader of exactly `instructions` instructions (between `shader` and `end`; at least
/// one) of the given kind.
pub fn long_shader(instructions: usize, kind: Kind) -> String {
    let mut ops = Operands {
        kind,
        seq: Sequence(0x9e37_79b9_7f4a_7c15 ^ instructions as u64),
        fresh: 0,
    };
    let mut body = vec![ops.texture()];
    while body.len() < instructions {
        let b = block(&mut ops);
        if body.len() + b.len() <= instructions {
            body.extend(b);
        } else {
            // Fill the last few with one-instruction blocks.
            body.push("complement".to_string());
        }
    }
    let mut text = format!(
        "# {instructions} instructions, {} inputs (tests/long_shaders)\nshader long\n",
        kind.name()
    );
    for line in body {
        let _ = writeln!(text, "  {line}");
    }
    text.push_str("end\n");
    text
}
