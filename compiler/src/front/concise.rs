//! The concise text form of SPEC section 2, and the assembler both text front ends share.
//!
//! ```text
//! depth_texture shadow      # our extension: `texture shadow K` pushes a depth
//! shader fig2
//!   texture a 0
//!   constant1 -0.5
//!   expr "a(0) * E0"
//! end
//! texgen fig2 2 1           # may name a stage defined later (then `check` reports it)
//! output fig2
//! ```
//!
//! One instruction per line, whitespace-separated tokens, `#` to the end of the line
//! outside a string. Every error is collected and parsing resumes at the next line, so
//! one file shows all its mistakes at once.
//!
//! The [`Assembler`] below turns "an instruction named M with these argument tokens"
//! into typed [`Instr`]s and stages; the paper's listing ([`super::paper`]) lexes its own
//! syntax and drives the same assembler, so both forms share one instruction table, one
//! set of argument rules and one set of messages.
//!
//! # Invariants of a returned program
//!
//! * Texture ids are numbered depth textures first (in declaration order), then the rest
//!   in order of first use, which is exactly the numbering that parsing the program's
//!   `Display` text gives: `parse(&p.to_string())` equals `p` up to spans.
//! * Every `texgen` and `output` names a stage of the program (it may come later in the
//!   file; [`texshade_vm::check`] reports a `texgen` that reads a stage not yet run).

use texshade_vm::{Instr, Item, Op, Program, Shift, Span, Stage, StageId, TexGen, TextureKind};

use super::builder::{parse_mask, parse_swizzle};
use super::diag::Diagnostic;

/// Parse `src` (no static checks: see [`super::parse`]).
pub fn parse(src: &str) -> Result<Program, Vec<Diagnostic>> {
    let mut asm = Assembler::new(Dialect::Concise);
    let mut offset = 0;
    for line in src.split('\n') {
        parse_line(&mut asm, src, line, offset);
        offset += line.len() + 1;
    }
    asm.finish()
}

fn parse_line(asm: &mut Assembler, src: &str, line: &str, base: usize) {
    let toks = match tokenize(line, base) {
        Ok(t) => t,
        Err(d) => return asm.error(d),
    };
    let Some((head, args)) = toks.split_first() else {
        return;
    };
    let span = Span::new(
        head.span.start as usize,
        toks[toks.len() - 1].span.end as usize,
    );
    if head.quoted {
        let msg = format!(
            "expected an instruction, found the string \"{}\"",
            head.text
        );
        return asm.error(Diagnostic::new(head.span, msg, "not an instruction"));
    }
    match head.text {
        "shader" => {
            if let Some(name) = asm.one_arg("shader", span, args) {
                if is_name(name.text) && !name.quoted {
                    asm.begin(name.text.to_string(), span);
                } else {
                    asm.bad_arg(
                        "shader",
                        &name,
                        "a stage name (an identifier or an unsigned integer)",
                    );
                    // Still open a stage so that its body and `end` do not cascade.
                    asm.begin(String::new(), span);
                }
            }
        }
        "end" => {
            if let Some(extra) = args.first() {
                asm.too_many("end", 0, extra);
            }
            asm.end(span);
        }
        "texgen" => {
            if let Some([stage, set, count]) = asm.n_args::<3>("texgen", span, args) {
                asm.texgen(&stage, &set, &count, span);
            }
        }
        "depth_texture" => {
            if let Some(name) = asm.one_arg("depth_texture", span, args) {
                asm.depth_texture(&name);
            }
        }
        "output" => {
            if let Some(name) = asm.one_arg("output", span, args) {
                asm.output(&name, span);
            }
        }
        "expr" => {
            if let Some(text) = asm.one_arg("expr", span, args) {
                if text.quoted {
                    // The token's text is the inside of the quotes; it starts one byte
                    // after the opening quote.
                    let inner = text.span.start as usize + 1;
                    let inner_text = src.get(inner..inner + text.text.len()).unwrap_or("");
                    asm.expr(inner_text, inner, span);
                } else {
                    asm.bad_arg("expr", &text, "a quoted expression such as \"a(0) * E0\"");
                }
            }
        }
        name => {
            asm.instr(name, head, args, span);
        }
    }
}

/// One token of a line: a word, or a string whose `text` is the inside of the quotes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Arg<'a> {
    pub text: &'a str,
    pub span: Span,
    pub quoted: bool,
}

/// Split one line (starting at byte `base` of the file) into tokens, stopping at `#`.
fn tokenize(line: &str, base: usize) -> Result<Vec<Arg<'_>>, Diagnostic> {
    let mut toks = Vec::new();
    let mut rest = line.char_indices().peekable();
    while let Some(&(i, c)) = rest.peek() {
        if c.is_whitespace() {
            rest.next();
        } else if c == '#' {
            break;
        } else if c == '"' {
            let Some(len) = line[i + 1..].find('"') else {
                let end = line.trim_end().len().max(i + 1);
                return Err(Diagnostic::new(
                    Span::new(base + i, base + end),
                    "unterminated string: the closing `\"` must be on the same line",
                    "string starts here",
                ));
            };
            let end = i + 1 + len;
            toks.push(Arg {
                text: &line[i + 1..end],
                span: Span::new(base + i, base + end + 1),
                quoted: true,
            });
            while rest.peek().is_some_and(|&(j, _)| j <= end) {
                rest.next();
            }
        } else {
            let mut end = line.len();
            while let Some(&(j, d)) = rest.peek() {
                if d.is_whitespace() || d == '#' || d == '"' {
                    end = j;
                    break;
                }
                rest.next();
            }
            toks.push(Arg {
                text: &line[i..end],
                span: Span::new(base + i, base + end),
                quoted: false,
            });
        }
    }
    Ok(toks)
}

/// A name of a stage, texture or param: an ASCII identifier or an unsigned integer (the
/// paper names shaders and texture objects by number).
pub(crate) fn is_name(s: &str) -> bool {
    let mut chars = s.chars();
    match chars.next() {
        Some(c) if c.is_ascii_alphabetic() || c == '_' => {
            chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
        }
        Some(c) if c.is_ascii_digit() => chars.all(|c| c.is_ascii_digit()),
        _ => false,
    }
}

/// Which text form is driving the assembler: the paper's adds enumerants (`LIGHT0`,
/// `GL_TEXTURE1`), C float suffixes (`0.5f`) and quoted swizzle patterns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Dialect {
    Concise,
    Paper,
}

/// What an instruction's argument must be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ArgKind {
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
    fn expected(self, dialect: Dialect) -> &'static str {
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
const TOP_LEVEL: [&str; 5] = ["shader", "end", "texgen", "depth_texture", "output"];

fn signature(mnemonic: &str) -> Option<&'static [ArgKind]> {
    if let Some((_, sig)) = SIGNATURES.iter().find(|(m, _)| *m == mnemonic) {
        return Some(sig);
    }
    Op::from_name(mnemonic).map(|_| &[][..])
}

/// A parsed argument value.
#[derive(Clone, Debug)]
enum ArgValue {
    Name(String),
    Index(u32),
    Float(f32),
    Entry(u8),
    Shift(Shift),
    Swizzle([u8; 4]),
    Mask(u8),
}

fn parse_arg(kind: ArgKind, arg: &Arg<'_>, dialect: Dialect) -> Option<ArgValue> {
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
pub(crate) fn parse_unsigned(text: &str) -> Option<u32> {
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

fn build(mnemonic: &str, values: Vec<ArgValue>, program: &mut Program) -> Option<Instr> {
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

/// Levenshtein distance, for "did you mean" (names are short: quadratic is fine).
pub(crate) fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let next = (diag + usize::from(ca != cb))
                .min(row[j] + 1)
                .min(row[j + 1] + 1);
            diag = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// The closest of `candidates` to `word`, if it is close enough to be a likely typo.
pub(crate) fn suggest<'c>(
    word: &str,
    candidates: impl Iterator<Item = &'c str>,
) -> Option<&'c str> {
    // Long inputs cannot be a typo of a short name; skip the quadratic work on them.
    if word.chars().count() > 40 {
        return None;
    }
    let lower = word.to_lowercase();
    let best = candidates
        .map(|c| (edit_distance(&lower, &c.to_lowercase()), c))
        .min_by_key(|(d, _)| *d)?;
    let allowed = if word.len() <= 4 { 1 } else { 2 };
    (best.0 <= allowed).then_some(best.1)
}

/// A stage being read.
struct OpenStage {
    stage: Stage,
    shift: Shift,
    /// Whether the stage is kept (a duplicate or badly named stage is read and dropped).
    keep: bool,
}

enum PendingItem {
    Stage(StageId),
    TexGen {
        name: String,
        name_span: Span,
        set: u32,
        count: u32,
        span: Span,
    },
}

/// Builds a [`Program`] from instructions named by text, collecting diagnostics.
pub(crate) struct Assembler {
    dialect: Dialect,
    program: Program,
    items: Vec<PendingItem>,
    open: Option<OpenStage>,
    output: Option<(String, Span)>,
    diags: Vec<Diagnostic>,
}

impl Assembler {
    pub(crate) fn new(dialect: Dialect) -> Assembler {
        Assembler {
            dialect,
            program: Program::new(),
            items: Vec::new(),
            open: None,
            output: None,
            diags: Vec::new(),
        }
    }

    pub(crate) fn error(&mut self, d: Diagnostic) {
        self.diags.push(d);
    }

    /// How the current form spells an instruction (for messages).
    fn spell(&self, mnemonic: &str) -> String {
        match self.dialect {
            Dialect::Concise => mnemonic.to_string(),
            Dialect::Paper => super::paper::call_name(mnemonic),
        }
    }

    pub(crate) fn bad_arg(&mut self, mnemonic: &str, arg: &Arg<'_>, expected: &str) {
        let shown = if arg.quoted {
            format!("\"{}\"", arg.text)
        } else {
            format!("`{}`", arg.text)
        };
        let msg = format!(
            "bad argument {shown} to `{}`: expected {expected}",
            self.spell(mnemonic)
        );
        self.error(Diagnostic::new(
            arg.span,
            msg,
            format!("expected {expected}"),
        ));
    }

    pub(crate) fn too_many(&mut self, mnemonic: &str, wanted: usize, extra: &Arg<'_>) {
        let msg = format!(
            "too many arguments: `{}` takes {}",
            self.spell(mnemonic),
            count_text(wanted)
        );
        self.error(Diagnostic::new(extra.span, msg, "unexpected argument"));
    }

    fn too_few(&mut self, mnemonic: &str, wanted: usize, found: usize, span: Span) {
        let msg = format!(
            "too few arguments: `{}` takes {}, found {found}",
            self.spell(mnemonic),
            count_text(wanted)
        );
        self.error(Diagnostic::new(
            span,
            msg,
            format!("expected {}", count_text(wanted)),
        ));
    }

    /// Exactly `N` arguments, or a diagnostic.
    pub(crate) fn n_args<'a, const N: usize>(
        &mut self,
        mnemonic: &str,
        span: Span,
        args: &[Arg<'a>],
    ) -> Option<[Arg<'a>; N]> {
        if args.len() > N {
            self.too_many(mnemonic, N, &args[N]);
            return None;
        }
        match <[Arg<'a>; N]>::try_from(args) {
            Ok(a) => Some(a),
            Err(_) => {
                self.too_few(mnemonic, N, args.len(), span);
                None
            }
        }
    }

    pub(crate) fn one_arg<'a>(
        &mut self,
        mnemonic: &str,
        span: Span,
        args: &[Arg<'a>],
    ) -> Option<Arg<'a>> {
        self.n_args::<1>(mnemonic, span, args).map(|[a]| a)
    }

    /// `shader NAME` / `BeginShader(NAME)`; `span` is the whole statement.
    pub(crate) fn begin(&mut self, name: String, span: Span) {
        if let Some(open) = self.open.take() {
            let msg = format!(
                "`{}` inside shader `{}`: a stage must be closed with `{}` first",
                self.spell("shader"),
                open.stage.name,
                self.spell("end")
            );
            self.error(Diagnostic::new(span, msg, "previous stage still open"));
            self.close(open);
        }
        let mut keep = !name.is_empty();
        if keep && self.stage_named(&name) {
            let msg = format!("duplicate stage name `{name}`: it is defined twice");
            self.error(Diagnostic::new(span, msg, "defined again here"));
            keep = false;
        }
        self.open = Some(OpenStage {
            stage: Stage {
                name,
                span,
                instrs: Vec::new(),
                spans: Vec::new(),
            },
            shift: Shift::ZERO,
            keep,
        });
    }

    fn stage_named(&self, name: &str) -> bool {
        self.program.find_stage(name).is_some()
            || self
                .open
                .as_ref()
                .is_some_and(|o| o.keep && o.stage.name == name)
    }

    /// `end` / `EndShader()`.
    pub(crate) fn end(&mut self, span: Span) {
        match self.open.take() {
            Some(open) => self.close(open),
            None => {
                let msg = format!("`{}` outside a shader", self.spell("end"));
                self.error(Diagnostic::new(span, msg, "no stage is open"));
            }
        }
    }

    fn close(&mut self, open: OpenStage) {
        if !open.keep {
            return;
        }
        if self.program.stages.len() > u16::MAX as usize {
            let msg = "too many stages: a program holds at most 65536";
            self.error(Diagnostic::new(open.stage.span, msg, "one stage too many"));
            return;
        }
        let id = StageId(self.program.stages.len() as u16);
        self.program.stages.push(open.stage);
        self.items.push(PendingItem::Stage(id));
    }

    /// Reports a top-level statement met inside a stage; true if it was one.
    fn refuse_inside_stage(&mut self, mnemonic: &str, span: Span) -> bool {
        let Some(open) = &self.open else {
            return false;
        };
        let msg = format!(
            "`{}` inside shader `{}`: it belongs between stages",
            self.spell(mnemonic),
            open.stage.name
        );
        self.error(Diagnostic::new(span, msg, "not allowed in a stage"));
        true
    }

    /// `texgen STAGE K N`; the stage name is resolved when the whole file is read.
    pub(crate) fn texgen(&mut self, stage: &Arg<'_>, set: &Arg<'_>, count: &Arg<'_>, span: Span) {
        if self.refuse_inside_stage("texgen", span) {
            return;
        }
        let name = self.stage_name_arg("texgen", stage);
        let set_v = parse_arg(ArgKind::Set, set, self.dialect);
        let count_v = parse_unsigned(count.text).filter(|_| !count.quoted);
        if set_v.is_none() {
            self.bad_arg("texgen", set, ArgKind::Set.expected(self.dialect));
        }
        if count_v.is_none() {
            self.bad_arg("texgen", count, "a count (an unsigned 32-bit integer)");
        }
        if let (Some(name), Some(ArgValue::Index(set)), Some(count)) = (name, set_v, count_v) {
            self.items.push(PendingItem::TexGen {
                name,
                name_span: stage.span,
                set,
                count,
                span,
            });
        }
    }

    /// A stage name argument; the paper's numeric ids are normalised ("01" is "1").
    pub(crate) fn stage_name_arg(&mut self, mnemonic: &str, arg: &Arg<'_>) -> Option<String> {
        let name = if arg.quoted || !is_name(arg.text) {
            None
        } else if self.dialect == Dialect::Paper
            && arg.text.starts_with(|c: char| c.is_ascii_digit())
        {
            parse_unsigned(arg.text).map(|n| n.to_string())
        } else {
            Some(arg.text.to_string())
        };
        if name.is_none() {
            self.bad_arg(
                mnemonic,
                arg,
                "a stage name (an identifier or an unsigned integer)",
            );
        }
        name
    }

    /// `depth_texture NAME`: a declaration for the whole program.
    pub(crate) fn depth_texture(&mut self, name: &Arg<'_>) {
        if self.refuse_inside_stage("depth_texture", name.span) {
            return;
        }
        match parse_arg(ArgKind::Texture, name, self.dialect) {
            Some(ArgValue::Name(n)) => {
                self.program.declare_depth_texture(&n);
            }
            _ => self.bad_arg(
                "depth_texture",
                name,
                ArgKind::Texture.expected(self.dialect),
            ),
        }
    }

    /// `output NAME`: the stage whose result is the fragment colour.
    pub(crate) fn output(&mut self, name: &Arg<'_>, span: Span) {
        if self.refuse_inside_stage("output", span) {
            return;
        }
        if self.output.is_some() {
            let msg = format!(
                "`{}` given twice: a program has one output",
                self.spell("output")
            );
            self.error(Diagnostic::new(span, msg, "second output"));
            return;
        }
        if let Some(n) = self.stage_name_arg("output", name) {
            self.output = Some((n, name.span));
        }
    }

    /// A stage instruction named `mnemonic` (never `expr`), or an error saying why not.
    pub(crate) fn instr(&mut self, mnemonic: &str, head: &Arg<'_>, args: &[Arg<'_>], span: Span) {
        let Some(sig) = signature(mnemonic) else {
            return self.unknown(mnemonic, head);
        };
        if self.open.is_none() {
            let msg = format!("`{}` outside a shader", self.spell(mnemonic));
            let label = format!(
                "instructions go between `{}` and `{}`",
                self.spell("shader"),
                self.spell("end")
            );
            return self.error(Diagnostic::new(span, msg, label));
        }
        if args.len() > sig.len() {
            return self.too_many(mnemonic, sig.len(), &args[sig.len()]);
        }
        if args.len() < sig.len() {
            return self.too_few(mnemonic, sig.len(), args.len(), span);
        }
        let mut values = Vec::with_capacity(sig.len());
        for (kind, arg) in sig.iter().zip(args) {
            match parse_arg(*kind, arg, self.dialect) {
                Some(v) => values.push(v),
                None => self.bad_arg(mnemonic, arg, kind.expected(self.dialect)),
            }
        }
        if values.len() != sig.len() {
            return;
        }
        if let Some(instr) = build(mnemonic, values, &mut self.program) {
            self.push(instr, span);
        }
    }

    fn push(&mut self, instr: Instr, span: Span) {
        if let Some(open) = &mut self.open {
            if let Instr::Shift(s) = instr {
                open.shift = s;
            }
            open.stage.instrs.push(instr);
            open.stage.spans.push(span);
        }
    }

    fn unknown(&mut self, mnemonic: &str, head: &Arg<'_>) {
        let msg = format!("unknown instruction `{}`", head.text);
        let label = match self.dialect {
            Dialect::Concise => suggest(mnemonic, stage_mnemonics().chain(TOP_LEVEL)),
            Dialect::Paper => None,
        }
        .map_or_else(
            || "not an instruction".to_string(),
            |s| format!("did you mean `{s}`?"),
        );
        self.error(Diagnostic::new(head.span, msg, label));
    }

    /// `expr "..."`: `inner` is the text between the quotes, starting at byte `offset`.
    pub(crate) fn expr(&mut self, inner: &str, offset: usize, span: Span) {
        let Some(open) = &mut self.open else {
            let msg = format!("`{}` outside a shader", self.spell("expr"));
            return self.error(Diagnostic::new(span, msg, "not in a stage"));
        };
        let mut instrs = Vec::new();
        let mut spans = Vec::new();
        match super::expr::compile(
            inner,
            offset,
            open.shift,
            &mut self.program,
            &mut instrs,
            &mut spans,
        ) {
            Ok(()) => {
                // Keep one span per instruction whatever the infix compiler returned.
                spans.resize(instrs.len(), span);
                open.stage.instrs.extend(instrs);
                open.stage.spans.extend(spans);
            }
            Err(diags) => self.diags.extend(diags),
        }
    }

    /// Resolve names and return the program, or every diagnostic in source order.
    pub(crate) fn finish(mut self) -> Result<Program, Vec<Diagnostic>> {
        if let Some(open) = self.open.take() {
            let msg = format!(
                "missing `{}`: shader `{}` is never closed",
                self.spell("end"),
                open.stage.name
            );
            self.error(Diagnostic::new(
                open.stage.span,
                msg,
                "this stage has no end",
            ));
            self.close(open);
        }
        let items = std::mem::take(&mut self.items);
        for item in items {
            match item {
                PendingItem::Stage(id) => self.program.items.push(Item::Stage(id)),
                PendingItem::TexGen {
                    name,
                    name_span,
                    set,
                    count,
                    span,
                } => match self.program.find_stage(&name) {
                    Some(stage) => self.program.items.push(Item::TexGen(TexGen {
                        stage,
                        set,
                        count,
                        span,
                    })),
                    None => {
                        let msg = format!("texgen of a missing stage `{name}`");
                        self.error(Diagnostic::new(name_span, msg, "no stage has this name"));
                    }
                },
            }
        }
        if let Some((name, span)) = self.output.take() {
            match self.program.find_stage(&name) {
                Some(id) => self.program.output = Some(id),
                None => {
                    let msg = format!("output of a missing stage `{name}`");
                    self.error(Diagnostic::new(span, msg, "no stage has this name"));
                }
            }
        }
        for (what, n) in [
            ("texture names", self.program.textures.len()),
            ("param names", self.program.params.len()),
        ] {
            if n > u16::MAX as usize + 1 {
                let msg = format!("too many {what}: a program holds at most 65536");
                self.error(Diagnostic::new(Span::default(), msg, "here"));
            }
        }
        if !self.diags.is_empty() {
            self.diags.sort_by_key(|d| d.span.start);
            return Err(self.diags);
        }
        number_depth_textures_first(&mut self.program);
        Ok(self.program)
    }
}

fn count_text(n: usize) -> String {
    match n {
        0 => "no arguments".to_string(),
        1 => "1 argument".to_string(),
        n => format!("{n} arguments"),
    }
}

/// Renumber textures as the program's `Display` text would number them on reading:
/// declared depth textures first, then the others in order of first use.
fn number_depth_textures_first(program: &mut Program) {
    let n = program.textures.len();
    let kind = |i: usize| program.texture_kinds.get(i).copied().unwrap_or_default();
    let order: Vec<usize> = (0..n)
        .filter(|&i| kind(i) == TextureKind::Depth)
        .chain((0..n).filter(|&i| kind(i) != TextureKind::Depth))
        .collect();
    if order.iter().enumerate().all(|(new, &old)| new == old) {
        return;
    }
    let mut new_of_old = vec![0u16; n];
    for (new, &old) in order.iter().enumerate() {
        new_of_old[old] = new as u16;
    }
    program.textures = order.iter().map(|&i| program.textures[i].clone()).collect();
    program.texture_kinds = order.iter().map(|&i| kind(i)).collect();
    for stage in &mut program.stages {
        for instr in &mut stage.instrs {
            if let Instr::Texture { tex, .. } = instr {
                tex.0 = new_of_old.get(tex.0 as usize).copied().unwrap_or(tex.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_single_edits() {
        assert_eq!(edit_distance("modulat", "modulate"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("swap", "swap"), 0);
        assert_eq!(suggest("modulat", stage_mnemonics()), Some("modulate"));
        assert_eq!(suggest("zzzzzzzz", stage_mnemonics()), None);
    }

    #[test]
    fn tokens_and_strings() {
        let toks = tokenize("  expr \"a # b\" # c", 10).unwrap();
        assert_eq!(toks.len(), 2);
        assert_eq!(toks[1].text, "a # b");
        assert!(toks[1].quoted);
        assert_eq!(toks[1].span, Span::new(17, 24));
        assert!(tokenize("expr \"abc", 0).is_err());
    }

    #[test]
    fn floats_are_finite_numerals() {
        assert_eq!(parse_float("-0.5", false), Some(-0.5));
        assert_eq!(parse_float("0.5f", true), Some(0.5));
        assert_eq!(parse_float("0.5f", false), None);
        assert_eq!(parse_float("inf", false), None);
        assert_eq!(parse_float("1e39", false), None);
        assert_eq!(parse_float("nan", true), None);
    }

    #[test]
    fn depth_textures_are_numbered_first() {
        let p = parse("shader s\n texture a 0\n texture d 0\n lt\nend\ndepth_texture d\n").unwrap();
        assert_eq!(p.textures, ["d", "a"]);
        let again = parse(&p.to_string()).unwrap();
        assert_eq!(again.textures, p.textures);
        assert_eq!(again.stages[0].instrs, p.stages[0].instrs);
    }
}
