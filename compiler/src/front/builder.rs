//! A Rust API mirroring the paper's calls (section 4.5).
//!
//! The paper's point about postfix notation is that it needs no names, so the host
//! language's functions are the module system: a "subroutine" is an ordinary Rust function
//! that emits instructions into an open shader. Figure 2, with the [0, 1] -> [-1, 1]
//! conversion written once as a subroutine:
//!
//! ```
//! use texshade_compiler::front::builder::{ProgramBuilder, ShaderBuilder};
//! use texshade_vm::{run, ConstantInputs};
//!
//! /// `x -> 2x - 1`: an unsigned texture read as a signed one.
//! fn signed(s: &mut ShaderBuilder<'_>) {
//!     s.constant1(-0.5).shift(1).add().shift(0);
//! }
//!
//! let mut b = ProgramBuilder::new();
//! {
//!     let mut s = b.shader("fig2");
//!     s.base_light(0).base_param(0);
//!     s.texture("a", 0).texture("b", 1).modulate();
//!     s.texture("c", 0);
//!     signed(&mut s);
//!     s.texture("d", 1);
//!     signed(&mut s);
//!     s.modulate().add();
//!     s.lighting(0).shift(3).modulate();
//! } // the shader ends when its builder goes out of scope (or on `end()`)
//! let program = b.finish().expect("figure 2 is valid");
//!
//! let inputs = ConstantInputs {
//!     textures: vec![[0.5; 4], [0.5; 4], [0.75; 4], [0.25; 4]],
//!     lights: vec![[0.5; 4]],
//!     ..Default::default()
//! };
//! let rgba = run(&program, &inputs).unwrap();
//! // a*b = 0.25, C*D = 0.5 * -0.5 = -0.25, sum 0, times E0 and 8: 0.
//! assert_eq!(rgba.0, [0.0; 4]);
//! ```

use texshade_vm::{
    check, Cmp, Instr, Item, Limits, Op, Program, ProgramInfo, Shift, Span, Stage, TexGen,
};

use super::diag::Diagnostic;
use super::expr;

/// Builds a whole program: stages, `texgen` links, depth texture declarations.
#[derive(Debug, Default)]
pub struct ProgramBuilder {
    program: Program,
    errors: Vec<Diagnostic>,
}

impl ProgramBuilder {
    pub fn new() -> ProgramBuilder {
        ProgramBuilder::default()
    }

    /// `BeginShader`: open a stage named `name`. It closes when the returned builder is
    /// dropped or [`ShaderBuilder::end`] is called.
    pub fn shader(&mut self, name: &str) -> ShaderBuilder<'_> {
        if self.program.find_stage(name).is_some() {
            self.error(format!("stage `{name}` is defined twice"));
        }
        ShaderBuilder {
            stage: Stage {
                name: name.to_string(),
                span: Span::default(),
                instrs: Vec::new(),
                spans: Vec::new(),
            },
            shift: Shift::ZERO,
            builder: self,
        }
    }

    /// `ShaderTexGen(s, k, n)`: the top `count` entries of `stage`'s final stack become
    /// coordinate sets `set..set+count` of the stages that follow.
    pub fn texgen(&mut self, stage: &str, set: u32, count: u32) -> &mut Self {
        match self.program.find_stage(stage) {
            Some(id) => self.program.items.push(Item::TexGen(TexGen {
                stage: id,
                set,
                count,
                span: Span::default(),
            })),
            None => self.error(format!("texgen of a missing stage `{stage}`")),
        }
        self
    }

    /// Declare `name` as a depth texture: `texture name K` then pushes a depth value.
    pub fn depth_texture(&mut self, name: &str) -> &mut Self {
        self.program.declare_depth_texture(name);
        self
    }

    /// Make `stage` (already defined) the one whose result is the fragment colour.
    pub fn output(&mut self, stage: &str) -> &mut Self {
        match self.program.find_stage(stage) {
            Some(id) => self.program.output = Some(id),
            None => self.error(format!("output names a missing stage `{stage}`")),
        }
        self
    }

    fn error(&mut self, message: String) {
        self.errors
            .push(Diagnostic::new(Span::default(), message, "in the builder"));
    }

    /// Finish and check the program with the default machine's limits.
    pub fn finish(self) -> Result<Program, Vec<Diagnostic>> {
        self.finish_with(&Limits::default()).map(|(p, _)| p)
    }

    /// Finish and check the program under `limits`.
    pub fn finish_with(self, limits: &Limits) -> Result<(Program, ProgramInfo), Vec<Diagnostic>> {
        if !self.errors.is_empty() {
            return Err(self.errors);
        }
        match check(&self.program, limits) {
            Ok(info) => Ok((self.program, info)),
            Err(e) => Err(e.iter().map(Diagnostic::from).collect()),
        }
    }
}

/// An open stage. Every method appends one instruction and returns `self` for chaining.
#[derive(Debug)]
pub struct ShaderBuilder<'b> {
    builder: &'b mut ProgramBuilder,
    stage: Stage,
    shift: Shift,
}

impl Drop for ShaderBuilder<'_> {
    fn drop(&mut self) {
        let stage = std::mem::replace(
            &mut self.stage,
            Stage {
                name: String::new(),
                span: Span::default(),
                instrs: Vec::new(),
                spans: Vec::new(),
            },
        );
        self.builder.program.push_stage(stage);
    }
}

macro_rules! op_methods {
    ($($(#[$doc:meta])* $name:ident => $op:expr;)*) => {
        $(
            $(#[$doc])*
            pub fn $name(&mut self) -> &mut Self {
                self.push(Instr::Op($op))
            }
        )*
    };
}

impl ShaderBuilder<'_> {
    /// `EndShader`.
    pub fn end(self) {}

    /// Append any instruction.
    pub fn push(&mut self, instr: Instr) -> &mut Self {
        if let Instr::Shift(s) = instr {
            self.shift = s;
        }
        self.stage.instrs.push(instr);
        self.stage.spans.push(Span::default());
        self
    }

    fn error(&mut self, message: String) -> &mut Self {
        self.builder
            .error(format!("in stage `{}`: {message}", self.stage.name));
        self
    }

    pub fn base_light(&mut self, light: u32) -> &mut Self {
        self.push(Instr::BaseLight(light))
    }
    pub fn base_param(&mut self, set: u32) -> &mut Self {
        self.push(Instr::BaseParam(set))
    }
    /// `ShaderTexture(t, k)`: sample texture object `name` at coordinate set `set`.
    pub fn texture(&mut self, name: &str, set: u32) -> &mut Self {
        let tex = self.builder.program.texture_id(name);
        self.push(Instr::Texture { tex, set })
    }
    pub fn texcoord(&mut self, set: u32) -> &mut Self {
        self.push(Instr::TexCoord(set))
    }
    pub fn depth(&mut self, set: u32) -> &mut Self {
        self.push(Instr::Depth(set))
    }
    pub fn lighting(&mut self, light: u32) -> &mut Self {
        self.push(Instr::Lighting(light))
    }
    pub fn color(&mut self) -> &mut Self {
        self.push(Instr::Color)
    }
    pub fn param(&mut self, name: &str) -> &mut Self {
        let p = self.builder.program.param_id(name);
        self.push(Instr::Param(p))
    }
    pub fn constant1(&mut self, c: f32) -> &mut Self {
        self.push(Instr::constant1(c))
    }
    pub fn constant3(&mut self, r: f32, g: f32, b: f32) -> &mut Self {
        self.push(Instr::constant3(r, g, b))
    }
    pub fn constant4(&mut self, r: f32, g: f32, b: f32, a: f32) -> &mut Self {
        self.push(Instr::constant4(r, g, b, a))
    }
    pub fn dup(&mut self) -> &mut Self {
        self.push(Instr::Dup)
    }
    pub fn pop(&mut self) -> &mut Self {
        self.push(Instr::Pop)
    }
    pub fn swap(&mut self) -> &mut Self {
        self.push(Instr::Swap)
    }
    pub fn pick(&mut self, n: u8) -> &mut Self {
        self.push(Instr::Pick(n))
    }
    pub fn roll(&mut self, n: u8) -> &mut Self {
        self.push(Instr::Roll(n))
    }
    /// `ShaderShift(n)`, n in -8..=8.
    pub fn shift(&mut self, n: i32) -> &mut Self {
        match Shift::new(n) {
            Some(s) => self.push(Instr::Shift(s)),
            None => self.error(format!("shift {n} is outside -8..=8")),
        }
    }
    /// `swizzle P` with P four letters of `rgba` or of `xyzw`.
    pub fn swizzle(&mut self, pattern: &str) -> &mut Self {
        match parse_swizzle(pattern) {
            Some(p) => self.push(Instr::Swizzle(p)),
            None => self.error(format!("bad swizzle `{pattern}`")),
        }
    }
    /// `mask P` with P one to four distinct letters of `rgba` or of `xyzw`.
    pub fn mask(&mut self, pattern: &str) -> &mut Self {
        match parse_mask(pattern) {
            Some(m) => self.push(Instr::Mask(m)),
            None => self.error(format!("bad mask `{pattern}`")),
        }
    }
    /// `ShaderExpr("...")`: the infix expression's instructions, inline. Operations not
    /// wrapped by `<<`/`>>` run at shift 0; the shift state is unchanged afterwards.
    pub fn expr(&mut self, src: &str) -> &mut Self {
        let mut instrs = Vec::new();
        let mut spans = Vec::new();
        match expr::compile(
            src,
            0,
            self.shift,
            &mut self.builder.program,
            &mut instrs,
            &mut spans,
        ) {
            Ok(()) => {
                self.stage.instrs.extend(instrs);
                self.stage
                    .spans
                    .extend(spans.iter().map(|_| Span::default()));
                self
            }
            Err(diags) => {
                for d in diags {
                    self.error(format!("in expr \"{src}\": {}", d.message));
                }
                self
            }
        }
    }

    op_methods! {
        add => Op::Add;
        sub => Op::Sub;
        modulate => Op::Modulate;
        mad => Op::Mad;
        lerp => Op::Lerp;
        negate => Op::Negate;
        complement => Op::Complement;
        min => Op::Min;
        max => Op::Max;
        abs => Op::Abs;
        dot3 => Op::Dot3;
        dot4 => Op::Dot4;
        lt => Op::Cmp(Cmp::Lt);
        le => Op::Cmp(Cmp::Le);
        gt => Op::Cmp(Cmp::Gt);
        ge => Op::Cmp(Cmp::Ge);
        eq => Op::Cmp(Cmp::Eq);
        ne => Op::Cmp(Cmp::Ne);
        and => Op::And;
        or => Op::Or;
        not => Op::Not;
        select => Op::Select;
    }
}

fn component(c: char) -> Option<(u8, bool)> {
    Some(match c {
        'r' => (0, false),
        'g' => (1, false),
        'b' => (2, false),
        'a' => (3, false),
        'x' => (0, true),
        'y' => (1, true),
        'z' => (2, true),
        'w' => (3, true),
        _ => return None,
    })
}

/// Four letters, all from `rgba` or all from `xyzw`.
pub fn parse_swizzle(p: &str) -> Option<[u8; 4]> {
    let comps: Option<Vec<(u8, bool)>> = p.chars().map(component).collect();
    let comps = comps?;
    if comps.len() != 4 || comps.iter().any(|c| c.1 != comps[0].1) {
        return None;
    }
    Some([comps[0].0, comps[1].0, comps[2].0, comps[3].0])
}

/// One to four distinct letters, all from `rgba` or all from `xyzw`; a bit mask.
pub fn parse_mask(p: &str) -> Option<u8> {
    let comps: Option<Vec<(u8, bool)>> = p.chars().map(component).collect();
    let comps = comps?;
    if comps.is_empty() || comps.len() > 4 || comps.iter().any(|c| c.1 != comps[0].1) {
        return None;
    }
    let mut m = 0u8;
    for (i, _) in comps {
        if m & (1 << i) != 0 {
            return None;
        }
        m |= 1 << i;
    }
    Some(m)
}
