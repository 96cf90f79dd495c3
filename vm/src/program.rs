//! The stack program: a typed instruction set, stages, and the `texgen` links between them.
//!
//! A [`Program`] is a sequence of [`Item`]s in source order: stages (`shader NAME ... end`)
//! and `texgen` bindings. Running a program walks the items in order; a `texgen` item
//! rebinds coordinate sets for every stage that follows it. Texture and param names are
//! interned per program ([`TexId`], [`ParamId`]) so that engines index, never hash.
//!
//! Programs are built by the compiler (its text front ends and the Rust builder
//! `front::builder`) and checked by [`crate::check()`] before any engine runs them.

use std::collections::HashMap;
use std::fmt;

use crate::ops::Op;
use crate::value::Shift;

/// A byte range in the source a program was read from (0..0 when there is none).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Span {
    pub start: u32,
    pub end: u32,
}

impl Span {
    pub fn new(start: usize, end: usize) -> Span {
        Span {
            start: start as u32,
            end: end as u32,
        }
    }

    pub fn range(self) -> std::ops::Range<usize> {
        self.start as usize..self.end as usize
    }
}

/// Index of a texture object name in [`Program::textures`] (the text front ends number
/// declared depth textures first, then the others in order of first use; the bytecode and
/// the batched engines use the same numbers).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TexId(pub u16);

/// Index of a param name in [`Program::params`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParamId(pub u16);

/// Index of a stage in [`Program::stages`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct StageId(pub u16);

/// One instruction of a stage. Indices (`set`, `light`) are relative to the stage's
/// current `base_param` / `base_light`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Instr {
    BaseLight(u32),
    BaseParam(u32),
    /// Sample texture object `tex` at coordinate set `set`.
    Texture {
        tex: TexId,
        set: u32,
    },
    TexCoord(u32),
    Depth(u32),
    Lighting(u32),
    Color,
    Param(ParamId),
    /// `constant1 c`, `constant3 r g b` (alpha 1) and `constant4 r g b a`; `arity` keeps
    /// the written form for printing.
    Constant {
        value: [f32; 4],
        arity: u8,
    },
    Dup,
    Pop,
    Swap,
    Pick(u8),
    Roll(u8),
    Op(Op),
    Shift(Shift),
    /// `swizzle P`: component i takes component `pattern[i]`.
    Swizzle([u8; 4]),
    /// `mask P`: bit i set means component i comes from the top operand.
    Mask(u8),
}

impl Instr {
    pub fn constant1(c: f32) -> Instr {
        Instr::Constant {
            value: [c; 4],
            arity: 1,
        }
    }
    pub fn constant3(r: f32, g: f32, b: f32) -> Instr {
        Instr::Constant {
            value: [r, g, b, 1.0],
            arity: 3,
        }
    }
    pub fn constant4(r: f32, g: f32, b: f32, a: f32) -> Instr {
        Instr::Constant {
            value: [r, g, b, a],
            arity: 4,
        }
    }
}

/// The kind of a texture object, as far as the program's meaning depends on it.
///
/// Signed, unsigned and stencil textures all sample as ordinary values (the sampler
/// decides the range and the (1, 1, 1, s) form); only depth textures change what a
/// `texture` instruction pushes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum TextureKind {
    #[default]
    Color,
    Depth,
}

/// `shader NAME` ... `end`.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    pub name: String,
    pub span: Span,
    pub instrs: Vec<Instr>,
    /// One span per instruction, for diagnostics.
    pub spans: Vec<Span>,
}

/// `texgen STAGE K N`: the top `count` entries of `stage`'s final stack (top first)
/// become coordinate sets `set..set+count` for the stages that follow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TexGen {
    pub stage: StageId,
    pub set: u32,
    pub count: u32,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Item {
    Stage(StageId),
    TexGen(TexGen),
}

#[derive(Clone, Debug, PartialEq, Default)]
pub struct Program {
    pub stages: Vec<Stage>,
    pub items: Vec<Item>,
    pub textures: Vec<String>,
    pub texture_kinds: Vec<TextureKind>,
    pub params: Vec<String>,
    /// The stage whose result is the fragment colour; `None` means the last stage.
    pub output: Option<StageId>,
    /// `textures` and `params` by name, for [`Program::texture_id`] and the like.
    names: Names,
}

/// Where each name of `textures` and of `params` stands, so interning a name is a hash
/// lookup rather than a search (65,000 texture names took 10 s to read).
///
/// The lists are public fields, so the index may fall behind them: it is checked on use.
/// A name found must be the name at its position and the index must cover the whole list;
/// otherwise it is rebuilt. A list edited in place to the same length with a name
/// renamed is not noticed until that name is looked up; nothing in texshade does that (the
/// front end renumbers textures by permutation, which the check catches).
#[derive(Clone, Default)]
struct Names {
    textures: NameIndex,
    params: NameIndex,
}

/// Shown as nothing: it says no more than the name lists.
impl fmt::Debug for Names {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("..")
    }
}

/// Every program is equal in its index: it is a cache of the name lists.
impl PartialEq for Names {
    fn eq(&self, _: &Names) -> bool {
        true
    }
}

#[derive(Clone, Debug, Default)]
struct NameIndex {
    at: HashMap<String, usize>,
    /// How many names of the list `at` has seen.
    covered: usize,
}

impl NameIndex {
    /// The position of `name` in `list`, bringing the index up to date with `list`.
    fn find(&mut self, list: &[String], name: &str) -> Option<usize> {
        if self.covered > list.len() {
            *self = NameIndex::default();
        }
        for (i, n) in list.iter().enumerate().skip(self.covered) {
            self.at.entry(n.clone()).or_insert(i);
        }
        self.covered = list.len();
        match self.at.get(name) {
            Some(&i) if list.get(i).is_some_and(|n| n == name) => Some(i),
            Some(_) => {
                *self = NameIndex::default();
                self.find(list, name)
            }
            None => None,
        }
    }

    /// The position of `name` without updating the index: from it while it is current,
    /// by a search otherwise.
    fn get(&self, list: &[String], name: &str) -> Option<usize> {
        match self.at.get(name) {
            Some(&i) if self.covered == list.len() && list.get(i).is_some_and(|n| n == name) => {
                Some(i)
            }
            None if self.covered == list.len() => None,
            _ => list.iter().position(|n| n == name),
        }
    }

    /// Intern `name` in `list`: its position, appending it if new.
    fn intern(&mut self, list: &mut Vec<String>, name: &str) -> (usize, bool) {
        if let Some(i) = self.find(list, name) {
            return (i, false);
        }
        list.push(name.to_string());
        self.at.insert(name.to_string(), list.len() - 1);
        self.covered = list.len();
        (list.len() - 1, true)
    }
}

impl Program {
    pub fn new() -> Program {
        Program::default()
    }

    /// Intern a texture name (a hash lookup; a new name is a colour texture).
    pub fn texture_id(&mut self, name: &str) -> TexId {
        let (i, new) = self.names.textures.intern(&mut self.textures, name);
        if new {
            self.texture_kinds.push(TextureKind::Color);
        }
        TexId(i as u16)
    }

    /// Intern a param name (a hash lookup).
    pub fn param_id(&mut self, name: &str) -> ParamId {
        ParamId(self.names.params.intern(&mut self.params, name).0 as u16)
    }

    pub fn find_texture(&self, name: &str) -> Option<TexId> {
        let i = self.names.textures.get(&self.textures, name)?;
        Some(TexId(i as u16))
    }

    pub fn find_param(&self, name: &str) -> Option<ParamId> {
        let i = self.names.params.get(&self.params, name)?;
        Some(ParamId(i as u16))
    }

    pub fn find_stage(&self, name: &str) -> Option<StageId> {
        self.stages
            .iter()
            .position(|s| s.name == name)
            .map(|i| StageId(i as u16))
    }

    pub fn texture_kind(&self, tex: TexId) -> TextureKind {
        self.texture_kinds
            .get(tex.0 as usize)
            .copied()
            .unwrap_or_default()
    }

    /// Declare `name` as a depth texture (`depth_texture NAME`).
    pub fn declare_depth_texture(&mut self, name: &str) -> TexId {
        let id = self.texture_id(name);
        self.texture_kinds[id.0 as usize] = TextureKind::Depth;
        id
    }

    /// Append a stage and its item; returns its id.
    pub fn push_stage(&mut self, stage: Stage) -> StageId {
        let id = StageId(self.stages.len() as u16);
        self.stages.push(stage);
        self.items.push(Item::Stage(id));
        id
    }

    pub fn stage(&self, id: StageId) -> &Stage {
        &self.stages[id.0 as usize]
    }

    /// The stage whose result is the fragment colour.
    pub fn output_stage(&self) -> Option<StageId> {
        self.output
            .or_else(|| self.stages.len().checked_sub(1).map(|i| StageId(i as u16)))
    }

    /// Total instruction count over all stages.
    pub fn instruction_count(&self) -> usize {
        self.stages.iter().map(|s| s.instrs.len()).sum()
    }
}

/// The component letters of every text form, indexed by component.
pub const COMPONENTS: [char; 4] = ['r', 'g', 'b', 'a'];

pub(crate) fn swizzle_text(p: [u8; 4]) -> String {
    p.iter().map(|&i| COMPONENTS[i as usize & 3]).collect()
}

pub(crate) fn mask_text(m: u8) -> String {
    (0..4)
        .filter(|i| m & (1 << i) != 0)
        .map(|i| COMPONENTS[i])
        .collect()
}

/// Writes `x` so that parsing the text gives the same f32 back (Rust's shortest form).
struct Num(f32);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.0)
    }
}

/// Formats one instruction in the concise text form, using `program` for names.
pub struct InstrDisplay<'a> {
    pub program: &'a Program,
    pub instr: &'a Instr,
}

impl fmt::Display for InstrDisplay<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = self.program;
        match *self.instr {
            Instr::BaseLight(l) => write!(f, "base_light {l}"),
            Instr::BaseParam(k) => write!(f, "base_param {k}"),
            Instr::Texture { tex, set } => {
                let name = p.textures.get(tex.0 as usize).map_or("?", |s| s);
                write!(f, "texture {name} {set}")
            }
            Instr::TexCoord(k) => write!(f, "texcoord {k}"),
            Instr::Depth(k) => write!(f, "depth {k}"),
            Instr::Lighting(l) => write!(f, "lighting {l}"),
            Instr::Color => write!(f, "color"),
            Instr::Param(id) => {
                let name = p.params.get(id.0 as usize).map_or("?", |s| s);
                write!(f, "param {name}")
            }
            Instr::Constant { value: v, arity } => match arity {
                1 => write!(f, "constant1 {}", Num(v[0])),
                3 => write!(f, "constant3 {} {} {}", Num(v[0]), Num(v[1]), Num(v[2])),
                _ => write!(
                    f,
                    "constant4 {} {} {} {}",
                    Num(v[0]),
                    Num(v[1]),
                    Num(v[2]),
                    Num(v[3])
                ),
            },
            Instr::Dup => write!(f, "dup"),
            Instr::Pop => write!(f, "pop"),
            Instr::Swap => write!(f, "swap"),
            Instr::Pick(n) => write!(f, "pick {n}"),
            Instr::Roll(n) => write!(f, "roll {n}"),
            Instr::Op(op) => write!(f, "{}", op.name()),
            Instr::Shift(s) => write!(f, "shift {s}"),
            Instr::Swizzle(pat) => write!(f, "swizzle {}", swizzle_text(pat)),
            Instr::Mask(m) => write!(f, "mask {}", mask_text(m)),
        }
    }
}

/// The canonical concise text form: parsing it gives back an equal program.
impl fmt::Display for Program {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, kind) in self.texture_kinds.iter().enumerate() {
            if *kind == TextureKind::Depth {
                writeln!(f, "depth_texture {}", self.textures[i])?;
            }
        }
        for item in &self.items {
            match item {
                Item::Stage(id) => {
                    let stage = self.stage(*id);
                    writeln!(f, "shader {}", stage.name)?;
                    for instr in &stage.instrs {
                        writeln!(
                            f,
                            "  {}",
                            InstrDisplay {
                                program: self,
                                instr
                            }
                        )?;
                    }
                    writeln!(f, "end")?;
                }
                Item::TexGen(tg) => {
                    let name = &self.stage(tg.stage).name;
                    writeln!(f, "texgen {name} {} {}", tg.set, tg.count)?;
                }
            }
        }
        if let Some(out) = self.output {
            writeln!(f, "output {}", self.stage(out).name)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_intern_once_and_are_found_after_direct_edits() {
        let mut p = Program::new();
        assert_eq!(p.texture_id("a"), TexId(0));
        assert_eq!(p.texture_id("b"), TexId(1));
        assert_eq!(p.texture_id("a"), TexId(0));
        assert_eq!(p.texture_kinds.len(), 2);
        // Renumbered by permutation, as the front end does with depth textures.
        p.textures = vec!["b".into(), "a".into()];
        assert_eq!(p.find_texture("a"), Some(TexId(1)));
        assert_eq!(p.texture_id("a"), TexId(1));
        // Pushed directly.
        p.textures.push("c".into());
        p.texture_kinds.push(TextureKind::Color);
        assert_eq!(p.find_texture("c"), Some(TexId(2)));
        assert_eq!(p.texture_id("c"), TexId(2));
        assert_eq!(p.find_texture("z"), None);
        // Shortened.
        p.textures.truncate(1);
        assert_eq!(p.texture_id("a"), TexId(1));
        assert_eq!(p.textures, ["b", "a"]);
        assert_eq!(p.param_id("k"), ParamId(0));
        assert_eq!(p.param_id("k"), ParamId(0));
        assert_eq!(p.find_param("k"), Some(ParamId(0)));
    }

    #[test]
    fn the_name_index_does_not_change_equality() {
        let mut a = Program::new();
        a.texture_id("t");
        let b = Program {
            textures: vec!["t".into()],
            texture_kinds: vec![TextureKind::Color],
            ..Program::default()
        };
        assert_eq!(a, b);
    }

    /// 65,000 texture names took 10 s to read when each was searched for linearly.
    #[test]
    fn interning_many_names_takes_linear_time() {
        let names: Vec<String> = (0..65_000).map(|i| format!("t{i}")).collect();
        let start = std::time::Instant::now();
        let mut p = Program::new();
        for (i, n) in names.iter().enumerate() {
            assert_eq!(p.texture_id(n), TexId(i as u16));
        }
        for (i, n) in names.iter().enumerate() {
            assert_eq!(p.find_texture(n), Some(TexId(i as u16)));
        }
        let took = start.elapsed();
        assert!(took.as_secs_f64() < 3.0, "65,000 names took {took:?}");
    }
}
