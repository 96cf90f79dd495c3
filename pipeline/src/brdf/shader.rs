//! Shaders that reconstruct a factored BRDF (equations 6, 7 and 8), built with the
//! compiler's [`ProgramBuilder`].
//!
//! Coordinate sets: `(s, t)` is set [`G_SET`], `(u, v)` is set [`H_SET`], and the surface's
//! own texture coordinates (diffuse texture, board) are set [`SURFACE_SET`]. Term `i` of a
//! BRDF with texture prefix `p` samples `p_g{i}` at set 0 and `p_h{i}` at set 1.
//!
//! With `s_i = e_i - K` (see [`super::encode`] for `e_i` and `K`), equation 6 is
//!
//! ```text
//! texture p_g0 0   texture p_h0 1   shift s_0   modulate
//! texture p_g1 0   texture p_h1 1   shift s_1   modulate   shift 0   add
//! ...
//! lighting 0   shift K   modulate
//! ```
//!
//! A term whose `s_i < -8` (negligible, below `2^-8` of the bound) is multiplied at shift
//! -8 and then by the exact power of two `constant1 2^(s_i + 8)`. Equation 7 adds
//! `texture diffuse 2` times `constant1 2^(D - K)`, where the diffuse texture stores
//! `d(x) / 2^D`. Equation 8 forms both sums with a common `K` and blends them with
//! `texture board 2; swizzle aaaa; lerp` (`(1 - alpha) A + alpha B`; an unsigned board
//! keeps the lerp a convex combination, so it cannot saturate either).

use std::fmt;

use texshade_compiler::front::builder::{ProgramBuilder, ShaderBuilder};
use texshade_vm::Program;

use super::encode::Encoded;

pub const G_SET: u32 = 0;
pub const H_SET: u32 = 1;
pub const SURFACE_SET: u32 = 2;

/// The factor textures of one BRDF, as the shader names them.
#[derive(Clone, Copy, Debug)]
pub struct Factored<'a> {
    /// Texture name prefix (an identifier).
    pub prefix: &'a str,
    pub encoded: &'a Encoded,
    /// How many terms to use (at most `encoded.terms.len()`).
    pub terms: usize,
}

/// Which reconstruction to build.
#[derive(Clone, Copy, Debug)]
pub enum Form<'a> {
    /// Equation 6: `E_0 sum_i g_i h_i`.
    Separable(Factored<'a>),
    /// Equation 7: `E_0 (d(x) + sum_i g_i h_i)`; texture `texture` holds `d / 2^exponent`.
    Diffuse {
        brdf: Factored<'a>,
        texture: &'a str,
        exponent: i32,
    },
    /// Equation 8: `E_0 ((1 - alpha) A + alpha B)`, alpha from `board`'s alpha channel.
    Blend {
        a: Factored<'a>,
        b: Factored<'a>,
        board: &'a str,
    },
}

/// A generated shader: the program, its concise text and the final shift `K`.
#[derive(Clone, Debug)]
pub struct Generated {
    pub program: Program,
    pub text: String,
    pub scale_exponent: i32,
}

/// The name of term `i`'s texture on the `(s, t)` (`'g'`) or `(u, v)` (`'h'`) side.
pub fn texture_name(prefix: &str, side: char, i: usize) -> String {
    format!("{prefix}_{side}{i}")
}

fn ident_ok(name: &str) -> bool {
    let mut chars = name.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Why a BRDF shader cannot be generated.
#[derive(Clone, Debug, PartialEq)]
pub enum GenerateError {
    /// A shader, texture or board name (or a texture prefix) that is not an identifier.
    NotIdentifier(String),
    /// More terms asked of a factorisation than it has (or none).
    Terms {
        asked: usize,
        fitted: usize,
    },
    /// The sum of the terms' bounds needs a shift beyond the shift state's `2^8`.
    Bound(f64),
    /// Not 1 to [`MAX_LIGHTS`] lights.
    Lights(usize),
    DiffuseExponent(i32),
    /// A blend needs an identifier board and two different prefixes.
    Blend {
        board: String,
        a: String,
        b: String,
    },
    /// The builder refused the program (a bug of the generator): the diagnostics' messages.
    Build(Vec<String>),
}

impl fmt::Display for GenerateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GenerateError::NotIdentifier(name) => write!(f, "`{name}` is not an identifier"),
            GenerateError::Terms { asked, fitted } => {
                write!(f, "{asked} terms asked of a factorisation with {fitted}")
            }
            GenerateError::Bound(bound) => write!(
                f,
                "the reconstruction reaches {bound}, beyond the shift state's 2^8: lower the cap"
            ),
            GenerateError::Lights(n) => {
                write!(f, "a BRDF shader sums 1 to {MAX_LIGHTS} lights, not {n}")
            }
            GenerateError::DiffuseExponent(e) => {
                write!(f, "diffuse exponent {e} is outside -16..=8")
            }
            GenerateError::Blend { board, a, b } => write!(
                f,
                "blend needs an identifier board and two prefixes (`{board}`, `{a}`, `{b}`)"
            ),
            GenerateError::Build(messages) => f.write_str(&messages.join("; ")),
        }
    }
}

impl std::error::Error for GenerateError {}

fn identifier(name: &str) -> Result<(), GenerateError> {
    if ident_ok(name) {
        Ok(())
    } else {
        Err(GenerateError::NotIdentifier(name.to_string()))
    }
}

fn check(f: &Factored<'_>) -> Result<(), GenerateError> {
    identifier(f.prefix)?;
    if f.terms == 0 || f.terms > f.encoded.terms.len() {
        return Err(GenerateError::Terms {
            asked: f.terms,
            fitted: f.encoded.terms.len(),
        });
    }
    Ok(())
}

fn bound(f: &Factored<'_>) -> f64 {
    f.encoded
        .terms
        .iter()
        .take(f.terms)
        .map(|t| 2f64.powi(t.exponent))
        .sum()
}

/// The smallest `K` in `-8..=8` with `2^K >= bound`.
fn scale_exponent(bound: f64) -> Result<i32, GenerateError> {
    let k = if bound > 0.0 {
        bound.log2().ceil() as i32
    } else {
        -8
    };
    if k > 8 {
        return Err(GenerateError::Bound(bound));
    }
    Ok(k.max(-8))
}

/// Emits `shift n` unless the state already is `n`.
struct Shifter {
    state: i32,
}

impl Shifter {
    fn set(&mut self, s: &mut ShaderBuilder<'_>, n: i32) {
        if self.state != n {
            s.shift(n);
            self.state = n;
        }
    }
}

fn emit_sum(
    s: &mut ShaderBuilder<'_>,
    sh: &mut Shifter,
    f: &Factored<'_>,
    k: i32,
    sets: (u32, u32),
) {
    for (i, term) in f.encoded.terms.iter().take(f.terms).enumerate() {
        s.texture(&texture_name(f.prefix, 'g', i), sets.0);
        s.texture(&texture_name(f.prefix, 'h', i), sets.1);
        let shift = term.exponent - k;
        if shift >= -8 {
            sh.set(s, shift);
            s.modulate();
        } else {
            sh.set(s, -8);
            s.modulate();
            sh.set(s, 0);
            s.constant1(2f32.powi(shift + 8)).modulate();
        }
        if i > 0 {
            sh.set(s, 0);
            s.add();
        }
    }
}

/// Largest number of lights [`generate_lit`] sums (two coordinate sets each, plus the
/// surface set, within the VM's coordinate sets).
pub const MAX_LIGHTS: usize = 4;

/// The `(s, t)` and `(u, v)` coordinate sets of the `k`-th summed light, and the surface
/// set, in a shader summing `lights` lights: `(2k, 2k + 1)` and `2 lights`.
pub fn light_sets(k: usize) -> (u32, u32) {
    (2 * k as u32, 2 * k as u32 + 1)
}

pub fn surface_set(lights: usize) -> u32 {
    2 * lights as u32
}

/// Build the shader `name` for `form` under light 0 (sets [`G_SET`], [`H_SET`],
/// [`SURFACE_SET`]).
pub fn generate(name: &str, form: &Form<'_>) -> Result<Generated, GenerateError> {
    generate_lit(name, form, &[0])
}

/// Build the shader `name` for `form` summed over `lights`: for the `k`-th light
/// `l = lights[k]`, the form at sets [`light_sets`]`(k)` times `lighting l; shift K;
/// modulate`, then `shift 0; add` to the lights before it. Each light's product is clamped
/// to `[-1, 1]` before the sum (only saturated values, which the fragment clamp cuts
/// anyway, change). The diffuse texture and the board are read at [`surface_set`].
pub fn generate_lit(
    name: &str,
    form: &Form<'_>,
    lights: &[u32],
) -> Result<Generated, GenerateError> {
    generate_shadowed(name, form, lights, &[])
}

/// [`generate_lit`] with shadows (equation 9): where `shadow_sets[k]` is `Some(set)`, the
/// `k`-th light's term is multiplied by the shadow test `depth set; texture shadowL set;
/// le` (L the light's index; `shadowL` a depth texture: [`crate::shadow`]) before
/// `lighting L`. The test is 0 or 1, so the product at shift 0 is exact and the bound `K`
/// is unchanged. The result's alpha is set to 1 at the end, shadowed or not (`shift 0;
/// constant1 1; constant4 0 0 0 1; lerp`, exact: `a (1 - 0) + 1 x 0 = a` in colour and
/// `a x 0 + 1 x 1 = 1` in alpha; a lerp rather than `mask a` because the multitexture
/// combiners have an interpolate but no mask): the sum's alpha is the lights' (`E_l` carries
/// `[n . w_I]+` in every channel, so it is 0 where every light is shadowed or faces
/// away), which would make such pixels transparent in a PNG.
pub fn generate_shadowed(
    name: &str,
    form: &Form<'_>,
    lights: &[u32],
    shadow_sets: &[Option<u32>],
) -> Result<Generated, GenerateError> {
    if lights.is_empty() || lights.len() > MAX_LIGHTS {
        return Err(GenerateError::Lights(lights.len()));
    }
    identifier(name)?;
    let total = match form {
        Form::Separable(f) => {
            check(f)?;
            bound(f)
        }
        Form::Diffuse {
            brdf,
            texture,
            exponent,
        } => {
            check(brdf)?;
            identifier(texture)?;
            if !(-16..=8).contains(exponent) {
                return Err(GenerateError::DiffuseExponent(*exponent));
            }
            bound(brdf) + 2f64.powi(*exponent)
        }
        Form::Blend { a, b, board } => {
            check(a)?;
            check(b)?;
            if !ident_ok(board) || a.prefix == b.prefix {
                return Err(GenerateError::Blend {
                    board: board.to_string(),
                    a: a.prefix.to_string(),
                    b: b.prefix.to_string(),
                });
            }
            bound(a).max(bound(b))
        }
    };
    let k = scale_exponent(total)?;
    let surface = surface_set(lights.len());
    let mut builder = ProgramBuilder::new();
    for (li, &light) in lights.iter().enumerate() {
        if let Some(Some(_)) = shadow_sets.get(li) {
            builder.depth_texture(&format!("shadow{light}"));
        }
    }
    {
        let mut s = builder.shader(name);
        let mut sh = Shifter { state: 0 };
        for (li, &light) in lights.iter().enumerate() {
            let sets = light_sets(li);
            match form {
                Form::Separable(f) => emit_sum(&mut s, &mut sh, f, k, sets),
                Form::Diffuse {
                    brdf,
                    texture,
                    exponent,
                } => {
                    emit_sum(&mut s, &mut sh, brdf, k, sets);
                    s.texture(texture, surface);
                    sh.set(&mut s, 0);
                    s.constant1(2f32.powi(exponent - k)).modulate().add();
                }
                Form::Blend { a, b, board } => {
                    emit_sum(&mut s, &mut sh, a, k, sets);
                    emit_sum(&mut s, &mut sh, b, k, sets);
                    s.texture(board, surface).swizzle("aaaa");
                    sh.set(&mut s, 0);
                    s.lerp();
                }
            }
            if let Some(&Some(set)) = shadow_sets.get(li) {
                sh.set(&mut s, 0);
                s.depth(set)
                    .texture(&format!("shadow{light}"), set)
                    .le()
                    .modulate();
            }
            s.lighting(light);
            sh.set(&mut s, k);
            s.modulate();
            if li > 0 {
                sh.set(&mut s, 0);
                s.add();
            }
        }
        sh.set(&mut s, 0);
        s.constant1(1.0).constant4(0.0, 0.0, 0.0, 1.0).lerp();
    }
    let program = builder
        .finish()
        .map_err(|diags| GenerateError::Build(diags.into_iter().map(|d| d.message).collect()))?;
    let text = program.to_string();
    Ok(Generated {
        program,
        text,
        scale_exponent: k,
    })
}
