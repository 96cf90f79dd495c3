//! The paper's own listing form, accepted verbatim (Figure 2 pasted as it stands):
//!
//! ```text
//! BeginShader(1);
//!     ShaderBaseLight(LIGHT0); // (actually, is default)
//!     ShaderTexture(a,0); // a(0)
//!     ShaderConstant1(-0.5f);
//!     ShaderShift(1);
//!     ShaderAdd();
//! EndShader();
//! ShaderTexGen(1, TEXTURE2, 2);
//! ```
//!
//! C-like lexing: free whitespace and newlines, `//` and `/* */` comments, statements
//! ending in `;`. Each call is an instruction of SPEC section 2 in CamelCase with the
//! `Shader` prefix; `ShaderDepthTexture(t)` and `ShaderOutput(s)` are our extensions.
//! Enumerants `LIGHTn`/`GL_LIGHTn` and `TEXTUREn`/`GL_TEXTUREn` stand for n; floats may
//! carry a C `f` suffix. A stage is named by its `BeginShader` id written as a decimal
//! number ("1"), so `ShaderTexGen(1, ...)` finds it.
//!
//! The statements drive the same assembler (`concise::assemble`) as the concise form, so both forms share
//! one instruction table and the same messages (spelled with the paper's names here).

use texshade_vm::{Program, Span};

use super::concise::{stage_mnemonics, suggest, Arg, Assembler, Dialect};
use super::diag::Diagnostic;

/// Parse `src` (no static checks: see [`super::parse`]).
pub fn parse(src: &str) -> Result<Program, Vec<Diagnostic>> {
    let src = &*super::text::lexable(src);
    let mut asm = Assembler::new(Dialect::Paper);
    let toks = lex(src, &mut asm);
    let mut parser = Parser {
        toks: &toks,
        pos: 0,
        asm: &mut asm,
        src_len: src.len(),
    };
    while parser.pos < toks.len() {
        parser.statement();
    }
    asm.finish()
}

/// The paper's call for a concise mnemonic: `modulate` -> `ShaderModulate`.
pub(crate) fn call_name(mnemonic: &str) -> String {
    match mnemonic {
        "shader" => "BeginShader".to_string(),
        "end" => "EndShader".to_string(),
        "texcoord" => "ShaderTexCoord".to_string(),
        m => {
            let mut out = String::from("Shader");
            for word in m.split('_') {
                let mut cs = word.chars();
                if let Some(c) = cs.next() {
                    out.push(c.to_ascii_uppercase());
                    out.extend(cs);
                }
            }
            out
        }
    }
}

/// Calls allowed between stages, besides `BeginShader`.
const TOP_LEVEL: [&str; 4] = [
    "EndShader",
    "ShaderTexGen",
    "ShaderDepthTexture",
    "ShaderOutput",
];

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Ident,
    Number,
    Str,
    Punct(char),
}

#[derive(Clone, Copy, Debug)]
struct Tok<'a> {
    kind: Kind,
    /// For a string, the inside of the quotes.
    text: &'a str,
    span: Span,
}

impl<'a> Tok<'a> {
    fn arg(&self) -> Arg<'a> {
        Arg {
            text: self.text,
            span: self.span,
            quoted: self.kind == Kind::Str,
        }
    }
}

fn lex<'a>(src: &'a str, asm: &mut Assembler) -> Vec<Tok<'a>> {
    let bytes = src.as_bytes();
    let mut toks = Vec::new();
    let mut i = 0;
    let at = |j: usize| bytes.get(j).copied().unwrap_or(0);
    while i < bytes.len() {
        let c = bytes[i];
        let start = i;
        if c.is_ascii_whitespace() {
            i += 1;
        } else if c == b'/' && at(i + 1) == b'/' {
            i = src[i..].find('\n').map_or(src.len(), |n| i + n);
        } else if c == b'/' && at(i + 1) == b'*' {
            match src[i + 2..].find("*/") {
                Some(n) => i += 2 + n + 2,
                None => {
                    asm.error(Diagnostic::new(
                        Span::new(i, i + 2),
                        "unterminated comment: `/*` without `*/`",
                        "comment starts here",
                    ));
                    i = src.len();
                }
            }
        } else if c == b'"' {
            let inner = &src[i + 1..];
            match inner.find(['"', '\n']) {
                Some(n) if inner.as_bytes()[n] == b'"' => {
                    toks.push(Tok {
                        kind: Kind::Str,
                        text: &inner[..n],
                        span: Span::new(i, i + n + 2),
                    });
                    i += n + 2;
                }
                other => {
                    let end = other.map_or(src.len(), |n| i + 1 + n);
                    asm.error(Diagnostic::new(
                        Span::new(i, end),
                        "unterminated string: the closing `\"` must be on the same line",
                        "string starts here",
                    ));
                    i = end;
                }
            }
        } else if c.is_ascii_alphabetic() || c == b'_' {
            while at(i).is_ascii_alphanumeric() || at(i) == b'_' {
                i += 1;
            }
            toks.push(Tok {
                kind: Kind::Ident,
                text: &src[start..i],
                span: Span::new(start, i),
            });
        } else if starts_number(c, at(i + 1), at(i + 2)) {
            i += 1;
            loop {
                let d = at(i);
                let exp_sign = matches!(d, b'+' | b'-') && matches!(at(i - 1), b'e' | b'E');
                if d.is_ascii_alphanumeric() || d == b'.' || d == b'_' || exp_sign {
                    i += 1;
                } else {
                    break;
                }
            }
            toks.push(Tok {
                kind: Kind::Number,
                text: &src[start..i],
                span: Span::new(start, i),
            });
        } else if matches!(c, b'(' | b')' | b',' | b';' | b'+' | b'-') {
            i += 1;
            toks.push(Tok {
                kind: Kind::Punct(c as char),
                text: &src[start..i],
                span: Span::new(start, i),
            });
        } else {
            let ch = src[i..].chars().next().unwrap_or('\u{fffd}');
            i += ch.len_utf8();
            asm.error(Diagnostic::new(
                Span::new(start, i),
                format!("unexpected character `{}`", ch.escape_debug()),
                "not part of a statement",
            ));
        }
    }
    toks
}

/// A number starts with a digit, `.digit`, or a sign before either.
fn starts_number(c: u8, next: u8, next2: u8) -> bool {
    let digit_or_point = |a: u8, b: u8| a.is_ascii_digit() || (a == b'.' && b.is_ascii_digit());
    digit_or_point(c, next) || (matches!(c, b'+' | b'-') && digit_or_point(next, next2))
}

struct Parser<'t, 'a> {
    toks: &'t [Tok<'a>],
    pos: usize,
    asm: &'t mut Assembler,
    src_len: usize,
}

/// `Name(arg, ...)` as read, before it is given meaning.
struct Call<'a> {
    name: Tok<'a>,
    args: Vec<Arg<'a>>,
    span: Span,
}

impl<'a> Parser<'_, 'a> {
    fn peek(&self) -> Option<Tok<'a>> {
        self.toks.get(self.pos).copied()
    }

    fn is_punct(&self, c: char) -> bool {
        self.peek().is_some_and(|t| t.kind == Kind::Punct(c))
    }

    fn eof_span(&self) -> Span {
        Span::new(self.src_len, self.src_len)
    }

    /// Skip to just after the next `;` (error recovery).
    fn skip_statement(&mut self) {
        while let Some(t) = self.peek() {
            self.pos += 1;
            if t.kind == Kind::Punct(';') {
                break;
            }
        }
    }

    fn statement(&mut self) {
        match self.call() {
            Some(call) => self.apply(call),
            None => self.skip_statement(),
        }
    }

    /// `Name ( args ) ;`, reporting what is missing; `None` after an error.
    fn call(&mut self) -> Option<Call<'a>> {
        let name = self.peek()?;
        if name.kind != Kind::Ident {
            let found = if name.kind == Kind::Str {
                format!("\"{}\"", name.text)
            } else {
                format!("`{}`", name.text)
            };
            let msg = format!("expected a call such as `ShaderAdd();`, found {found}");
            self.asm
                .error(Diagnostic::new(name.span, msg, "expected a call"));
            return None;
        }
        self.pos += 1;
        if !self.is_punct('(') {
            let span = self.peek().map_or(self.eof_span(), |t| t.span);
            let msg = format!("expected `(` after `{}`", name.text);
            self.asm.error(Diagnostic::new(span, msg, "expected `(`"));
            return None;
        }
        self.pos += 1;
        let mut args = Vec::new();
        let close = loop {
            if self.is_punct(')') && args.is_empty() {
                let t = self.peek()?;
                self.pos += 1;
                break t;
            }
            let first = self.pos;
            while self
                .peek()
                .is_some_and(|t| !matches!(t.kind, Kind::Punct(',' | ')' | ';')))
            {
                self.pos += 1;
            }
            let Some(end) = self.peek() else {
                let msg = format!("unclosed `(` in `{}(`: expected `)`", name.text);
                self.asm
                    .error(Diagnostic::new(self.eof_span(), msg, "expected `)`"));
                return None;
            };
            if end.kind == Kind::Punct(';') {
                let msg = format!("expected `)` to close `{}(`", name.text);
                self.asm
                    .error(Diagnostic::new(end.span, msg, "expected `)`"));
                return None;
            }
            let arg_toks = &self.toks[first..self.pos];
            match arg_toks {
                [one] if matches!(one.kind, Kind::Ident | Kind::Number | Kind::Str) => {
                    args.push(one.arg())
                }
                [] => {
                    let msg = format!("missing argument in `{}(...)`", name.text);
                    self.asm
                        .error(Diagnostic::new(end.span, msg, "expected an argument"));
                    return None;
                }
                [first_tok, ..] => {
                    let last = arg_toks[arg_toks.len() - 1];
                    let span = Span::new(first_tok.span.start as usize, last.span.end as usize);
                    let msg = format!(
                        "bad argument to `{}`: expected a single name, number or string",
                        name.text
                    );
                    self.asm
                        .error(Diagnostic::new(span, msg, "expected one value"));
                    return None;
                }
            }
            self.pos += 1;
            if end.kind == Kind::Punct(')') {
                break end;
            }
        };
        let span = Span::new(name.span.start as usize, close.span.end as usize);
        if self.is_punct(';') {
            self.pos += 1;
        } else {
            let at = Span::new(close.span.end as usize, close.span.end as usize);
            let msg = format!("expected `;` after `{}(...)`", name.text);
            self.asm.error(Diagnostic::new(at, msg, "expected `;`"));
        }
        Some(Call { name, args, span })
    }

    fn apply(&mut self, call: Call<'a>) {
        let Call { name, args, span } = call;
        let asm = &mut *self.asm;
        match name.text {
            "BeginShader" => {
                let Some(id) = asm.one_arg("shader", span, &args) else {
                    return;
                };
                let stage = asm.stage_name_arg("shader", &id);
                if stage.as_deref() == Some("0") {
                    let msg = "shader identifier 0 is reserved for default OpenGL behaviour";
                    asm.error(Diagnostic::new(id.span, msg, "use another id"));
                    asm.begin(String::new(), span);
                } else {
                    asm.begin(stage.unwrap_or_default(), span);
                }
            }
            "EndShader" => {
                if let Some(extra) = args.first() {
                    asm.too_many("end", 0, extra);
                }
                asm.end(span);
            }
            "ShaderTexGen" => {
                if let Some([s, k, n]) = asm.n_args::<3>("texgen", span, &args) {
                    asm.texgen(&s, &k, &n, span);
                }
            }
            "ShaderDepthTexture" => {
                if let Some(t) = asm.one_arg("depth_texture", span, &args) {
                    asm.depth_texture(&t);
                }
            }
            "ShaderOutput" => {
                if let Some(s) = asm.one_arg("output", span, &args) {
                    asm.output(&s, span);
                }
            }
            "ShaderExpr" => {
                if let Some(text) = asm.one_arg("expr", span, &args) {
                    if text.quoted {
                        asm.expr(text.text, text.span.start as usize + 1, span);
                    } else {
                        asm.bad_arg("expr", &text, "a quoted expression such as \"a(0) * E0\"");
                    }
                }
            }
            other => match stage_mnemonics().find(|m| call_name(m) == other) {
                Some(mnemonic) => asm.instr(mnemonic, &name.arg(), &args, span),
                None => {
                    let names: Vec<String> = stage_mnemonics().map(call_name).collect();
                    let candidates = names
                        .iter()
                        .map(String::as_str)
                        .chain(TOP_LEVEL)
                        .chain(["BeginShader"]);
                    let label = suggest(other, candidates).map_or_else(
                        || "not a shader call".to_string(),
                        |s| format!("did you mean `{s}`?"),
                    );
                    let msg = format!("unknown instruction `{other}`");
                    asm.error(Diagnostic::new(name.span, msg, label));
                }
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use texshade_vm::Instr;

    #[test]
    fn call_names_follow_the_paper() {
        assert_eq!(call_name("base_light"), "ShaderBaseLight");
        assert_eq!(call_name("texcoord"), "ShaderTexCoord");
        assert_eq!(call_name("constant1"), "ShaderConstant1");
        assert_eq!(call_name("dot3"), "ShaderDot3");
    }

    #[test]
    fn enumerants_suffixes_and_comments() {
        let src = "/* head */ BeginShader(7); ShaderBaseLight(GL_LIGHT2);\n\
                   ShaderTexCoord(TEXTURE1); // c\n ShaderConstant1(-0.5f); ShaderAdd(); EndShader();";
        let p = parse(src).unwrap();
        assert_eq!(p.stages[0].name, "7");
        assert_eq!(p.stages[0].instrs[0], Instr::BaseLight(2));
        assert_eq!(p.stages[0].instrs[1], Instr::TexCoord(1));
        assert_eq!(p.stages[0].instrs[2], Instr::constant1(-0.5));
    }
}
