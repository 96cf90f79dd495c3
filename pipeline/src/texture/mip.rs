//! Channel planes of a trilinear texture's upper mip levels, for the trilinear kernel's
//! plane window (`texture::kernel`; AVX-512: two 16-float loads and `vpermt2ps`, AVX2:
//! one or two 8-float loads and `vpermps`, `texture::avx2`).
//!
//! Levels above 0 hold f32 texels (2x2 box means, [`super::Level`]); a bilinear lookup of
//! one gathered them as two 64-bit halves per texel, sixteen 8-lane gathers per level and
//! group of 16 lanes, and those gathers were most of the peer mip case's kernel. Here
//! every such level is kept a second time as four planes, one per channel, row `j` at
//! `j * width`, each followed by [`SLACK`] zeros: sixteen lanes whose footprints share two
//! rows and lie within 32 columns (neighbouring fragments at up to ~2x minification of
//! the level they read) load two vectors per row and channel and permute, with no gather.
//! The planes are copies of the texels, so the values read are the same bits.
//!
//! Why not fewer bits: a level-1 texel is `(((a + b) + c) + d) / 4` of four `byte / 255`
//! f32s, which is not a function of the bytes' sum (in 2e7 random quadruples, 937 of the
//! 1006 sums seen had more than one mean), so no integer storage reproduces
//! [`super::Texture::sample`]'s values; see `docs/perf.md`, "The level of detail and the
//! trilinear kernel".

/// Zeros after each plane: a 32-float window starting at any texel stays inside.
pub const SLACK: usize = 32;

/// The planes of one level.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelPlanes {
    pub width: u32,
    pub height: u32,
    /// Channel `c` of texel `(i, j)` at `c * stride() + j * width + i`.
    pub data: Vec<f32>,
}

impl LevelPlanes {
    /// The planes of `texels` (`width * height` of them, row 0 first).
    pub fn new(width: u32, height: u32, texels: &[[f32; 4]]) -> LevelPlanes {
        let n = width as usize * height as usize;
        let stride = n + SLACK;
        let mut data = vec![0.0f32; 4 * stride];
        for (k, t) in texels.iter().take(n).enumerate() {
            for (c, v) in t.iter().enumerate() {
                data[c * stride + k] = *v;
            }
        }
        LevelPlanes {
            width,
            height,
            data,
        }
    }

    /// Floats from one channel's plane to the next.
    pub fn stride(&self) -> usize {
        self.width as usize * self.height as usize + SLACK
    }

    /// Whether these are planes of a `width x height` level, laid out as [`Self::new`]
    /// makes them (public fields can be edited: the kernels check before reading).
    pub fn fits(&self, width: u32, height: u32) -> bool {
        self.width == width && self.height == height && self.data.len() == 4 * self.stride()
    }
}

/// [`LevelPlanes`] of levels `1..` of a trilinear texture: `levels[k - 1]` is level `k`'s.
/// Invariant (kept by [`super::Texture::new`]; whoever edits a level's texels must reset
/// [`super::Texture::planes`]): the planes hold the texels' values. A changed size is
/// detected.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MipPlanes {
    pub levels: Vec<LevelPlanes>,
}

impl MipPlanes {
    /// The planes of every level above 0 of `levels`.
    pub fn new(levels: &[super::Level]) -> MipPlanes {
        MipPlanes {
            levels: levels
                .iter()
                .skip(1)
                .map(|l| LevelPlanes::new(l.width, l.height, &l.texels))
                .collect(),
        }
    }

    /// Level `index`'s planes if they fit a `width x height` level.
    pub fn level(&self, index: usize, width: u32, height: u32) -> Option<&LevelPlanes> {
        let p = self.levels.get(index.checked_sub(1)?)?;
        p.fits(width, height).then_some(p)
    }
}

#[cfg(test)]
mod tests {
    use crate::texture::{Filter, Format, Texture, Wrap};

    #[test]
    fn planes_hold_every_upper_level_texel() {
        let bytes: Vec<u8> = (0..37u32 * 20 * 4).map(|k| (k * 97 % 251) as u8).collect();
        let tx = Texture::from_rgba8(
            37,
            20,
            &bytes,
            Format::Unsigned,
            Filter::Trilinear,
            Wrap::Repeat,
        )
        .unwrap();
        let planes = tx.planes.as_ref().unwrap();
        assert_eq!(planes.levels.len(), tx.levels.len() - 1);
        assert!(planes.level(0, 37, 20).is_none());
        for (k, l) in tx.levels.iter().enumerate().skip(1) {
            let p = planes.level(k, l.width, l.height).unwrap();
            assert!(planes.level(k, l.width + 1, l.height).is_none());
            for (n, t) in l.texels.iter().enumerate() {
                for (c, v) in t.iter().enumerate() {
                    assert_eq!(p.data[c * p.stride() + n].to_bits(), v.to_bits());
                }
            }
        }
        // Bilinear and nearest textures have one level and no planes.
        let flat = Texture::from_rgba8(
            37,
            20,
            &bytes,
            Format::Unsigned,
            Filter::Bilinear,
            Wrap::Repeat,
        )
        .unwrap();
        assert!(flat.planes.is_none());
    }
}
