//! The pass plan: what each rendering pass samples, combines and writes.

use std::collections::HashSet;

use crate::{Input, ParamId, Shift};

use super::target::{BlendOp, CombinerOp, Target};

/// An off-screen buffer (pbuffer), or the framebuffer when it is [`Plan::output`].
pub type BufId = u32;

/// A value a combiner stage reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Leaf {
    /// A texture sample or an interpolated colour / coordinate (lights, vertex colour).
    Input(Input),
    /// A constant colour, as the bits of its clamped components.
    Const([u32; 4]),
    Param(ParamId),
    /// An earlier pass's result, bound as a texture (raw stored values: biased ones are
    /// unbiased by an `add-signed` stage above the leaf).
    Buffer(BufId),
    /// A biased buffer read through the expand input mapping, 2b - 1.
    Expanded(BufId),
}

impl Leaf {
    fn is_zero(&self) -> bool {
        matches!(self, Leaf::Const(b) if b.iter().all(|&x| x == 0))
    }
}

/// An input mapping of a combiner operand (register-combiner style, raw: no clamp).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Map {
    Identity,
    /// -x
    Negate,
    /// 1 - x
    Invert,
}

/// A pass's combiner work as a tree: every `Stage` node is one combiner stage.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Expr {
    Leaf(Leaf),
    Stage {
        op: CombinerOp,
        shift: Shift,
        args: Vec<(Map, Expr)>,
    },
}

/// What one pass uses of the target's per-pass resources.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Usage {
    pub textures: u32,
    pub colours: u32,
    pub constants: u32,
    pub stages: u32,
}

impl std::fmt::Display for Usage {
    /// `2 textures, 1 colour input, 0 constants, 3 combiner stages`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = |k: u32, one: &str, many: &str| format!("{k} {}", if k == 1 { one } else { many });
        write!(
            f,
            "{}, {}, {}, {}",
            n(self.textures, "texture", "textures"),
            n(self.colours, "colour input", "colour inputs"),
            n(self.constants, "constant", "constants"),
            n(self.stages, "combiner stage", "combiner stages")
        )
    }
}

impl Expr {
    fn leaves<'a>(&'a self, out: &mut HashSet<&'a Leaf>) {
        match self {
            Expr::Leaf(l) => {
                out.insert(l);
            }
            Expr::Stage { args, .. } => args.iter().for_each(|(_, e)| e.leaves(out)),
        }
    }

    fn stage_count(&self) -> u32 {
        match self {
            Expr::Leaf(_) => 0,
            Expr::Stage { args, .. } => 1 + args.iter().map(|(_, e)| e.stage_count()).sum::<u32>(),
        }
    }

    fn ops(&self, out: &mut Vec<CombinerOp>) {
        if let Expr::Stage { op, args, .. } = self {
            out.push(*op);
            args.iter().for_each(|(_, e)| e.ops(out));
        }
    }

    pub fn usage(&self) -> Usage {
        let mut leaves = HashSet::new();
        self.leaves(&mut leaves);
        let mut u = Usage {
            stages: self.stage_count(),
            ..Usage::default()
        };
        for l in leaves {
            match l {
                Leaf::Input(Input::Texture { .. }) | Leaf::Buffer(_) | Leaf::Expanded(_) => {
                    u.textures += 1
                }
                Leaf::Input(_) => u.colours += 1,
                // The combiners' zero register is free.
                l if l.is_zero() => {}
                Leaf::Const(_) | Leaf::Param(_) => u.constants += 1,
            }
        }
        u
    }

    /// Whether one pass of `target` can run this.
    pub fn fits(&self, target: &Target) -> bool {
        let u = self.usage();
        let mut ops = Vec::new();
        self.ops(&mut ops);
        u.textures <= target.texture_units
            && u.colours <= target.colour_inputs
            && u.constants <= target.constants
            && u.stages <= target.combiner_stages
            && ops.iter().all(|&op| target.has_op(op))
    }

    /// Whether the pass reads anything interpolated over the geometry (otherwise it is a
    /// screen-aligned quad over buffers and constants).
    pub fn reads_geometry(&self) -> bool {
        let mut leaves = HashSet::new();
        self.leaves(&mut leaves);
        leaves.iter().any(|l| matches!(l, Leaf::Input(_)))
    }

    /// The buffers this pass binds as textures.
    pub fn buffers(&self) -> Vec<BufId> {
        let mut leaves = HashSet::new();
        self.leaves(&mut leaves);
        let mut v: Vec<BufId> = leaves
            .iter()
            .filter_map(|l| match l {
                Leaf::Buffer(b) | Leaf::Expanded(b) => Some(*b),
                _ => None,
            })
            .collect();
        v.sort_unstable();
        v
    }
}

/// One rendering pass.
#[derive(Clone, Debug, PartialEq)]
pub struct Pass {
    pub expr: Expr,
    /// `None`: the result replaces the destination; otherwise blended into it.
    pub blend: Option<BlendOp>,
    pub dest: BufId,
    /// Stored scaled and biased, x -> (x + 1) / 2 (unsigned buffers holding a signed
    /// value).
    pub biased: bool,
}

/// The whole multipass implementation of a shader.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub target: Target,
    pub passes: Vec<Pass>,
    /// Number of buffers named (the framebuffer included).
    pub buffers: u32,
    /// The buffer holding the fragment colour: the framebuffer.
    pub output: BufId,
}

/// The totals of a plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlanStats {
    pub passes: u32,
    /// Passes that re-rasterise the geometry (the others are screen-aligned quads).
    pub geometry_passes: u32,
    /// Peak off-screen buffer memory over the passes, bytes per pixel (framebuffer not
    /// counted).
    pub buffer_bytes_per_pixel: u32,
    /// Peak number of live off-screen buffers.
    pub live_buffers: u32,
    /// Buffers stored scaled and biased; each loses 1 bit of its 8 (a signed component
    /// keeps 7 bits of magnitude).
    pub biased_buffers: u32,
    /// Bits lost to biasing on any one value (0 or 1).
    pub bias_bits_lost: u32,
}

impl Plan {
    /// For each buffer, the passes from its first write to its last read (inclusive).
    fn live_ranges(&self) -> Vec<Option<(usize, usize)>> {
        let mut ranges: Vec<Option<(usize, usize)>> = vec![None; self.buffers as usize];
        let mut touch = |b: BufId, i: usize| {
            if let Some(r) = ranges.get_mut(b as usize) {
                *r = Some(match *r {
                    None => (i, i),
                    Some((s, e)) => (s.min(i), e.max(i)),
                });
            }
        };
        for (i, p) in self.passes.iter().enumerate() {
            touch(p.dest, i);
            for b in p.expr.buffers() {
                touch(b, i);
            }
        }
        ranges
    }

    pub fn stats(&self) -> PlanStats {
        let ranges = self.live_ranges();
        let bpp = self.target.buffer_format.bytes_per_pixel();
        let mut peak = 0u32;
        for i in 0..self.passes.len() {
            let live = ranges
                .iter()
                .enumerate()
                .filter(|&(b, r)| {
                    b as u32 != self.output && matches!(r, Some((s, e)) if *s <= i && i <= *e)
                })
                .count() as u32;
            peak = peak.max(live);
        }
        let biased = self
            .passes
            .iter()
            .filter(|p| p.biased && p.blend.is_none())
            .count() as u32;
        PlanStats {
            passes: self.passes.len() as u32,
            geometry_passes: self
                .passes
                .iter()
                .filter(|p| p.expr.reads_geometry())
                .count() as u32,
            buffer_bytes_per_pixel: peak * bpp,
            live_buffers: peak,
            biased_buffers: biased,
            bias_bits_lost: u32::from(biased > 0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usage_reads_as_words() {
        let u = Usage {
            textures: 2,
            colours: 1,
            constants: 0,
            stages: 3,
        };
        assert_eq!(
            u.to_string(),
            "2 textures, 1 colour input, 0 constants, 3 combiner stages"
        );
    }
}
