//! Level 0 of an RGBA8 `unsigned` texture kept as its bytes, padded by one column and one
//! row, for the SIMD bilinear paths (`lanes`, `avx512`).
//!
//! Invariants, for a `width` x `height` level built with wrap `wrap`:
//!
//! - `texels` has `pitch * (height + 1)` entries, `pitch = width + 1`; texel `(i, j)` of the
//!   level is `texels[j * pitch + i]`, one little-endian `u32` (red in the low byte), and
//!   `levels[0].texels[j * width + i][c]` is `byte c / 255` (f32 division).
//! - Column `width` repeats column 0 and row `height` repeats row 0 for [`Wrap::Repeat`]
//!   (the last column and row for clamp), so with `i, j` already wrapped into the level the
//!   bilinear footprint is always `k, k + 1, k + pitch, k + pitch + 1` with
//!   `k = j * pitch + i`: the right-hand texel needs no second wrap, and the two texels of a
//!   row are adjacent, so one 64-bit load fetches both.
//!
//! The padding costs `(width + height + 1) * 4` bytes (2 KiB for a 256x256 texture).

use super::Wrap;

#[derive(Clone, Debug, PartialEq)]
pub struct PackedRgba8 {
    pub width: u32,
    pub height: u32,
    /// `width + 1`: the distance between rows, in texels.
    pub pitch: u32,
    /// The wrap the padding was built for; a path relying on the padding checks it.
    pub wrap: Wrap,
    pub texels: Vec<u32>,
}

impl PackedRgba8 {
    /// From `width * height * 4` RGBA8 bytes, row 0 first (the caller checked the size).
    pub fn new(width: u32, height: u32, bytes: &[u8], wrap: Wrap) -> PackedRgba8 {
        let (w, h) = (width as usize, height as usize);
        let pitch = w + 1;
        let mut texels = Vec::with_capacity(pitch * (h + 1));
        let word = |p: &[u8]| u32::from_le_bytes([p[0], p[1], p[2], p[3]]);
        for row in bytes.chunks_exact(w * 4).take(h) {
            let start = texels.len();
            texels.extend(row.chunks_exact(4).map(word));
            let pad = match wrap {
                Wrap::Repeat => texels[start],
                Wrap::Clamp | Wrap::Border => texels[start + w - 1],
            };
            texels.push(pad);
        }
        let last_row = match wrap {
            Wrap::Repeat => 0,
            Wrap::Clamp | Wrap::Border => h - 1,
        };
        texels.extend_from_within(last_row * pitch..(last_row + 1) * pitch);
        PackedRgba8 {
            width,
            height,
            pitch: pitch as u32,
            wrap,
            texels,
        }
    }

    /// Whether the padding and size fit a `width` x `height` level sampled with `wrap`
    /// (checked by the SIMD paths before their unchecked gathers).
    pub fn fits(&self, width: u32, height: u32, wrap: Wrap) -> bool {
        self.width == width
            && self.height == height
            && self.wrap == wrap
            && self.pitch == width + 1
            && self.texels.len() == self.pitch as usize * (height as usize + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padding_repeats_the_first_column_and_row() {
        // 3x2: texel (i, j) holds 10 j + i in every byte.
        let bytes: Vec<u8> = (0..2u8)
            .flat_map(|j| (0..3u8).flat_map(move |i| [10 * j + i; 4]))
            .collect();
        let t = |v: u8| u32::from_le_bytes([v; 4]);
        let p = PackedRgba8::new(3, 2, &bytes, Wrap::Repeat);
        assert!(p.fits(3, 2, Wrap::Repeat));
        assert_eq!(p.pitch, 4);
        let want = [0, 1, 2, 0, 10, 11, 12, 10, 0, 1, 2, 0].map(t);
        assert_eq!(p.texels, want);
        let c = PackedRgba8::new(3, 2, &bytes, Wrap::Clamp);
        let want = [0, 1, 2, 2, 10, 11, 12, 12, 10, 11, 12, 12].map(t);
        assert_eq!(c.texels, want);
        assert!(!c.fits(3, 2, Wrap::Repeat));
    }
}
