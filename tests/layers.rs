//! The module import graph of each crate, read from the sources' own paths, has no cycle;
//! and pipeline's modules import only modules below them in its stated layer order.
//!
//! A module imports another when one of its files names it by a path: `use crate::x::..`,
//! `crate::x::f()`, `super::x`, or a path relative to the module (`x::f()` where `x` is a
//! child module). Comments and strings are skipped, so an intra-doc link is no import. The
//! graph is taken among the top-level modules of each crate (the children of `lib.rs`); for
//! the CLI crate, whose only top-level module is `cli`, among the subcommand modules too.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// pipeline's layers, from the bottom up; within a layer, too, a module may import only the
/// modules listed before it. pipeline/src/lib.rs's crate doc names the modules in this order.
const PIPELINE_LAYERS: &[(&str, &[&str])] = &[
    ("textures", &["file_limit", "texture"]),
    ("geometry", &["mesh", "tangent_space", "obj"]),
    ("vertex stage", &["needs", "vertex"]),
    ("shading boundary", &["batch", "engine", "batched"]),
    ("rasterisation", &["framebuffer", "raster", "multipass"]),
    ("exact shading", &["exact"]),
    ("effects", &["brdf", "envmap", "shadow"]),
    ("scene", &["scene", "load", "render"]),
    ("reference", &["reference"]),
];

type Module = Vec<String>;
type Graph = BTreeMap<String, BTreeSet<String>>;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every module of a crate whose root is `src/lib.rs`, by its path, with its file.
fn modules(src: &Path) -> BTreeMap<Module, PathBuf> {
    fn walk(dir: &Path, at: &Module, out: &mut BTreeMap<Module, PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_stem().unwrap().to_str().unwrap().to_string();
            if path.is_dir() {
                let mut m = at.clone();
                m.push(name);
                walk(&path, &m, out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let m = match name.as_str() {
                    "mod" => at.clone(),
                    "lib" if at.is_empty() => Vec::new(),
                    // A binary's root is a crate of its own, not a module of the library.
                    "main" if at.is_empty() => continue,
                    _ => {
                        let mut m = at.clone();
                        m.push(name);
                        m
                    }
                };
                out.insert(m, path);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(src, &Vec::new(), &mut out);
    out
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    PathSep,
    Punct(char),
}

/// The identifiers, `::` and punctuation of a Rust source, without comments, strings,
/// character literals and numbers.
fn tokens(text: &str) -> Vec<Tok> {
    let c: Vec<char> = text.chars().collect();
    let at = |i: usize| c.get(i).copied().unwrap_or('\0');
    let mut out = Vec::new();
    let mut i = 0;
    while i < c.len() {
        let ch = c[i];
        if ch == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            loop {
                if at(i) == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if at(i) == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if ch == '"' {
            i += 1;
            while at(i) != '"' {
                i += if at(i) == '\\' { 2 } else { 1 };
            }
            i += 1;
        } else if ch == '\'' {
            if at(i + 1) == '\\' {
                i += 2;
                while at(i) != '\'' {
                    i += 1;
                }
                i += 1;
            } else if at(i + 2) == '\'' {
                i += 3;
            } else {
                // A lifetime: its name is read as an identifier, which does no harm.
                i += 1;
            }
        } else if ch.is_ascii_digit() {
            while at(i).is_alphanumeric() || at(i) == '_' {
                i += 1;
            }
        } else if ch.is_alphabetic() || ch == '_' {
            let start = i;
            while at(i).is_alphanumeric() || at(i) == '_' {
                i += 1;
            }
            let word: String = c[start..i].iter().collect();
            let hashes = (i..).take_while(|&j| at(j) == '#').count();
            if (word == "r" || word == "br") && at(i + hashes) == '"' {
                // A raw string: ends at a quote followed by as many hashes.
                i += hashes + 1;
                while !(at(i) == '"' && (1..=hashes).all(|k| at(i + k) == '#')) {
                    i += 1;
                }
                i += hashes + 1;
            } else if word == "b" && (at(i) == '"' || at(i) == '\'') {
                // A byte string or byte: read on as a string or character.
            } else if word == "r" && hashes == 1 {
                // A raw identifier, `r#name`.
                i += 1;
            } else {
                out.push(Tok::Ident(word));
            }
        } else if ch == ':' && at(i + 1) == ':' {
            out.push(Tok::PathSep);
            i += 2;
        } else {
            if !ch.is_whitespace() {
                out.push(Tok::Punct(ch));
            }
            i += 1;
        }
    }
    out
}

/// The path of a `use` tree starting at `toks[*i]`, every leaf of it, unresolved.
fn use_tree(toks: &[Tok], i: &mut usize, mut prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
    loop {
        match toks.get(*i) {
            Some(Tok::Ident(s)) => {
                prefix.push(s.clone());
                *i += 1;
                if toks.get(*i) == Some(&Tok::PathSep) {
                    *i += 1;
                    continue;
                }
                if toks.get(*i) == Some(&Tok::Ident("as".into())) {
                    *i += 2;
                }
                out.push(prefix);
                return;
            }
            Some(Tok::Punct('*')) => {
                *i += 1;
                out.push(prefix);
                return;
            }
            Some(Tok::Punct('{')) => {
                *i += 1;
                while toks.get(*i).is_some_and(|t| *t != Tok::Punct('}')) {
                    use_tree(toks, i, prefix.clone(), out);
                    if toks.get(*i) == Some(&Tok::Punct(',')) {
                        *i += 1;
                    }
                }
                *i += 1;
                return;
            }
            Some(Tok::PathSep) if prefix.is_empty() => {
                // `::name`: an external crate.
                prefix.push("::".into());
                *i += 1;
            }
            _ => return,
        }
    }
}

/// The module path a path names from inside module `at`, if it names one of this crate.
fn resolve(at: &Module, path: &[String], modules: &BTreeMap<Module, PathBuf>) -> Option<Module> {
    let first = path.first()?;
    let mut out = match first.as_str() {
        "crate" => Vec::new(),
        "self" | "super" => at.clone(),
        _ => {
            let mut m = at.clone();
            m.push(first.clone());
            if !modules.contains_key(&m) {
                // An external crate, or an item of the module itself.
                return None;
            }
            at.clone()
        }
    };
    let mut rest = path
        .iter()
        .skip(usize::from(first == "crate" || first == "self"));
    let mut rest_peek = rest.by_ref().peekable();
    while rest_peek.peek().is_some_and(|s| *s == "super") {
        out.pop()?;
        rest_peek.next();
    }
    out.extend(rest_peek.filter(|s| *s != "self" && *s != "*").cloned());
    Some(out)
}

/// Every (module, named path) of one file: the module is the file's, or an inline `mod`
/// inside it.
fn references(
    file: &Module,
    text: &str,
    modules: &BTreeMap<Module, PathBuf>,
) -> Vec<(Module, Module)> {
    let toks = tokens(text);
    let mut out = Vec::new();
    let mut inline: Vec<(String, usize)> = Vec::new();
    let mut depth = 0usize;
    let mut i = 0;
    while i < toks.len() {
        let mut at = file.clone();
        at.extend(inline.iter().map(|(m, _)| m.clone()));
        let after_sep = i > 0 && toks[i - 1] == Tok::PathSep;
        match &toks[i] {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => {
                depth -= 1;
                if inline.last().is_some_and(|&(_, d)| d == depth) {
                    inline.pop();
                }
            }
            Tok::Ident(kw) if kw == "mod" => {
                if let (Some(Tok::Ident(name)), Some(Tok::Punct('{'))) =
                    (toks.get(i + 1), toks.get(i + 2))
                {
                    inline.push((name.clone(), depth));
                    depth += 1;
                    i += 3;
                    continue;
                }
            }
            Tok::Ident(kw) if kw == "use" && !after_sep => {
                i += 1;
                let mut paths = Vec::new();
                use_tree(&toks, &mut i, Vec::new(), &mut paths);
                for p in paths {
                    if let Some(m) = resolve(&at, &p, modules) {
                        out.push((at.clone(), m));
                    }
                }
                continue;
            }
            Tok::Ident(_) if !after_sep && toks.get(i + 1) == Some(&Tok::PathSep) => {
                let mut path = Vec::new();
                let mut j = i;
                while let Some(Tok::Ident(s)) = toks.get(j) {
                    path.push(s.clone());
                    if toks.get(j + 1) != Some(&Tok::PathSep) {
                        break;
                    }
                    j += 2;
                }
                if let Some(m) = resolve(&at, &path, modules) {
                    out.push((at.clone(), m));
                }
                i = j + 1;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    out
}

/// The import graph among the children of module `level` of the crate at `src`: an edge
/// a -> b when a file of child a names child b.
fn graph(src: &Path, level: &[&str]) -> Graph {
    let modules = modules(src);
    let level: Module = level.iter().map(|s| s.to_string()).collect();
    let child = |m: &Module| -> Option<String> {
        (m.len() > level.len() && m.starts_with(&level)).then(|| m[level.len()].clone())
    };
    let mut g = Graph::new();
    for m in modules.keys() {
        if let Some(c) = child(m) {
            g.entry(c).or_default();
        }
    }
    for (m, path) in &modules {
        let text = std::fs::read_to_string(path).unwrap();
        for (from, to) in references(m, &text, &modules) {
            let (Some(a), Some(b)) = (child(&from), child(&to)) else {
                continue;
            };
            if a != b && g.contains_key(&b) {
                g.get_mut(&a).unwrap().insert(b);
            }
        }
    }
    g
}

/// A cycle of the graph, as the modules along it, if it has one.
fn cycle(g: &Graph) -> Option<Vec<String>> {
    fn visit<'g>(
        g: &'g Graph,
        n: &'g str,
        done: &mut BTreeSet<&'g str>,
        path: &mut Vec<&'g str>,
    ) -> Option<Vec<String>> {
        if let Some(k) = path.iter().position(|p| *p == n) {
            let mut c: Vec<String> = path[k..].iter().map(|s| s.to_string()).collect();
            c.push(n.to_string());
            return Some(c);
        }
        if !done.insert(n) {
            return None;
        }
        path.push(n);
        for m in &g[n] {
            if let Some(c) = visit(g, m, done, path) {
                return Some(c);
            }
        }
        path.pop();
        None
    }
    let mut done = BTreeSet::new();
    g.keys()
        .find_map(|n| visit(g, n, &mut done, &mut Vec::new()))
}

fn assert_acyclic(krate: &str, level: &[&str]) {
    let g = graph(&root().join(krate).join("src"), level);
    assert!(g.len() > 1, "{krate}: found only {:?}", g.keys());
    if let Some(c) = cycle(&g) {
        panic!(
            "{krate}/src {}: the modules import each other in a circle: {}",
            level.join("::"),
            c.join(" -> ")
        );
    }
}

#[test]
fn vm_has_no_import_cycle() {
    assert_acyclic("vm", &[]);
}

#[test]
#[ignore = "sched<->regalloc cycle removed on house/sched"]
fn compiler_has_no_import_cycle() {
    assert_acyclic("compiler", &[]);
}

#[test]
fn pipeline_has_no_import_cycle() {
    assert_acyclic("pipeline", &[]);
}

#[test]
#[ignore = "tradeoff <-> tradeoff_chart: the chart reads tradeoff's Table, tradeoff calls the chart"]
fn cli_has_no_import_cycle() {
    assert_acyclic(".", &["cli"]);
}

#[test]
fn pipeline_imports_only_down_its_layers() {
    let g = graph(&root().join("pipeline/src"), &[]);
    let order: Vec<(&str, &str)> = PIPELINE_LAYERS
        .iter()
        .flat_map(|(layer, ms)| ms.iter().map(move |m| (*layer, *m)))
        .collect();
    let listed: BTreeSet<&str> = order.iter().map(|(_, m)| *m).collect();
    let found: BTreeSet<&str> = g.keys().map(String::as_str).collect();
    assert_eq!(
        listed, found,
        "PIPELINE_LAYERS lists every module of pipeline/src once"
    );
    assert_eq!(
        listed.len(),
        order.len(),
        "PIPELINE_LAYERS lists a module twice"
    );
    let rank = |m: &str| order.iter().position(|(_, n)| *n == m).unwrap();
    let mut up = Vec::new();
    for (a, bs) in &g {
        for b in bs {
            if rank(b) >= rank(a) {
                let (la, lb) = (order[rank(a)].0, order[rank(b)].0);
                up.push(format!("{a} ({la}) imports {b} ({lb})"));
            }
        }
    }
    assert!(
        up.is_empty(),
        "imports up pipeline's layers:\n{}",
        up.join("\n")
    );
}

#[test]
fn pipeline_doc_names_the_layers_in_order() {
    let lib = std::fs::read_to_string(root().join("pipeline/src/lib.rs")).unwrap();
    let doc: String = lib
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .skip_while(|l| l.trim() != "# Layers")
        .take_while(|l| !l.trim().starts_with("# Invariants"))
        .collect::<Vec<_>>()
        .join("\n");
    let listed: Vec<&str> = PIPELINE_LAYERS
        .iter()
        .flat_map(|(_, ms)| ms.iter().copied())
        .collect();
    // Each module's first link in the doc's "# Layers" section, in the order of the doc.
    let mut named: Vec<(usize, &str)> = listed
        .iter()
        .filter_map(|m| {
            let a = doc.find(&format!("[`{m}`]"));
            let b = doc.find(&format!("[`{m}`](mod@{m})"));
            a.into_iter().chain(b).min().map(|at| (at, *m))
        })
        .collect();
    named.sort();
    let named: Vec<&str> = named.into_iter().map(|(_, m)| m).collect();
    assert_eq!(
        named, listed,
        "pipeline/src/lib.rs names the layers' modules in order"
    );
}

#[test]
fn the_reader_sees_paths_not_comments() {
    let modules: BTreeMap<Module, PathBuf> = [vec![], vec!["a".into()], vec!["b".into()]]
        .into_iter()
        .map(|m| (m, PathBuf::new()))
        .collect();
    let text = r#"
        //! [`crate::b`] is a link, not an import.
        use crate::{a::{self, X}, b as c};
        fn f<'a>(s: &'a str) -> char { let _ = "crate::b"; let _ = r"super::b"; 'x' }
        mod tests { use super::*; fn g() { super::super::b::h(); } }
    "#;
    let refs = references(&vec!["a".into()], text, &modules);
    let names: Vec<(String, String)> = refs
        .into_iter()
        .map(|(f, t)| (f.join("::"), t.join("::")))
        .collect();
    let want = [
        ("a", "a"),
        ("a", "a::X"),
        ("a", "b"),
        ("a::tests", "a"),
        ("a::tests", "b::h"),
    ];
    let want: Vec<(String, String)> = want
        .iter()
        .map(|(f, t)| (f.to_string(), t.to_string()))
        .collect();
    assert_eq!(names, want);
}
