//! What a run checks of the output it is given before shading anything.

use std::fmt;
use std::ops::Range;

/// `out` has fewer entries than the fragments a run was asked to shade. Nothing was
/// shaded: a run never shades fewer fragments than asked without saying so.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutputTooShort {
    /// Fragments asked for (`frags.len()`).
    pub fragments: usize,
    /// Entries of `out`.
    pub room: usize,
}

impl fmt::Display for OutputTooShort {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "output has room for {} fragments, {} were asked for",
            self.room, self.fragments
        )
    }
}

impl std::error::Error for OutputTooShort {}

/// `Ok` when `out` holds a colour for every fragment of `frags`; a longer `out` is fine
/// (its first `frags.len()` entries are written).
pub(crate) fn room_for(frags: &Range<usize>, out: &[[f32; 4]]) -> Result<(), OutputTooShort> {
    if out.len() < frags.len() {
        return Err(OutputTooShort {
            fragments: frags.len(),
            room: out.len(),
        });
    }
    Ok(())
}
