//! The infix language of `expr "..."` (the paper's `ShaderExpr`), compiled to the same
//! stack instructions the postfix form would use.
//!
//! ```text
//! expr    := sum (('<<' | '>>') INT)*          shifts bind looser than + and -
//! sum     := product (('+' | '-') product)*
//! product := unary ('*' unary)*
//! unary   := '-' unary | postfix
//! postfix := primary ('.' SWIZZLE)*
//! primary := NUMBER | NAME '(' args ')' | NAME | '(' expr ')'
//! ```
//!
//! Leaves: `a(0)` is `texture a 0` (any name that is not a function, followed by one
//! integer coordinate-set index), `E0` is `lighting 0`, `t0` is `texcoord 0`, `color` is
//! the vertex colour and a number is `constant1`. Functions: `dot3 dot4 lerp min max abs
//! select`. `a + b` is `add`, `a - b` is `sub`, `a * b` is `modulate`, `-x` is `negate`
//! except that minus a number literal is the negative constant (`-0.5` is `constant1
//! -0.5`, which pushes the same bits as `constant1 0.5` `negate` would).
//!
//! # Shifts
//!
//! `x << n` and `x >> n` do not compute anything themselves: they set the shift state of
//! the operation `x` ends with (shifts through swizzles, which commute with the per-component
//! scale and clamp). Nested shifts add up. Every operation not wrapped runs at shift 0,
//! whatever the surrounding state; a `shift` instruction is emitted only where the state
//! must change, and the surrounding state is restored at the end if it was changed.
//!
//! # Implementation
//!
//! The parser appends nodes to an arena in post-order, which is exactly the order the stack
//! program evaluates them, so code generation is one linear walk and nothing but the
//! syntactic nesting (parentheses, unary minus, call arguments) recurses; that nesting is
//! limited to [`MAX_NESTING`] levels so no input can overflow the native stack.
//!
//! Spans: every instruction carries the span of the smallest piece of source that denotes
//! the value it computes, including the parentheses and shift wrappers around it.

use texshade_vm::{Instr, Op, Program, Shift, Span};

use super::builder::parse_swizzle;
use super::diag::Diagnostic;

/// Deepest syntactic nesting accepted (parentheses, unary minus, call arguments).
pub const MAX_NESTING: usize = 128;

/// Compile the infix expression `src` into stack instructions appended to `out`, with one
/// span per instruction in `spans` (byte offsets into the whole file: `offset` is where
/// `src` starts). `shift` is the surrounding shift state: operations not wrapped by
/// `<<`/`>>` run at shift 0 and the surrounding state is restored afterwards. Texture
/// names are interned into `program`. The net effect is to push exactly one value.
///
/// On error nothing is appended and `program` is left unchanged.
pub fn compile(
    src: &str,
    offset: usize,
    shift: Shift,
    program: &mut Program,
    out: &mut Vec<Instr>,
    spans: &mut Vec<Span>,
) -> Result<(), Vec<Diagnostic>> {
    let mut sink = Sink {
        offset,
        errors: Vec::new(),
    };
    let tokens = lex(src, &mut sink);
    if !sink.errors.is_empty() {
        return Err(sink.errors);
    }
    if tokens.is_empty() {
        sink.error(
            0,
            src.len(),
            "empty expression",
            "expected an expression here",
        );
        return Err(sink.errors);
    }
    let mut parser = Parser {
        src,
        tokens,
        pos: 0,
        depth: 0,
        nodes: Vec::new(),
        sink,
    };
    // A syntax error aborts the parse; its diagnostic is already in the sink.
    let parsed = parser.parse_all();
    if parsed.is_err() || !parser.sink.errors.is_empty() {
        if parser.sink.errors.is_empty() {
            parser
                .sink
                .error(0, src.len(), "malformed expression", "in this expression");
        }
        return Err(parser.sink.errors);
    }
    emit(&parser.nodes, shift, offset, program, out, spans);
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Diagnostics

/// Collects diagnostics, turning positions in `src` into positions in the whole file.
struct Sink {
    offset: usize,
    errors: Vec<Diagnostic>,
}

impl Sink {
    fn span(&self, start: usize, end: usize) -> Span {
        Span::new(
            self.offset.saturating_add(start),
            self.offset.saturating_add(end),
        )
    }

    fn error(&mut self, start: usize, end: usize, message: impl Into<String>, label: &str) {
        let span = self.span(start, end);
        self.errors.push(Diagnostic::new(span, message, label));
    }
}

/// A syntax error has been recorded and the parse cannot go on.
struct Abort;

type Parsed<T> = Result<T, Abort>;

// ---------------------------------------------------------------------------------------
// Lexer

#[derive(Clone, Copy, Debug, PartialEq)]
enum Tok {
    Name,
    /// A number literal; `integer` when it is plain decimal digits.
    Number {
        integer: bool,
    },
    Plus,
    Minus,
    Star,
    LParen,
    RParen,
    Comma,
    Dot,
    Shl,
    Shr,
}

#[derive(Clone, Copy, Debug)]
struct Token {
    tok: Tok,
    start: usize,
    end: usize,
}

fn is_name_start(c: u8) -> bool {
    c.is_ascii_alphabetic() || c == b'_'
}

fn is_name_char(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// Split `src` into tokens, recording every character that cannot start one.
fn lex(src: &str, sink: &mut Sink) -> Vec<Token> {
    let bytes = src.as_bytes();
    let at = |i: usize| bytes.get(i).copied().unwrap_or(0);
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        let start = i;
        let single = |tok| Some((tok, start + 1));
        let lexed = match c {
            b' ' | b'\t' | b'\n' | b'\r' => {
                i += 1;
                continue;
            }
            b'+' => single(Tok::Plus),
            b'-' => single(Tok::Minus),
            b'*' => single(Tok::Star),
            b'(' => single(Tok::LParen),
            b')' => single(Tok::RParen),
            b',' => single(Tok::Comma),
            b'.' if at(i + 1).is_ascii_digit() => Some(lex_number(bytes, i)),
            b'.' => single(Tok::Dot),
            b'<' if at(i + 1) == b'<' => Some((Tok::Shl, i + 2)),
            b'>' if at(i + 1) == b'>' => Some((Tok::Shr, i + 2)),
            c if c.is_ascii_digit() => Some(lex_number(bytes, i)),
            c if is_name_start(c) => {
                let mut j = i + 1;
                while is_name_char(at(j)) {
                    j += 1;
                }
                Some((Tok::Name, j))
            }
            _ => None,
        };
        match lexed {
            Some((tok, end)) => {
                if matches!(tok, Tok::Number { .. }) && is_name_char(at(end)) {
                    // `2x`, `1e`, `0.5abc`: one malformed literal rather than two tokens.
                    let mut j = end;
                    while is_name_char(at(j)) {
                        j += 1;
                    }
                    sink.error(
                        start,
                        j,
                        format!("malformed number `{}`", &src[start..j]),
                        "not a number",
                    );
                    i = j;
                } else {
                    tokens.push(Token { tok, start, end });
                    i = end;
                }
            }
            None => {
                let ch = src[start..].chars().next().unwrap_or('\u{fffd}');
                let end = start + ch.len_utf8();
                let label = match ch {
                    '<' => "did you mean `<<`?",
                    '>' => "did you mean `>>`?",
                    '/' => "division is not an operation of the machine",
                    _ => "not part of the infix language",
                };
                sink.error(
                    start,
                    end,
                    format!("unexpected character `{}`", ch.escape_debug()),
                    label,
                );
                i = end;
            }
        }
    }
    tokens
}

/// `digits [. digits] [(e|E) [+|-] digits]`, or `. digits ...`; returns the token and
/// where it ends.
fn lex_number(bytes: &[u8], start: usize) -> (Tok, usize) {
    let at = |i: usize| bytes.get(i).copied().unwrap_or(0);
    let digits = |mut i: usize| {
        while at(i).is_ascii_digit() {
            i += 1;
        }
        i
    };
    let mut i = digits(start);
    let mut integer = true;
    if at(i) == b'.' && at(i + 1).is_ascii_digit() {
        integer = false;
        i = digits(i + 1);
    }
    if matches!(at(i), b'e' | b'E') {
        let sign = usize::from(matches!(at(i + 1), b'+' | b'-'));
        if at(i + 1 + sign).is_ascii_digit() {
            integer = false;
            i = digits(i + 1 + sign);
        }
    }
    (Tok::Number { integer }, i)
}

// ---------------------------------------------------------------------------------------
// Syntax tree: an arena in post-order

/// Index of a node in the parser's arena.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct NodeId(usize);

#[derive(Clone, Copy, Debug, PartialEq)]
enum NodeKind<'s> {
    Texture {
        name: &'s str,
        set: u32,
    },
    TexCoord(u32),
    Lighting(u32),
    Color,
    Constant(f32),
    /// An operation; its operands are the nodes just before it, as on the stack.
    Op(Op),
    Swizzle {
        pattern: [u8; 4],
        of: NodeId,
    },
}

#[derive(Clone, Copy, Debug)]
struct Node<'s> {
    kind: NodeKind<'s>,
    /// Position in `src` (not yet offset).
    start: usize,
    end: usize,
    /// The shift state an `Op` runs under (the sum of the shifts wrapping it).
    shift: i32,
}

impl NodeKind<'_> {
    /// What a leaf is, for the "shift of a leaf" message.
    fn leaf_description(&self) -> Option<&'static str> {
        Some(match self {
            NodeKind::Texture { .. } => "a texture lookup",
            NodeKind::TexCoord(_) => "a texture coordinate",
            NodeKind::Lighting(_) => "a light's colour",
            NodeKind::Color => "the vertex colour",
            NodeKind::Constant(_) => "a constant",
            NodeKind::Op(_) | NodeKind::Swizzle { .. } => return None,
        })
    }
}

/// The functions of the language: the op and its number of arguments.
fn function(name: &str) -> Option<(Op, usize)> {
    Some(match name {
        "dot3" => (Op::Dot3, 2),
        "dot4" => (Op::Dot4, 2),
        "lerp" => (Op::Lerp, 3),
        "min" => (Op::Min, 2),
        "max" => (Op::Max, 2),
        "abs" => (Op::Abs, 1),
        "select" => (Op::Select, 3),
        _ => return None,
    })
}

fn parameters(op: Op) -> &'static str {
    match op {
        Op::Lerp => "(a, b, t)",
        Op::Select => "(a, b, m)",
        Op::Abs => "(a)",
        _ => "(a, b)",
    }
}

// ---------------------------------------------------------------------------------------
// Parser

struct Parser<'s> {
    src: &'s str,
    tokens: Vec<Token>,
    pos: usize,
    depth: usize,
    nodes: Vec<Node<'s>>,
    sink: Sink,
}

impl<'s> Parser<'s> {
    fn peek(&self) -> Option<Token> {
        self.tokens.get(self.pos).copied()
    }

    fn peek_tok(&self) -> Option<Tok> {
        self.peek().map(|t| t.tok)
    }

    fn next(&mut self) -> Option<Token> {
        let t = self.peek();
        if t.is_some() {
            self.pos += 1;
        }
        t
    }

    fn text(&self, t: Token) -> &'s str {
        &self.src[t.start..t.end]
    }

    /// Where the input ends: just after the last token.
    fn end_of_input(&self) -> usize {
        self.tokens.last().map_or(self.src.len(), |t| t.end)
    }

    fn abort<T>(&mut self, start: usize, end: usize, message: String, label: &str) -> Parsed<T> {
        self.sink.error(start, end, message, label);
        Err(Abort)
    }

    fn unexpected_end<T>(&mut self, expected: &str) -> Parsed<T> {
        let end = self.end_of_input();
        self.abort(
            end,
            end,
            format!("unexpected end of expression: expected {expected}"),
            "the expression ends here",
        )
    }

    fn unexpected<T>(&mut self, t: Token, expected: &str) -> Parsed<T> {
        let message = format!("unexpected `{}`: expected {expected}", self.text(t));
        self.abort(t.start, t.end, message, "unexpected here")
    }

    fn push(&mut self, kind: NodeKind<'s>, start: usize, end: usize) -> NodeId {
        self.nodes.push(Node {
            kind,
            start,
            end,
            shift: 0,
        });
        NodeId(self.nodes.len() - 1)
    }

    fn node(&mut self, id: NodeId) -> &mut Node<'s> {
        // Ids are only ever made by `push`, so they are in range.
        &mut self.nodes[id.0]
    }

    /// Run `f` one nesting level deeper, refusing to go past [`MAX_NESTING`].
    fn nested<T>(&mut self, at: Token, f: impl FnOnce(&mut Self) -> Parsed<T>) -> Parsed<T> {
        if self.depth >= MAX_NESTING {
            return self.abort(
                at.start,
                at.end,
                format!("expression nested too deeply (more than {MAX_NESTING} levels)"),
                "too deep here",
            );
        }
        self.depth += 1;
        let r = f(self);
        self.depth -= 1;
        r
    }

    fn parse_all(&mut self) -> Parsed<NodeId> {
        let root = self.expr()?;
        if let Some(t) = self.next() {
            if t.tok == Tok::RParen {
                return self.abort(
                    t.start,
                    t.end,
                    "unbalanced parenthesis: `)` without a matching `(`".into(),
                    "no `(` opens this",
                );
            }
            let message = format!(
                "unexpected `{}` after the end of the expression",
                self.text(t)
            );
            return self.abort(t.start, t.end, message, "expected an operator or the end");
        }
        Ok(root)
    }

    fn expr(&mut self) -> Parsed<NodeId> {
        let root = self.sum()?;
        while let Some(op) = self.peek().filter(|t| matches!(t.tok, Tok::Shl | Tok::Shr)) {
            self.pos += 1;
            let amount = self.shift_amount(op)?;
            let end = self.tokens[self.pos - 1].end;
            let start = self.nodes[root.0].start;
            if let Some(amount) = amount {
                let delta = if op.tok == Tok::Shl { amount } else { -amount };
                self.apply_shift(root, delta, start, end, op);
            }
            let n = self.node(root);
            n.start = start;
            n.end = end;
            if let Some(t) = self
                .peek()
                .filter(|t| matches!(t.tok, Tok::Plus | Tok::Minus | Tok::Star))
            {
                let message = format!(
                    "`{}` after a shift amount: the amount must be a lone integer",
                    self.text(t)
                );
                return self.abort(
                    t.start,
                    t.end,
                    message,
                    "parenthesise the shift, as in `(x << 1) + y`",
                );
            }
        }
        Ok(root)
    }

    /// The integer after `<<`/`>>`: `Ok(None)` when it was recorded as bad but parsing can
    /// go on.
    fn shift_amount(&mut self, op: Token) -> Parsed<Option<i32>> {
        let Some(t) = self.next() else {
            return self.unexpected_end(&format!("a shift amount after `{}`", self.text(op)));
        };
        let text = self.text(t);
        match t.tok {
            Tok::Number { integer: true } => match text.parse::<u32>() {
                Ok(n) if n <= Shift::MAX as u32 => Ok(Some(n as i32)),
                _ => {
                    self.sink.error(
                        t.start,
                        t.end,
                        format!(
                            "shift amount {text} is out of range (at most {})",
                            Shift::MAX
                        ),
                        "out of range",
                    );
                    Ok(None)
                }
            },
            Tok::Number { integer: false } => {
                self.sink.error(
                    t.start,
                    t.end,
                    format!("shift amount `{text}` is not an integer"),
                    "expected an integer",
                );
                Ok(None)
            }
            Tok::Minus => self.abort(
                t.start,
                t.end,
                "shift amount must be a non-negative integer".into(),
                "use `>>` to shift the other way",
            ),
            _ => self.unexpected(t, "an integer shift amount"),
        }
    }

    /// Add `delta` to the shift of the operation `root` ends with.
    fn apply_shift(&mut self, root: NodeId, delta: i32, start: usize, end: usize, op: Token) {
        let mut target = root;
        while let NodeKind::Swizzle { of, .. } = self.nodes[target.0].kind {
            target = of;
        }
        let node = self.nodes[target.0];
        if let Some(what) = node.kind.leaf_description() {
            let leaf = &self.src[node.start..node.end];
            self.sink.error(
                start,
                end,
                format!(
                    "shift of a leaf: `{leaf}` is {what}, not an operation, so `{}` has nothing to scale",
                    self.text(op)
                ),
                "no operation to wrap",
            );
            return;
        }
        let total = node.shift.saturating_add(delta);
        if total.unsigned_abs() > Shift::MAX as u32 {
            self.sink.error(
                start,
                end,
                format!(
                    "total shift {total} of this operation is outside {}..={}",
                    Shift::MIN,
                    Shift::MAX
                ),
                "shift out of range",
            );
            return;
        }
        self.node(target).shift = total;
    }

    fn sum(&mut self) -> Parsed<NodeId> {
        let mut left = self.product()?;
        while let Some(t) = self
            .peek()
            .filter(|t| matches!(t.tok, Tok::Plus | Tok::Minus))
        {
            self.pos += 1;
            let right = self.product()?;
            let op = if t.tok == Tok::Plus { Op::Add } else { Op::Sub };
            left = self.binary(op, left, right);
        }
        Ok(left)
    }

    fn product(&mut self) -> Parsed<NodeId> {
        let mut left = self.unary()?;
        while self.peek_tok() == Some(Tok::Star) {
            self.pos += 1;
            let right = self.unary()?;
            left = self.binary(Op::Modulate, left, right);
        }
        Ok(left)
    }

    fn binary(&mut self, op: Op, left: NodeId, right: NodeId) -> NodeId {
        let start = self.nodes[left.0].start;
        let end = self.nodes[right.0].end;
        self.push(NodeKind::Op(op), start, end)
    }

    fn unary(&mut self) -> Parsed<NodeId> {
        let Some(minus) = self.peek().filter(|t| t.tok == Tok::Minus) else {
            return self.postfix();
        };
        self.pos += 1;
        let operand = self.nested(minus, |p| p.unary())?;
        let end = self.nodes[operand.0].end;
        if let NodeKind::Constant(c) = self.nodes[operand.0].kind {
            // A constant is a leaf, so it is the whole of its subtree: fold in place.
            let n = self.node(operand);
            n.kind = NodeKind::Constant(-c);
            n.start = minus.start;
            return Ok(operand);
        }
        Ok(self.push(NodeKind::Op(Op::Negate), minus.start, end))
    }

    fn postfix(&mut self) -> Parsed<NodeId> {
        let mut root = self.primary()?;
        while let Some(dot) = self.peek().filter(|t| t.tok == Tok::Dot) {
            self.pos += 1;
            let start = self.nodes[root.0].start;
            let Some(t) = self.next() else {
                return self.unexpected_end("a swizzle after `.`");
            };
            if t.tok != Tok::Name {
                return self.unexpected(t, "a swizzle such as `rgba` or `x` after `.`");
            }
            let letters = self.text(t);
            let pattern = if letters.len() == 1 {
                parse_swizzle(&letters.repeat(4))
            } else {
                parse_swizzle(letters)
            };
            let pattern = pattern.unwrap_or_else(|| {
                self.sink.error(
                    dot.start,
                    t.end,
                    format!(
                        "bad swizzle `.{letters}`: expected 4 letters all from `rgba` or all from `xyzw`, or one letter"
                    ),
                    "not a swizzle",
                );
                [0, 1, 2, 3]
            });
            root = self.push(NodeKind::Swizzle { pattern, of: root }, start, t.end);
        }
        Ok(root)
    }

    fn primary(&mut self) -> Parsed<NodeId> {
        let Some(t) = self.next() else {
            return self.unexpected_end("an operand");
        };
        match t.tok {
            Tok::Number { .. } => {
                let text = self.text(t);
                // The lexer only makes literals Rust's float syntax accepts; a huge one
                // reads as infinity, which the constant's clamp turns into 1.
                let c = text.parse::<f32>().unwrap_or(0.0);
                Ok(self.push(NodeKind::Constant(c), t.start, t.end))
            }
            Tok::LParen => {
                let inner = self.nested(t, |p| p.expr())?;
                let close = self.close_paren(t, "`)`")?;
                let n = self.node(inner);
                n.start = t.start;
                n.end = close.end;
                Ok(inner)
            }
            Tok::Name if self.peek_tok() == Some(Tok::LParen) => self.call(t),
            Tok::Name => Ok(self.name(t)),
            Tok::RParen => self.abort(
                t.start,
                t.end,
                "unexpected `)`: expected an operand".into(),
                "expected an operand before this",
            ),
            _ => self.unexpected(t, "an operand"),
        }
    }

    /// Expect the `)` closing `open`.
    fn close_paren(&mut self, open: Token, expected: &str) -> Parsed<Token> {
        match self.next() {
            Some(t) if t.tok == Tok::RParen => Ok(t),
            Some(t) => self.unexpected(t, expected),
            None => self.abort(
                open.start,
                open.end,
                "unbalanced parenthesis: this `(` is never closed".into(),
                "unclosed `(`",
            ),
        }
    }

    /// A name on its own: a light, a coordinate set or the vertex colour.
    fn name(&mut self, t: Token) -> NodeId {
        let text = self.text(t);
        let kind = if text == "color" {
            NodeKind::Color
        } else if let Some(light) = self.index(t, 'E', "light") {
            NodeKind::Lighting(light)
        } else if let Some(set) = self.index(t, 't', "coordinate set") {
            NodeKind::TexCoord(set)
        } else {
            let (message, label) = if function(text).is_some() {
                (
                    format!("function `{text}` needs its arguments in parentheses"),
                    "expected `(` after this".to_string(),
                )
            } else {
                (
                    format!("unknown name `{text}`"),
                    format!("a texture lookup needs a coordinate set, as in `{text}(0)`"),
                )
            };
            self.sink.error(t.start, t.end, message, &label);
            NodeKind::Color
        };
        self.push(kind, t.start, t.end)
    }

    /// `E7` / `t7`: the index after `prefix`, if the name has that form. An index too large
    /// is recorded and read as 0.
    fn index(&mut self, t: Token, prefix: char, what: &str) -> Option<u32> {
        let digits = self.text(t).strip_prefix(prefix)?;
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        Some(self.parse_index(digits, t, what))
    }

    fn parse_index(&mut self, digits: &str, t: Token, what: &str) -> u32 {
        digits.parse::<u32>().unwrap_or_else(|_| {
            self.sink.error(
                t.start,
                t.end,
                format!("{what} index {digits} is too large (at most {})", u32::MAX),
                "index too large",
            );
            0
        })
    }

    /// `name(...)`: a function call, or a texture lookup when `name` is not a function.
    fn call(&mut self, name: Token) -> Parsed<NodeId> {
        let text = self.text(name);
        let open = self.next().ok_or(Abort)?;
        if let Some((op, arity)) = function(text) {
            let (count, close) = self.arguments(open)?;
            if count != arity {
                self.sink.error(
                    name.start,
                    close.end,
                    format!(
                        "`{text}` takes {arity} argument{} {}, found {count}",
                        if arity == 1 { "" } else { "s" },
                        parameters(op)
                    ),
                    "wrong number of arguments",
                );
            }
            return Ok(self.push(NodeKind::Op(op), name.start, close.end));
        }
        // A texture lookup is exactly `name ( INT )`.
        let index = self.tokens.get(self.pos).copied();
        let after = self.tokens.get(self.pos + 1).map(|t| t.tok);
        match (index, after) {
            (Some(i), Some(Tok::RParen)) if matches!(i.tok, Tok::Number { .. }) => {
                self.pos += 2;
                let set = if i.tok == (Tok::Number { integer: true }) {
                    self.parse_index(self.text(i), i, "coordinate set")
                } else {
                    self.sink.error(
                        i.start,
                        i.end,
                        format!(
                            "coordinate-set index `{}` of texture `{text}` is not an integer",
                            self.text(i)
                        ),
                        "expected an integer",
                    );
                    0
                };
                let end = self.tokens[self.pos - 1].end;
                Ok(self.push(NodeKind::Texture { name: text, set }, name.start, end))
            }
            _ => {
                // Parse the arguments anyway, to find any further error in them.
                let (_, close) = self.arguments(open)?;
                self.sink.error(
                    name.start,
                    name.end,
                    format!("unknown function `{text}`"),
                    &format!(
                        "not a function; a texture lookup takes one coordinate-set index, as in `{text}(0)`"
                    ),
                );
                Ok(self.push(NodeKind::Color, name.start, close.end))
            }
        }
    }

    /// Comma-separated arguments up to the `)` closing `open`: their count and the `)`.
    fn arguments(&mut self, open: Token) -> Parsed<(usize, Token)> {
        if let Some(close) = self.peek().filter(|t| t.tok == Tok::RParen) {
            self.pos += 1;
            return Ok((0, close));
        }
        let mut count = 0;
        loop {
            self.nested(open, |p| p.expr())?;
            count += 1;
            if self.peek_tok() == Some(Tok::Comma) {
                self.pos += 1;
                continue;
            }
            let close = self.close_paren(open, "`,` or `)`")?;
            return Ok((count, close));
        }
    }
}

// ---------------------------------------------------------------------------------------
// Code generation

/// Walk the post-order arena, emitting one instruction per node plus the `shift`
/// instructions the state changes need.
fn emit(
    nodes: &[Node<'_>],
    surrounding: Shift,
    offset: usize,
    program: &mut Program,
    out: &mut Vec<Instr>,
    spans: &mut Vec<Span>,
) {
    let span =
        |n: &Node<'_>| Span::new(offset.saturating_add(n.start), offset.saturating_add(n.end));
    let mut state = surrounding;
    for node in nodes {
        let instr = match node.kind {
            NodeKind::Texture { name, set } => Instr::Texture {
                tex: program.texture_id(name),
                set,
            },
            NodeKind::TexCoord(set) => Instr::TexCoord(set),
            NodeKind::Lighting(light) => Instr::Lighting(light),
            NodeKind::Color => Instr::Color,
            NodeKind::Constant(c) => Instr::constant1(c),
            NodeKind::Swizzle { pattern, .. } => Instr::Swizzle(pattern),
            NodeKind::Op(op) => {
                // The parser keeps every total within range.
                let wanted = Shift::new(node.shift).unwrap_or(Shift::ZERO);
                if wanted != state {
                    out.push(Instr::Shift(wanted));
                    spans.push(span(node));
                    state = wanted;
                }
                Instr::Op(op)
            }
        };
        out.push(instr);
        spans.push(span(node));
    }
    if state != surrounding {
        // The root comes last and spans the whole expression.
        let whole = nodes.last().map_or(Span::new(offset, offset), span);
        out.push(Instr::Shift(surrounding));
        spans.push(whole);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens(src: &str) -> Vec<(Tok, &str)> {
        let mut sink = Sink {
            offset: 0,
            errors: Vec::new(),
        };
        let toks = lex(src, &mut sink);
        assert!(sink.errors.is_empty(), "{:?}", sink.errors);
        toks.iter().map(|t| (t.tok, &src[t.start..t.end])).collect()
    }

    fn parse(src: &str) -> Vec<Node<'_>> {
        let mut sink = Sink {
            offset: 0,
            errors: Vec::new(),
        };
        let tokens = lex(src, &mut sink);
        let mut p = Parser {
            src,
            tokens,
            pos: 0,
            depth: 0,
            nodes: Vec::new(),
            sink,
        };
        assert!(p.parse_all().is_ok() && p.sink.errors.is_empty());
        p.nodes
    }

    const INT: Tok = Tok::Number { integer: true };
    const REAL: Tok = Tok::Number { integer: false };

    #[test]
    fn number_forms() {
        assert_eq!(tokens("12"), vec![(INT, "12")]);
        assert_eq!(tokens("0.5 .25 2e-1 3E+2"), {
            vec![(REAL, "0.5"), (REAL, ".25"), (REAL, "2e-1"), (REAL, "3E+2")]
        });
        // A dot not followed by a digit is a swizzle, not a fraction.
        assert_eq!(
            tokens("1.a"),
            vec![(INT, "1"), (Tok::Dot, "."), (Tok::Name, "a")]
        );
        assert_eq!(
            tokens("0.5.rgba"),
            vec![(REAL, "0.5"), (Tok::Dot, "."), (Tok::Name, "rgba")]
        );
    }

    #[test]
    fn operators_and_names() {
        assert_eq!(
            tokens("E0<<1>>2,t_1(x)-*+"),
            vec![
                (Tok::Name, "E0"),
                (Tok::Shl, "<<"),
                (INT, "1"),
                (Tok::Shr, ">>"),
                (INT, "2"),
                (Tok::Comma, ","),
                (Tok::Name, "t_1"),
                (Tok::LParen, "("),
                (Tok::Name, "x"),
                (Tok::RParen, ")"),
                (Tok::Minus, "-"),
                (Tok::Star, "*"),
                (Tok::Plus, "+"),
            ]
        );
    }

    #[test]
    fn non_ascii_is_one_error_per_character() {
        let mut sink = Sink {
            offset: 5,
            errors: Vec::new(),
        };
        lex("t0 é t1 ∑", &mut sink);
        let spans: Vec<Span> = sink.errors.iter().map(|e| e.span).collect();
        assert_eq!(spans, vec![Span::new(8, 10), Span::new(14, 17)]);
    }

    #[test]
    fn the_arena_is_in_stack_order() {
        let kinds: Vec<NodeKind<'_>> = parse("a(0) * (t1 - E2)").iter().map(|n| n.kind).collect();
        assert_eq!(
            kinds,
            vec![
                NodeKind::Texture { name: "a", set: 0 },
                NodeKind::TexCoord(1),
                NodeKind::Lighting(2),
                NodeKind::Op(Op::Sub),
                NodeKind::Op(Op::Modulate),
            ]
        );
    }

    #[test]
    fn a_shift_through_a_swizzle_lands_on_the_operation() {
        let nodes = parse("((t0 + t1).a << 2) >> 1");
        assert_eq!(nodes[2].kind, NodeKind::Op(Op::Add));
        assert_eq!(nodes[2].shift, 1);
        assert_eq!(nodes[3].shift, 0);
        // The swizzle now spans the whole shifted expression.
        assert_eq!((nodes[3].start, nodes[3].end), (0, 23));
    }
}
