//! The instruction table both text forms share: which instructions a stage holds, what
//! arguments each takes, how an argument token reads, and the [`Instr`] the values build.
//!
//! # Invariants
//!
//! * [`SIGNATURES`] and `Op::from_name` together name every stage instruction but `expr`;
//!   the computing ops take no arguments.
//! * A read argument is in range for the instruction it belongs to ([`build`] does not
//!   check again): floats are finite, entries fit a `u8`, shifts are in -8..=8.

use texshade_vm::{Instr, Op, Program, Shift};

use super::lex::{is_name, Arg};
use crate::front::builder::{parse_mask, parse_swizzle};

/// Which text form is driving the assembler: the paper's adds enumerants (`LIGHT0`,
/// `GL_TEXTURE1`), C float suffixes (`0.5f`) and quoted swizzle patterns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Dialect {
    Concise,
    Paper,
}

/// What an instruction's argument must be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum ArgKind {
    Texture,
    Param,
    Set,
    Light,
    Float,
    Entry,
    Shift,
    Swizzle,
    Mask,
}

impl ArgKind {
    pub(super) fn expected(self, dialect: Dialect) -> &'static str {
        let paper = dialect == Dialect::Paper;
        match self {
            ArgKind::Texture => "a texture name (an identifier or an unsigned integer)",
            ArgKind::Param => "a param name (an identifier or an unsigned integer)",
            ArgKind::Set if paper => "a coordinate set (an unsigned 32-bit integer or TEXTUREn)",
            ArgKind::Set => "a coordinate set (an unsigned 32-bit integer)",
            ArgKind::Light if paper => "a light (an unsigned 32-bit integer or LIGHTn)",
            ArgKind::Light => "a light (an unsigned 32-bit integer)",
            ArgKind::Float => "a finite number",
            ArgKind::Entry => "a stack position in 0..=255",
            ArgKind::Shift => "a shift in -8..=8",
            ArgKind::Swizzle => "four letters, all from rgba or all from xyzw",
            ArgKind::Mask => "one to four distinct letters, all from rgba or all from xyzw",
        }
    }
}

/// The stage-level instructions that take arguments, with their argument kinds. The
/// computing ops (`Op::from_name`) take none; `expr` is handled by each form.
const SIGNATURES: &[(&str, &[ArgKind])] = &[
    ("base_light", &[ArgKind::Light]),
    ("base_param", &[ArgKind::Set]),
    ("texture", &[ArgKind::Texture, ArgKind::Set]),
    ("texcoord", &[ArgKind::Set]),
    ("depth", &[ArgKind::Set]),
    ("lighting", &[ArgKind::Light]),
    ("color", &[]),
    ("param", &[ArgKind::Param]),
    ("constant1", &[ArgKind::Float]),
    ("constant3", &[ArgKind::Float; 3]),
    ("constant4", &[ArgKind::Float; 4]),
    ("dup", &[]),
    ("pop", &[]),
    ("swap", &[]),
    ("pick", &[ArgKind::Entry]),
    ("roll", &[ArgKind::Entry]),
    ("shift", &[ArgKind::Shift]),
    ("swizzle", &[ArgKind::Swizzle]),
    ("mask", &[ArgKind::Mask]),
];

/// Every instruction of a stage, in SPEC order (for suggestions and the paper's names).
pub(crate) fn stage_mnemonics() -> impl Iterator<Item = &'static str> {
    SIGNATURES
        .iter()
        .map(|(m, _)| *m)
        .chain(Op::ALL.iter().map(|op| op.name()))
        .chain(std::iter::once("expr"))
}

/// The top-level statements of the concise form.
pub(super) const TOP_LEVEL: [&str; 5] = ["shader", "end", "texgen", "depth_texture", "output"];

pub(super) fn signature(mnemonic: &str) -> Option<&'static [ArgKind]> {
    if let Some((_, sig)) = SIGNATURES.iter().find(|(m, _)| *m == mnemonic) {
        return Some(sig);
    }
    Op::from_name(mnemonic).map(|_| &[][..])
}

/// A parsed argument value.
#[derive(Clone, Debug)]
pub(super) enum ArgValue {
    Name(String),
    Index(u32),
    Float(f32),
    Entry(u8),
    Shift(Shift),
    Swizzle([u8; 4]),
    Mask(u8),
}

pub(super) fn parse_arg(kind: ArgKind, arg: &Arg<'_>, dialect: Dialect) -> Option<ArgValue> {
    let paper = dialect == Dialect::Paper;
    let text = arg.text;
    if arg.quoted && !(paper && matches!(kind, ArgKind::Swizzle | ArgKind::Mask)) {
        return None;
    }
    Some(match kind {
        ArgKind::Texture | ArgKind::Param => {
            if !is_name(text) {
                return None;
            }
            ArgValue::Name(text.to_string())
        }
        ArgKind::Set | ArgKind::Light => {
            let enumerant = if kind == ArgKind::Set {
                "TEXTURE"
            } else {
                "LIGHT"
            };
            let digits = if paper {
                let t = text.strip_prefix("GL_").unwrap_or(text);
                t.strip_prefix(enumerant).unwrap_or(text)
            } else {
                text
            };
            ArgValue::Index(parse_unsigned(digits)?)
        }
        ArgKind::Float => ArgValue::Float(parse_float(text, paper)?),
        ArgKind::Entry => ArgValue::Entry(parse_unsigned(text)?.try_into().ok()?),
        ArgKind::Shift => {
            let n: i32 = text.parse().ok()?;
            ArgValue::Shift(Shift::new(n)?)
        }
        ArgKind::Swizzle => ArgValue::Swizzle(parse_swizzle(text)?),
        ArgKind::Mask => ArgValue::Mask(parse_mask(text)?),
    })
}

/// Decimal digits only (Rust's parser would also take a leading `+`).
pub(super) fn parse_unsigned(text: &str) -> Option<u32> {
    if text.is_empty() || !text.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    text.parse().ok()
}

/// A finite f32; in the paper's form a C suffix `f` may follow a digit or the point.
fn parse_float(text: &str, paper: bool) -> Option<f32> {
    let mut t = text;
    if paper {
        if let Some(s) = t.strip_suffix(['f', 'F']) {
            if s.ends_with(|c: char| c.is_ascii_digit() || c == '.') {
                t = s;
            }
        }
    }
    // Only numerals: this rules out Rust's "inf", "nan" and "infinity" spellings.
    if !t
        .bytes()
        .all(|b| b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'+' | b'e' | b'E'))
    {
        return None;
    }
    let x: f32 = t.parse().ok()?;
    x.is_finite().then_some(x)
}

pub(super) fn build(mnemonic: &str, values: Vec<ArgValue>, program: &mut Program) -> Option<Instr> {
    use ArgValue as V;
    if let Some(op) = Op::from_name(mnemonic) {
        return Some(Instr::Op(op));
    }
    Some(match (mnemonic, values.as_slice()) {
        ("base_light", [V::Index(l)]) => Instr::BaseLight(*l),
        ("base_param", [V::Index(k)]) => Instr::BaseParam(*k),
        ("texture", [V::Name(t), V::Index(k)]) => Instr::Texture {
            tex: program.texture_id(t),
            set: *k,
        },
        ("texcoord", [V::Index(k)]) => Instr::TexCoord(*k),
        ("depth", [V::Index(k)]) => Instr::Depth(*k),
        ("lighting", [V::Index(l)]) => Instr::Lighting(*l),
        ("color", []) => Instr::Color,
        ("param", [V::Name(p)]) => Instr::Param(program.param_id(p)),
        ("constant1", [V::Float(c)]) => Instr::constant1(*c),
        ("constant3", [V::Float(r), V::Float(g), V::Float(b)]) => Instr::constant3(*r, *g, *b),
        ("constant4", [V::Float(r), V::Float(g), V::Float(b), V::Float(a)]) => {
            Instr::constant4(*r, *g, *b, *a)
        }
        ("dup", []) => Instr::Dup,
        ("pop", []) => Instr::Pop,
        ("swap", []) => Instr::Swap,
        ("pick", [V::Entry(n)]) => Instr::Pick(*n),
        ("roll", [V::Entry(n)]) => Instr::Roll(*n),
        ("shift", [V::Shift(s)]) => Instr::Shift(*s),
        ("swizzle", [V::Swizzle(p)]) => Instr::Swizzle(*p),
        ("mask", [V::Mask(m)]) => Instr::Mask(*m),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_are_finite_numerals() {
        assert_eq!(parse_float("-0.5", false), Some(-0.5));
        assert_eq!(parse_float("0.5f", true), Some(0.5));
        assert_eq!(parse_float("0.5f", false), None);
        assert_eq!(parse_float("inf", false), None);
        assert_eq!(parse_float("1e39", false), None);
        assert_eq!(parse_float("nan", true), None);
    }
}
