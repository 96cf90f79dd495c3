//! The fixed-function multitexture target: what one rendering pass can do.
//!
//! Described in TOML like the VLIW machine (`texshade_compiler::machine`): the embedded default
//! `machines/multitexture-1999.toml`; [`Target::from_toml`] reads another description,
//! inheriting left-out fields from the default. Unknown fields are errors and every value
//! is range checked, so a [`Target`] that exists is usable.

use std::fmt;

use serde::Deserialize;

/// The embedded default: 1999 hardware with unsigned 8-bit buffers.
pub const DEFAULT_TOML: &str = include_str!("../../machines/multitexture-1999.toml");
/// The float variant: signed float buffers.
pub const FLOAT_TOML: &str = include_str!("../../machines/multitexture-float.toml");

/// An operation of one combiner stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CombinerOp {
    /// a * b
    Modulate,
    /// a + b
    Add,
    /// a + b - 0.5
    AddSigned,
    /// a * (1 - t) + b * t, t a texture, colour or constant
    Interpolate,
    /// a
    Replace,
}

impl CombinerOp {
    pub fn name(self) -> &'static str {
        match self {
            CombinerOp::Modulate => "modulate",
            CombinerOp::Add => "add",
            CombinerOp::AddSigned => "add-signed",
            CombinerOp::Interpolate => "interpolate",
            CombinerOp::Replace => "replace",
        }
    }
}

/// How a pass's result reaches its destination buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BlendOp {
    /// dst = dst + src
    Add,
    /// dst = dst * src
    Multiply,
}

/// The storage of every buffer (and of the framebuffer).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BufferFormat {
    /// Unsigned 8 bits per component, [0, 1]; signed values stored as (x + 1) / 2.
    Unorm8,
    /// Signed f32 per component, no quantisation.
    Float32,
}

impl BufferFormat {
    /// Bytes per pixel of one RGBA buffer.
    pub fn bytes_per_pixel(self) -> u32 {
        match self {
            BufferFormat::Unorm8 => 4,
            BufferFormat::Float32 => 16,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            BufferFormat::Unorm8 => "unorm8",
            BufferFormat::Float32 => "float32",
        }
    }
}

/// One multitexture target.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Target {
    pub name: String,
    pub texture_units: u32,
    pub colour_inputs: u32,
    pub constants: u32,
    pub combiner_stages: u32,
    pub min_shift: i8,
    pub max_shift: i8,
    pub combiner_ops: Vec<CombinerOp>,
    pub expand_mapping: bool,
    pub blend_ops: Vec<BlendOp>,
    pub buffer_format: BufferFormat,
}

/// Why a target description was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TargetError {
    Parse(String),
    Missing(&'static str),
    OutOfRange {
        field: &'static str,
        value: i64,
        min: i64,
        max: i64,
    },
    /// A chain without `replace` cannot apply a scale on its own, and without `modulate`
    /// and `add` nothing useful compiles.
    MissingOp(&'static str),
}

impl fmt::Display for TargetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TargetError::Parse(m) => write!(f, "multitexture target: {}", m.trim_end()),
            TargetError::Missing(field) => {
                write!(f, "multitexture target: missing field `{field}`")
            }
            TargetError::OutOfRange {
                field,
                value,
                min,
                max,
            } => write!(
                f,
                "multitexture target: `{field}` = {value} is out of range (must be {min}..={max})"
            ),
            TargetError::MissingOp(op) => {
                write!(f, "multitexture target: `combiner_ops` must include `{op}`")
            }
        }
    }
}

impl std::error::Error for TargetError {}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawTarget {
    name: Option<String>,
    texture_units: Option<i64>,
    colour_inputs: Option<i64>,
    constants: Option<i64>,
    combiner_stages: Option<i64>,
    min_shift: Option<i64>,
    max_shift: Option<i64>,
    combiner_ops: Option<Vec<CombinerOp>>,
    expand_mapping: Option<bool>,
    blend_ops: Option<Vec<BlendOp>>,
    buffer_format: Option<BufferFormat>,
}

fn parse_raw(text: &str) -> Result<RawTarget, TargetError> {
    toml::from_str(text).map_err(|e| TargetError::Parse(crate::toml_error::render(text, &e)))
}

fn ranged(field: &'static str, v: Option<i64>, min: i64, max: i64) -> Result<i64, TargetError> {
    let value = v.ok_or(TargetError::Missing(field))?;
    if (min..=max).contains(&value) {
        Ok(value)
    } else {
        Err(TargetError::OutOfRange {
            field,
            value,
            min,
            max,
        })
    }
}

impl Target {
    /// The embedded 1999 target.
    pub fn multitexture_1999() -> Target {
        // The embedded file is covered by a test; fall back to the same values in code
        // rather than panic if it were ever broken.
        Target::from_toml(DEFAULT_TOML).unwrap_or_else(|_| Target {
            name: "multitexture-1999".into(),
            texture_units: 2,
            colour_inputs: 2,
            constants: 2,
            combiner_stages: 2,
            min_shift: -1,
            max_shift: 2,
            combiner_ops: vec![
                CombinerOp::Modulate,
                CombinerOp::Add,
                CombinerOp::AddSigned,
                CombinerOp::Interpolate,
                CombinerOp::Replace,
            ],
            expand_mapping: true,
            blend_ops: vec![BlendOp::Add, BlendOp::Multiply],
            buffer_format: BufferFormat::Unorm8,
        })
    }

    /// The embedded float variant.
    pub fn multitexture_float() -> Target {
        Target::from_toml(FLOAT_TOML).unwrap_or_else(|_| Target {
            name: "multitexture-float".into(),
            buffer_format: BufferFormat::Float32,
            ..Target::multitexture_1999()
        })
    }

    /// Read a description; left-out fields come from the embedded 1999 target.
    pub fn from_toml(text: &str) -> Result<Target, TargetError> {
        let raw = parse_raw(text)?;
        let base = parse_raw(DEFAULT_TOML)?;
        let t = Target {
            name: raw.name.or(base.name).ok_or(TargetError::Missing("name"))?,
            texture_units: ranged(
                "texture_units",
                raw.texture_units.or(base.texture_units),
                1,
                32,
            )? as u32,
            colour_inputs: ranged(
                "colour_inputs",
                raw.colour_inputs.or(base.colour_inputs),
                0,
                32,
            )? as u32,
            constants: ranged("constants", raw.constants.or(base.constants), 0, 32)? as u32,
            combiner_stages: ranged(
                "combiner_stages",
                raw.combiner_stages.or(base.combiner_stages),
                1,
                64,
            )? as u32,
            min_shift: ranged("min_shift", raw.min_shift.or(base.min_shift), -8, 0)? as i8,
            max_shift: ranged("max_shift", raw.max_shift.or(base.max_shift), 0, 8)? as i8,
            combiner_ops: raw
                .combiner_ops
                .or(base.combiner_ops)
                .ok_or(TargetError::Missing("combiner_ops"))?,
            expand_mapping: raw
                .expand_mapping
                .or(base.expand_mapping)
                .ok_or(TargetError::Missing("expand_mapping"))?,
            blend_ops: raw
                .blend_ops
                .or(base.blend_ops)
                .ok_or(TargetError::Missing("blend_ops"))?,
            buffer_format: raw
                .buffer_format
                .or(base.buffer_format)
                .ok_or(TargetError::Missing("buffer_format"))?,
        };
        for op in [CombinerOp::Replace, CombinerOp::Modulate, CombinerOp::Add] {
            if !t.combiner_ops.contains(&op) {
                return Err(TargetError::MissingOp(op.name()));
            }
        }
        Ok(t)
    }

    pub fn has_op(&self, op: CombinerOp) -> bool {
        self.combiner_ops.contains(&op)
    }

    pub fn has_blend(&self, op: BlendOp) -> bool {
        self.blend_ops.contains(&op)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_targets_load() {
        let t = Target::from_toml(DEFAULT_TOML).unwrap();
        assert_eq!(t.texture_units, 2);
        assert_eq!(t.buffer_format, BufferFormat::Unorm8);
        let f = Target::from_toml(FLOAT_TOML).unwrap();
        assert_eq!(f.buffer_format, BufferFormat::Float32);
        assert_eq!(f.combiner_stages, t.combiner_stages);
    }

    #[test]
    fn bad_descriptions_are_errors() {
        assert!(matches!(
            Target::from_toml("texture_unitz = 2"),
            Err(TargetError::Parse(_))
        ));
        assert!(matches!(
            Target::from_toml("texture_units = 0"),
            Err(TargetError::OutOfRange { .. })
        ));
        assert!(matches!(
            Target::from_toml("combiner_ops = [\"add\", \"modulate\"]"),
            Err(TargetError::MissingOp("replace"))
        ));
        assert!(Target::from_toml("blend_ops = [\"subtract\"]").is_err());
    }
}
