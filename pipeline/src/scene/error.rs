//! A scene's errors: the field each is about, where the file writes it, and why.
//!
//! Resolution names a field by its path as messages write it (`materials.gold.brdf.terms`,
//! `objects[0].positions[1]`). When the error leaves [`super::Scene::resolve`] the path is
//! looked up in the scene text's spans (toml's [`DeTable`], every key and value with its
//! byte range) and the error gains a [`Location`]: the field's value, or, for a field the
//! file leaves out (or a table), the key of the nearest enclosing field it writes. A TOML
//! error (syntax, a value of the wrong type, an unknown field) comes with its span from
//! toml, and gains the path of the field the span falls in.
//!
//! [`SceneError::render`] shows an error the way a shader's diagnostics are shown
//! (`error:`, `--> file:line:col`, the source line and a caret), with a material's shader
//! diagnostics, kept structured in [`SceneErrorKind::Shader`], rendered below against the
//! shader's own text.

use std::fmt;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::Arc;

use texshade_compiler::front::{self, Diagnostic};
use texshade_vm::Span;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

use crate::brdf::material::BuildReason;
use crate::file_limit::FileError;
use crate::obj::LoadError;
use crate::texture::TextureError;

/// Why a scene cannot be read or resolved.
#[derive(Clone, Debug)]
pub struct SceneError {
    /// The scene file as messages name it (its path, `<default scene>`); empty when the
    /// error is about reading the file, which names it itself.
    pub file: String,
    /// The field, `materials.gold.brdf.terms`; empty for the file as a whole.
    pub field: String,
    pub kind: SceneErrorKind,
    /// Where the scene text writes the field (absent when the error has no text to point
    /// into, e.g. a size given on the command line). Boxed, as the large kinds are, to
    /// keep the error small on the `Err` path.
    pub location: Option<Box<Location>>,
}

/// What is wrong.
#[derive(Clone, Debug)]
pub enum SceneErrorKind {
    /// A file the scene needs (the scene itself, a shader) cannot be read.
    Read {
        path: PathBuf,
        error: FileError,
    },
    /// The TOML as written: syntax, a value of the wrong type, a missing or unknown field
    /// (toml's message).
    Toml(String),
    /// A value out of its range or a reference to nothing: the reason.
    Invalid(String),
    /// The material's shader does not compile.
    Shader(Box<ShaderErrors>),
    /// An OBJ mesh.
    Obj(Box<LoadError>),
    Texture(TextureError),
    /// A `brdf` material.
    Brdf(Box<BuildReason>),
}

/// A material's shader and the compiler's diagnostics of it.
#[derive(Clone, Debug)]
pub struct ShaderErrors {
    /// The shader's name in diagnostics: its file path, `materials.NAME.source` or
    /// `materials.NAME (generated)`.
    pub name: String,
    pub text: String,
    pub diagnostics: Vec<Diagnostic>,
}

/// A place in the scene text.
#[derive(Clone, Debug)]
pub struct Location {
    /// Byte range of the value (or key) pointed at.
    pub span: Range<usize>,
    /// 1-based line and column (in chars) of the span's start.
    pub line: usize,
    pub column: usize,
    /// The path of what the span covers: the error's field, or its nearest ancestor the
    /// file writes.
    pub found: String,
    text: Arc<str>,
}

impl SceneError {
    pub fn new(field: impl Into<String>, kind: SceneErrorKind) -> SceneError {
        SceneError {
            file: String::new(),
            field: field.into(),
            kind,
            location: None,
        }
    }

    /// `field` has a wrong value: `reason`.
    pub fn invalid(field: impl Into<String>, reason: impl fmt::Display) -> SceneError {
        SceneError::new(field, SceneErrorKind::Invalid(reason.to_string()))
    }

    /// A TOML error of `text` (the scene file `file`), located by toml's span.
    pub(super) fn toml(file: &str, text: &str, e: &toml::de::Error) -> SceneError {
        let text: Arc<str> = Arc::from(text);
        let (message, span) = texshade_vm::toml_error::in_file_order(&text, e);
        let located = span.map(|span| {
            let root = DeTable::parse(&text).ok();
            let found = root
                .map(|r| path_at(r.get_ref(), span.start))
                .unwrap_or_default();
            Box::new(Location::new(&text, span, found))
        });
        SceneError {
            file: file.to_string(),
            field: located
                .as_ref()
                .map(|l| l.found.clone())
                .unwrap_or_default(),
            kind: SceneErrorKind::Toml(message),
            location: located,
        }
    }

    /// The error as it leaves the scene `file` of text `text`: named, and located when
    /// the text writes its field (or one enclosing it).
    pub(super) fn in_file(mut self, file: &str, text: &Arc<str>) -> SceneError {
        self.file = file.to_string();
        if self.location.is_none() && !self.field.is_empty() {
            if let Ok(root) = DeTable::parse(text) {
                self.location = locate(root.get_ref(), &self.field)
                    .map(|(span, found)| Box::new(Location::new(text, span, found.to_string())));
            }
        }
        self
    }

    /// The error against the scene text as a shader diagnostic is shown (no colour):
    ///
    /// ```text
    /// error: materials.gold.brdf.use_terms: 0 is outside 1..=3 (the fitted terms)
    ///   --> gold.toml:9:65
    ///   |
    /// 9 | brdf = { model = "ward", terms = 3, resolution = 8, use_terms = 0 }
    ///   |                                                                 ^ here
    /// ```
    ///
    /// followed, for a shader that does not compile, by its diagnostics against its own
    /// text. Without a location, `error: ` and the one-line form ([`fmt::Display`]).
    pub fn render(&self) -> String {
        let what = match &self.kind {
            SceneErrorKind::Shader(_) => "the shader has errors".to_string(),
            kind => kind.to_string(),
        };
        let mut out = match &self.location {
            Some(at) => {
                let message = if self.field.is_empty() {
                    what
                } else {
                    format!("{}: {what}", self.field)
                };
                let label = if at.found == self.field {
                    "here".to_string()
                } else {
                    format!("in `{}`", at.found)
                };
                let span = Span {
                    start: at.span.start as u32,
                    end: at.span.end as u32,
                };
                front::render(
                    &[Diagnostic::new(span, message, label)],
                    &self.file,
                    &at.text,
                )
            }
            None => match &self.kind {
                SceneErrorKind::Shader(_) => format!("error: {}:\n", self.head()),
                _ => format!("error: {self}\n"),
            },
        };
        if let SceneErrorKind::Shader(s) = &self.kind {
            out.push_str(&front::render(&s.diagnostics, &s.name, &s.text));
        }
        out.truncate(out.trim_end().len());
        out
    }

    /// `file:line:col: field` before the reason (each part there is).
    fn head(&self) -> String {
        let mut head = self.file.clone();
        if let (Some(at), false) = (&self.location, head.is_empty()) {
            head.push_str(&format!(":{}:{}", at.line, at.column));
        }
        if !self.field.is_empty() {
            if !head.is_empty() {
                head.push_str(": ");
            }
            head.push_str(&self.field);
        }
        head
    }
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let head = self.head();
        if !head.is_empty() {
            write!(f, "{head}: ")?;
        }
        write!(f, "{}", self.kind)
    }
}

impl std::error::Error for SceneError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.kind {
            SceneErrorKind::Read { error, .. } => Some(error),
            SceneErrorKind::Obj(e) => Some(e.as_ref()),
            SceneErrorKind::Texture(e) => Some(e),
            _ => None,
        }
    }
}

impl fmt::Display for SceneErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SceneErrorKind::Read { path, error } => {
                write!(f, "cannot read `{}`: {error}", path.display())
            }
            SceneErrorKind::Toml(m) | SceneErrorKind::Invalid(m) => f.write_str(m),
            SceneErrorKind::Shader(s) => write!(
                f,
                "the shader has errors:\n{}",
                front::render(&s.diagnostics, &s.name, &s.text)
            ),
            SceneErrorKind::Obj(e) => write!(f, "{e}"),
            SceneErrorKind::Texture(e) => write!(f, "{e}"),
            SceneErrorKind::Brdf(e) => write!(f, "{e}"),
        }
    }
}

impl Location {
    fn new(text: &Arc<str>, span: Range<usize>, found: String) -> Location {
        let (line, column) = front::line_col(text, span.start);
        Location {
            span,
            line,
            column,
            found,
            text: Arc::clone(text),
        }
    }
}

/// Where a table is pointed at: its key (the whole table may be many lines); anything
/// else at its value.
fn span_of(
    key: Option<&Spanned<std::borrow::Cow<'_, str>>>,
    v: &Spanned<DeValue<'_>>,
) -> Range<usize> {
    match (key, v.get_ref()) {
        (Some(k), DeValue::Table(_)) => k.span(),
        _ => v.span(),
    }
}

/// The span of `path` in `root`, or of its longest prefix the text writes, with that
/// prefix. Keys are matched whole (a key may itself hold dots: the longest that fits).
fn locate<'p>(root: &DeTable<'_>, path: &'p str) -> Option<(Range<usize>, &'p str)> {
    let mut table = Some(root);
    let mut array = None;
    let mut rest = path;
    let mut best = None;
    loop {
        let next = if let Some(t) = table {
            t.iter()
                .filter(|(k, _)| {
                    let k: &str = k.get_ref();
                    rest.starts_with(k)
                        && matches!(rest[k.len()..].chars().next(), None | Some('.' | '['))
                })
                .max_by_key(|(k, _)| k.get_ref().len())
                .map(|(k, v)| (k.get_ref().len(), span_of(Some(k), v), v))
        } else if let Some(a) = array {
            index(rest).and_then(|(i, len)| {
                let a: &toml::de::DeArray<'_> = a;
                a.get(i).map(|v| (len, span_of(None, v), v))
            })
        } else {
            None
        };
        let Some((len, span, value)) = next else {
            break;
        };
        rest = &rest[len..];
        best = Some((span, &path[..path.len() - rest.len()]));
        rest = rest.strip_prefix('.').unwrap_or(rest);
        (table, array) = match value.get_ref() {
            DeValue::Table(t) => (Some(t), None),
            DeValue::Array(a) => (None, Some(a)),
            _ => (None, None),
        };
        if rest.is_empty() {
            break;
        }
    }
    best
}

/// `[i]` at the start of `s`: the index and the length taken.
fn index(s: &str) -> Option<(usize, usize)> {
    let inner = s.strip_prefix('[')?;
    let end = inner.find(']')?;
    Some((inner[..end].parse().ok()?, end + 2))
}

/// The path of the innermost key or value of `root` whose span holds byte `at`
/// (empty when none does). A table's own span may be its header only, so every table is
/// searched.
fn path_at(root: &DeTable<'_>, at: usize) -> String {
    let mut path = String::new();
    in_table(root, at, &mut path);
    path
}

fn in_table(t: &DeTable<'_>, at: usize, path: &mut String) -> bool {
    let len = path.len();
    for (k, v) in t.iter() {
        if !path.is_empty() {
            path.push('.');
        }
        path.push_str(k.get_ref());
        if k.span().contains(&at) || in_value(v, at, path) {
            return true;
        }
        path.truncate(len);
    }
    false
}

fn in_value(v: &Spanned<DeValue<'_>>, at: usize, path: &mut String) -> bool {
    match v.get_ref() {
        DeValue::Table(t) => in_table(t, at, path) || v.span().contains(&at),
        DeValue::Array(a) => {
            let len = path.len();
            for (i, e) in a.iter().enumerate() {
                path.push_str(&format!("[{i}]"));
                if in_value(e, at, path) {
                    return true;
                }
                path.truncate(len);
            }
            v.span().contains(&at)
        }
        _ => v.span().contains(&at),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "size = [8, 8]\n[camera]\neye = [0.0, 0.0, 3.0]\n\
                        [[lights]]\ncolor = [1.0, 1.0, 1.0, 1.0]\n\
                        [materials.gold]\nbrdf = { model = \"ward\", terms = 0 }\n\
                        [materials.\"a.b\"]\nsource = \"x\"\n";

    fn at(path: &str) -> (String, String) {
        let root = DeTable::parse(TEXT).unwrap();
        let (span, found) = locate(root.get_ref(), path).expect(path);
        (TEXT[span].to_string(), found.to_string())
    }

    #[test]
    fn a_path_finds_its_value_or_its_nearest_written_ancestor() {
        let s = |a: &str, b: &str| (a.to_string(), b.to_string());
        assert_eq!(at("size[1]"), s("8", "size[1]"));
        assert_eq!(at("camera.eye"), s("[0.0, 0.0, 3.0]", "camera.eye"));
        assert_eq!(at("camera.up"), s("camera", "camera"));
        assert_eq!(
            at("lights[0].color"),
            s("[1.0, 1.0, 1.0, 1.0]", "lights[0].color")
        );
        assert_eq!(
            at("materials.gold.brdf.terms"),
            s("0", "materials.gold.brdf.terms")
        );
        assert_eq!(
            at("materials.gold.brdf.lights[0]"),
            s("brdf", "materials.gold.brdf")
        );
        assert_eq!(at("lights[0].shadow"), s("[[lights]]", "lights[0]"));
        assert_eq!(at("materials.gold.coords"), s("gold", "materials.gold"));
        assert_eq!(
            at("materials.a.b.source"),
            s("\"x\"", "materials.a.b.source")
        );
        let root = DeTable::parse(TEXT).unwrap();
        assert!(locate(root.get_ref(), "objects[0]").is_none());
    }

    #[test]
    fn a_byte_finds_the_path_it_falls_in() {
        let root = DeTable::parse(TEXT).unwrap();
        let path = |needle: &str| path_at(root.get_ref(), TEXT.find(needle).unwrap());
        assert_eq!(path("0 }"), "materials.gold.brdf.terms");
        assert_eq!(path("3.0]"), "camera.eye[2]");
        assert_eq!(path("size"), "size");
    }
}
