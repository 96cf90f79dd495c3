//! TOML errors as a user reads them: the machine, target and scene descriptions all
//! refuse unknown fields, and serde names the unknown field the deserializer meets first
//! in its key order, which for a table sorted by key is not the file's. [`in_file_order`]
//! names the first unknown field of that table as the file writes it; [`render`] shows an
//! error as toml does (`TOML parse error at line L, column C`, the line, a caret).

use std::ops::Range;

use toml::de::{DeTable, DeValue};

/// `e`'s message and span, with an unknown field replaced by the first unknown field of
/// the same table in file order.
pub fn in_file_order(text: &str, e: &toml::de::Error) -> (String, Option<Range<usize>>) {
    let message = e.message().trim_end().to_string();
    let span = e.span();
    match span.clone().and_then(|s| first_unknown(text, &message, s)) {
        Some((name, at)) => {
            let was = unknown_name(&message).unwrap_or_default();
            (
                message.replacen(&format!("`{was}`"), &format!("`{name}`"), 1),
                Some(at),
            )
        }
        None => (message, span),
    }
}

/// `e` as text, in toml's own form, its unknown field the file's first.
pub fn render(text: &str, e: &toml::de::Error) -> String {
    let (message, span) = in_file_order(text, e);
    let Some(span) = span else {
        return format!("TOML parse error: {message}");
    };
    let start = span.start.min(text.len());
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[start..].find('\n').map_or(text.len(), |i| start + i);
    let line = &text[line_start..line_end];
    let number = text[..line_start].matches('\n').count() + 1;
    let column = text[line_start..start].chars().count() + 1;
    let width = text[start..span.end.min(line_end).max(start)]
        .chars()
        .count()
        .max(1);
    let pad = " ".repeat(number.to_string().len());
    format!(
        "TOML parse error at line {number}, column {column}\n{pad} |\n{number} | {line}\n{pad} | {}{}\n{message}\n",
        " ".repeat(column - 1),
        "^".repeat(width)
    )
}

fn unknown_name(message: &str) -> Option<&str> {
    message
        .strip_prefix("unknown field `")?
        .split_once('`')
        .map(|(n, _)| n)
}

/// The first key, by position in the file, of the table holding the key at `span` that
/// is not among the message's expected fields; `None` when that is the one named.
fn first_unknown(text: &str, message: &str, span: Range<usize>) -> Option<(String, Range<usize>)> {
    let name = unknown_name(message)?;
    let (_, after) = message.split_once("expected")?;
    // The expected fields are the backquoted words after "expected".
    let expected: Vec<&str> = after.split('`').skip(1).step_by(2).collect();
    let root = DeTable::parse(text).ok()?;
    let table = holding(root.get_ref(), &span)?;
    let first = table
        .keys()
        .filter(|k| !expected.contains(&k.get_ref().as_ref()))
        .min_by_key(|k| k.span().start)?;
    (first.get_ref().as_ref() != name).then(|| (first.get_ref().to_string(), first.span()))
}

/// The table (at any depth, arrays of tables included) one of whose keys is at `span`.
fn holding<'a, 'i>(table: &'a DeTable<'i>, span: &Range<usize>) -> Option<&'a DeTable<'i>> {
    if table.keys().any(|k| k.span() == *span) {
        return Some(table);
    }
    fn within<'a, 'i>(v: &'a DeValue<'i>, span: &Range<usize>) -> Option<&'a DeTable<'i>> {
        match v {
            DeValue::Table(t) => holding(t, span),
            DeValue::Array(a) => a.iter().find_map(|x| within(x.get_ref(), span)),
            _ => None,
        }
    }
    table.values().find_map(|v| within(v.get_ref(), span))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        a: Option<i64>,
    }

    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Outer {
        name: Option<String>,
        inner: Option<Inner>,
        list: Option<Vec<Inner>>,
    }

    fn error(text: &str) -> String {
        render(text, &toml::from_str::<Outer>(text).unwrap_err())
    }

    #[test]
    fn the_first_unknown_field_in_the_file_is_named() {
        let e = error("zeta = 1\nname = \"x\"\nalpha = 2\n");
        assert!(
            e.starts_with("TOML parse error at line 1, column 1\n  |\n1 | zeta = 1\n  | ^^^^\n"),
            "{e}"
        );
        assert!(e.contains("unknown field `zeta`, expected"), "{e}");
        // Nested tables and arrays of tables too.
        let e = error("[inner]\nz = 1\nb = 2\n");
        assert!(
            e.contains("line 2") && e.contains("unknown field `z`"),
            "{e}"
        );
        let e = error("[[list]]\na = 1\n[[list]]\nz = 1\nb = 2\n");
        assert!(
            e.contains("line 4") && e.contains("unknown field `z`"),
            "{e}"
        );
    }

    #[test]
    fn other_errors_are_toml_s_own() {
        let text = "name = 3\n";
        let e = toml::from_str::<Outer>(text).unwrap_err();
        assert_eq!(in_file_order(text, &e).0, e.message().trim_end());
        assert!(
            render(text, &e).contains("line 1, column 8"),
            "{}",
            render(text, &e)
        );
    }
}
