//! Parsers for the values of command-line options (`NAME=r,g,b,a` and friends), and the
//! ranges of the numeric ones.

use clap::builder::RangedU64ValueParser;

/// Most fragments `bench` shades per engine: each engine keeps an output of 16 bytes a
/// fragment (512 MiB here), so a larger count is memory, not a measurement.
pub const MAX_FRAGMENTS: u64 = 1 << 25;
/// Most threads `bench` runs an engine on (each is an OS thread with its own scratch).
pub const MAX_THREADS: u64 = 256;
/// Most timed frames of `bench SCENE` and `tradeoff` (a median of more says nothing new).
pub const MAX_FRAMES: u64 = 10_000;

/// A count option in `1..=max`; clap refuses anything else as a usage error (exit 2),
/// naming the range.
pub fn count(max: u64) -> RangedU64ValueParser<usize> {
    RangedU64ValueParser::<usize>::new().range(1..=max)
}

/// A `--sampler` value: `exact` or `unorm8` (the scene file's `sampler`).
pub fn sampler(s: &str) -> Result<texshade_pipeline::texture::Precision, String> {
    texshade_pipeline::texture::Precision::parse(s)
}

/// Four comma-separated numbers, or one number meaning all four.
pub fn parse_rgba(s: &str) -> Result<[f32; 4], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let nums: Result<Vec<f32>, String> = parts
        .iter()
        .map(|p| {
            p.parse::<f32>()
                .map_err(|_| format!("`{p}` is not a number"))
        })
        .collect();
    let nums = nums?;
    match nums.as_slice() {
        [c] => Ok([*c; 4]),
        [r, g, b, a] => Ok([*r, *g, *b, *a]),
        _ => Err(format!(
            "expected four numbers r,g,b,a (or one for all four), got {}",
            nums.len()
        )),
    }
}

/// `NAME=r,g,b,a`; with `value_optional`, a bare `NAME` means (0, 0, 0, 0).
fn parse_binding(s: &str, value_optional: bool) -> Result<(String, [f32; 4]), String> {
    match s.split_once('=') {
        Some((name, value)) => {
            let name = name.trim();
            if name.is_empty() {
                return Err("missing name before `=`".into());
            }
            Ok((name.to_string(), parse_rgba(value)?))
        }
        None if value_optional && !s.trim().is_empty() => Ok((s.trim().to_string(), [0.0; 4])),
        None => Err("expected NAME=r,g,b,a".into()),
    }
}

/// A `--texture NAME[=r,g,b,a]` value.
pub fn texture(s: &str) -> Result<(String, [f32; 4]), String> {
    let (name, v) = parse_binding(s, true)?;
    check_identifier(&name)?;
    Ok((name, v))
}

/// A `--param NAME=r,g,b,a` value.
pub fn param(s: &str) -> Result<(String, [f32; 4]), String> {
    let (name, v) = parse_binding(s, false)?;
    check_identifier(&name)?;
    Ok((name, v))
}

/// A `--light L=r,g,b,a` or `--texcoord K=s,t,r,q` value: an index and a 4-vector.
pub fn indexed(s: &str) -> Result<(u32, [f32; 4]), String> {
    let (name, v) = parse_binding(s, false)?;
    let index = name
        .parse::<u32>()
        .map_err(|_| format!("`{name}` is not an index (expected an unsigned integer)"))?;
    if index >= 1024 {
        return Err(format!("index {index} is too large (at most 1023)"));
    }
    Ok((index, v))
}

fn check_identifier(name: &str) -> Result<(), String> {
    let ok = name
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(format!("`{name}` is not a valid name"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bindings() {
        assert_eq!(
            texture("a=1,0,0.5,1").unwrap(),
            ("a".into(), [1.0, 0.0, 0.5, 1.0])
        );
        assert_eq!(texture("a").unwrap(), ("a".into(), [0.0; 4]));
        assert_eq!(indexed("2=0.5").unwrap(), (2, [0.5; 4]));
        assert!(texture("a=1,2").is_err());
        assert!(texture("a=x,1,1,1").is_err());
        assert!(texture("=1").is_err());
        assert!(param("p").is_err());
        assert!(indexed("x=1,1,1,1").is_err());
        assert!(sampler("unorm8").is_ok() && sampler("unorm7").is_err());
    }
}
