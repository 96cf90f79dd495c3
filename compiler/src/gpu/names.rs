//! Identifiers of the GPU interface: the shader's own names where GLSL and WGSL accept them,
//! a documented prefix where they do not.

use std::collections::HashSet;

/// Words neither language lets a global variable be: keywords and reserved words of GLSL
/// 4.x and of WGSL, and the built-in functions the emitted code calls or that a global of
/// the same name would hide.
const RESERVED: &[&str] = &[
    // GLSL keywords and reserved words
    "attribute",
    "const",
    "uniform",
    "varying",
    "buffer",
    "shared",
    "coherent",
    "volatile",
    "restrict",
    "readonly",
    "writeonly",
    "layout",
    "centroid",
    "flat",
    "smooth",
    "noperspective",
    "patch",
    "sample",
    "break",
    "continue",
    "do",
    "for",
    "while",
    "switch",
    "case",
    "default",
    "if",
    "else",
    "subroutine",
    "in",
    "out",
    "inout",
    "float",
    "double",
    "int",
    "void",
    "bool",
    "true",
    "false",
    "invariant",
    "precise",
    "discard",
    "return",
    "lowp",
    "mediump",
    "highp",
    "precision",
    "struct",
    "common",
    "partition",
    "active",
    "asm",
    "class",
    "union",
    "enum",
    "typedef",
    "template",
    "this",
    "resource",
    "goto",
    "inline",
    "noinline",
    "public",
    "static",
    "extern",
    "external",
    "interface",
    "long",
    "short",
    "half",
    "fixed",
    "unsigned",
    "superp",
    "input",
    "output",
    "filter",
    "sizeof",
    "cast",
    "namespace",
    "using",
    "uint",
    "atomic_uint",
    "mat2",
    "mat3",
    "mat4",
    "vec2",
    "vec3",
    "vec4",
    "ivec2",
    "ivec3",
    "ivec4",
    "uvec2",
    "uvec3",
    "uvec4",
    "bvec2",
    "bvec3",
    "bvec4",
    "dvec2",
    "dvec3",
    "dvec4",
    "sampler",
    "sampler1D",
    "sampler2D",
    "sampler3D",
    "samplerCube",
    "sampler2DShadow",
    "texture2D",
    "texture",
    "image2D",
    // GLSL built-in functions
    "textureLod",
    "textureProj",
    "texelFetch",
    "mix",
    "min",
    "max",
    "clamp",
    "abs",
    "sign",
    "step",
    "floor",
    "ceil",
    "fract",
    "mod",
    "dot",
    "cross",
    "length",
    "normalize",
    "pow",
    "exp",
    "exp2",
    "log",
    "log2",
    "sqrt",
    "lessThan",
    "lessThanEqual",
    "greaterThan",
    "greaterThanEqual",
    "equal",
    "notEqual",
    "any",
    "all",
    "not",
    "isnan",
    "isinf",
    "fma",
    "floatBitsToUint",
    "uintBitsToFloat",
    "main",
    // WGSL keywords and reserved words
    "alias",
    "const_assert",
    "diagnostic",
    "enable",
    "fn",
    "let",
    "loop",
    "override",
    "requires",
    "var",
    "array",
    "atomic",
    "f16",
    "f32",
    "i32",
    "u32",
    "mat2x2",
    "mat3x3",
    "mat4x4",
    "ptr",
    "sampler_comparison",
    "texture_2d",
    "texture_depth_2d",
    "vec",
    "mat",
    "NULL",
    "Self",
    "abstract",
    "actor",
    "alignas",
    "alignof",
    "as",
    "async",
    "attribute",
    "auto",
    "await",
    "become",
    "binding_array",
    "catch",
    "co_await",
    "co_return",
    "co_yield",
    "concept",
    "const_cast",
    "consteval",
    "constexpr",
    "constinit",
    "crate",
    "debugger",
    "decltype",
    "delete",
    "dynamic_cast",
    "elif",
    "explicit",
    "export",
    "final",
    "finally",
    "friend",
    "from",
    "fxgroup",
    "get",
    "handle",
    "impl",
    "implements",
    "import",
    "instanceof",
    "macro",
    "macro_rules",
    "match",
    "meta",
    "mod",
    "module",
    "move",
    "mut",
    "mutable",
    "new",
    "nil",
    "noexcept",
    "null",
    "nullptr",
    "of",
    "operator",
    "package",
    "packoffset",
    "pixelfragment",
    "private",
    "protected",
    "pub",
    "readonly",
    "ref",
    "regardless",
    "register",
    "reinterpret_cast",
    "require",
    "self",
    "set",
    "signed",
    "sizeof",
    "static_assert",
    "static_cast",
    "std",
    "super",
    "target",
    "technique",
    "technique10",
    "technique11",
    "throw",
    "trait",
    "try",
    "type",
    "typedef",
    "typeid",
    "typename",
    "typeof",
    "unless",
    "unsafe",
    "unused",
    "use",
    "virtual",
    "where",
    "with",
    "yield",
    "select",
    "bitcast",
    "textureSample",
    "textureSampleLevel",
    "textureSampleCompareLevel",
];

/// The names taken so far, and the rule for new ones.
#[derive(Clone, Debug, Default)]
pub struct Names {
    taken: HashSet<String>,
}

/// Letters, digits and `_`, not starting with a digit; anything else becomes `_`.
fn sanitise(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, '_');
    }
    // Both languages reserve `__` (GLSL anywhere, WGSL as a prefix).
    while s.contains("__") {
        s = s.replace("__", "_");
    }
    s
}

/// `v3_12`: the form of the shader's statement variables.
fn is_statement_var(n: &str) -> bool {
    n.strip_prefix('v')
        .is_some_and(|r| r.starts_with(|c: char| c.is_ascii_digit()))
}

impl Names {
    /// Take a name the back end chose (`t0`, `E1`, `ts_frag`): it must be unique.
    pub fn fixed(&mut self, name: &str) -> String {
        self.taken.insert(name.to_string());
        name.to_string()
    }

    /// A name for the shader's own `name` (a texture): `name` itself where both languages
    /// accept it and nothing else has it, else `prefix` + the name made an identifier,
    /// numbered when that too is taken. `companions` are suffixes that must be free as well
    /// (WGSL's `_sampler`).
    pub fn own(&mut self, name: &str, prefix: &str, companions: &[&str]) -> String {
        let free = |taken: &HashSet<String>, n: &str| {
            !taken.contains(n)
                && !RESERVED.contains(&n)
                && companions
                    .iter()
                    .all(|c| !taken.contains(&format!("{n}{c}")))
        };
        let plain = sanitise(name);
        let ok = plain == name
            && !plain.starts_with("gl_")
            && !plain.starts_with("ts_")
            && !plain.starts_with('_')
            && !is_statement_var(&plain)
            && free(&self.taken, &plain);
        let mut chosen = if ok {
            plain
        } else {
            format!("{prefix}{}", plain.trim_start_matches('_'))
        };
        let base = chosen.clone();
        let mut k = 1;
        while !free(&self.taken, &chosen) {
            chosen = format!("{base}_{k}");
            k += 1;
        }
        self.taken.insert(chosen.clone());
        for c in companions {
            self.taken.insert(format!("{chosen}{c}"));
        }
        chosen
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_names_are_kept_unless_reserved_or_taken() {
        let mut n = Names::default();
        n.fixed("t0");
        assert_eq!(n.own("albedo", "tex_", &["_sampler"]), "albedo");
        assert_eq!(n.own("t0", "tex_", &["_sampler"]), "tex_t0");
        assert_eq!(n.own("texture", "tex_", &[]), "tex_texture");
        assert_eq!(n.own("sample", "tex_", &[]), "tex_sample");
        assert_eq!(n.own("gl_x", "tex_", &[]), "tex_gl_x");
        assert_eq!(n.own("light:0", "tex_", &[]), "tex_light_0");
        assert_eq!(n.own("a__b", "tex_", &[]), "tex_a_b");
        assert_eq!(n.own("v0_1", "tex_", &[]), "tex_v0_1");
        assert_eq!(n.own("v", "tex_", &[]), "v");
        // `albedo_sampler` is WGSL's companion of `albedo`.
        assert_eq!(n.own("albedo_sampler", "tex_", &[]), "tex_albedo_sampler");
    }
}
