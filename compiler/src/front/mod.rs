//! Front ends: every way of writing a shader, all producing the same [`Program`].
//!
//! * [`concise`]: the concise text form of SPEC section 2 (`shader fig2` ... `end`).
//! * [`paper`]: the paper's own listing, verbatim (`BeginShader(1);` ... `EndShader();`).
//! * [`expr`]: the infix language of `expr "..."`, compiled to stack instructions.
//! * [`builder`]: a Rust API mirroring the paper's calls; subroutines are Rust functions.
//!
//! [`parse`] picks the form by the text's first word and runs the static checks of
//! [`texshade_vm::check()`], so a program it returns may be run by any engine; the
//! program's warnings (valid, probably unintended: a constant outside [-1, 1]) come in
//! its [`ProgramInfo::warnings`], for [`render_warnings`] or [`warnings`].

pub mod builder;
pub mod concise;
pub mod diag;
pub mod expr;
pub mod paper;
pub mod text;

pub use diag::{line_col, render, render_warnings, Diagnostic};

use texshade_vm::{check, Limits, Program, ProgramInfo};

/// The text forms a shader file may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    Concise,
    Paper,
}

/// The paper's listing form is recognised by its first word (after white space and
/// comments) being one of its calls, `BeginShader`, `EndShader` or `ShaderXxx`; everything
/// else is read as the concise form, whatever its comments mention.
pub fn detect_form(src: &str) -> Form {
    let word = text::first_word(src);
    let call = word
        .strip_prefix("Shader")
        .is_some_and(|rest| rest.starts_with(|c: char| c.is_ascii_uppercase()));
    if call || word == "BeginShader" || word == "EndShader" {
        Form::Paper
    } else {
        Form::Concise
    }
}

/// Parse `src` in whichever form it is written, without the static checks.
pub fn parse_unchecked(src: &str) -> Result<Program, Vec<Diagnostic>> {
    match detect_form(src) {
        Form::Concise => concise::parse(src),
        Form::Paper => paper::parse(src),
    }
}

/// The warnings of a checked program as diagnostics, in source order.
pub fn warnings(info: &ProgramInfo) -> Vec<Diagnostic> {
    info.warnings.iter().map(Diagnostic::from).collect()
}

/// Parse `src` and run the static checks under `limits`.
pub fn parse(src: &str, limits: &Limits) -> Result<(Program, ProgramInfo), Vec<Diagnostic>> {
    let program = parse_unchecked(src)?;
    match check(&program, limits) {
        Ok(info) => Ok((program, info)),
        Err(errors) => Err(errors.iter().map(Diagnostic::from).collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn errors(src: &str) -> Vec<Diagnostic> {
        parse(src, &Limits::default()).expect_err("the source has an error")
    }

    /// The program of `src`, which must be valid and written in `form`.
    fn valid(src: &str, form: Form) -> Program {
        assert_eq!(detect_form(src), form, "{src:?}");
        match parse(src, &Limits::default()) {
            Ok((p, _)) => p,
            Err(d) => panic!("{src:?}: {}", render(&d, "src", src)),
        }
    }

    #[test]
    fn a_comment_mentioning_the_paper_does_not_switch_the_parser() {
        valid(
            "# after the paper's BeginShader(1) listing\nshader s\n  texture a 0\nend\n",
            Form::Concise,
        );
        valid(
            "// Figure 2\n/* shader s */\nBeginShader(1);\nShaderTexture(a,0);\nEndShader();\n",
            Form::Paper,
        );
    }

    #[test]
    fn a_byte_order_mark_is_skipped_in_both_forms() {
        let p = valid("\u{feff}shader s\n  texture a 0\nend\n", Form::Concise);
        assert_eq!(p.stages[0].name, "s");
        valid(
            "\u{feff}BeginShader(1);\nShaderTexture(a,0);\nEndShader();\n",
            Form::Paper,
        );
    }

    #[test]
    fn carriage_returns_alone_end_lines() {
        let p = valid(
            "shader s # c\r  texture a 0\r  texture b 1\r  add\rend\r",
            Form::Concise,
        );
        assert_eq!(p.stages[0].instrs.len(), 3);
        valid(
            "BeginShader(1); // c\rShaderTexture(a,0);\rEndShader();\r",
            Form::Paper,
        );
        let src = "shader s\r  texture a 0\r  modulat\rend\r";
        assert_eq!(line_col(src, errors(src)[0].span.start as usize), (3, 3));
    }

    #[test]
    fn an_infinite_constant_in_an_expression_is_refused_as_constant1_is() {
        let d = errors("shader s\n  expr \"a(0) * 1e39\"\nend\n");
        assert_eq!(d.len(), 1, "{d:?}");
        assert!(
            d[0].message.contains("`1e39`") && d[0].message.contains("finite"),
            "{d:?}"
        );
        let d = errors("shader s\n  constant1 1e39\nend\n");
        assert!(d[0].message.contains("finite"), "{d:?}");
    }

    #[test]
    fn roll_on_a_short_stack_is_one_underflow() {
        let d = errors("shader s\n  texture a 0\n  roll 20\nend\n");
        assert_eq!(d.len(), 1, "{d:?}");
        assert_eq!(
            d[0].message,
            "stack underflow: `roll` needs 21 entries but the stack holds 1"
        );
    }

    #[test]
    fn too_many_stages_is_one_error() {
        let src: String = (0..70_000)
            .map(|i| format!("shader s{i}\n  texture a 0\nend\n"))
            .collect();
        let d = parse_unchecked(&src).expect_err("over the stage limit");
        assert_eq!(d.len(), 1, "{}", d.len());
        assert!(
            d[0].message.starts_with("too many stages"),
            "{}",
            d[0].message
        );
        assert_eq!(d[0].label, "4464 stages too many, from here on");
    }
}
