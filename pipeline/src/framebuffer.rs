//! Framebuffers: RGBA8 (what PNG files hold) and an optional f32 copy for accuracy work.
//!
//! Rows are stored in OpenGL window order: row 0 is the bottom of the picture (y = 0).
//! [`Framebuffer::write_png`] flips them so that the file's first row is the top.
//! Colours are quantised as OpenGL does for a UNORM8 target: `round(c * 255)` of the
//! fragment colour, which the shader has already clamped to [0, 1].

use std::fmt;
use std::io::Write;
use std::path::Path;

#[derive(Clone, Debug, PartialEq, Default)]
pub struct Framebuffer {
    pub width: u32,
    pub height: u32,
    /// RGBA8, row 0 = bottom.
    pub rgba8: Vec<[u8; 4]>,
    /// The unquantised fragment colours, when asked for.
    pub rgba32f: Option<Vec<[f32; 4]>>,
}

#[derive(Debug)]
pub struct WriteError(pub String);

impl fmt::Display for WriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for WriteError {}

/// `round(c * 255)` with NaN as 0, as a UNORM8 store.
#[inline]
pub fn quantise(c: f32) -> u8 {
    // Round half away from zero, as `f32::round`, in float and integer operations only
    // (so loops of it vectorise): `max` maps NaN to 0, `x` is in [0, 255], the magic
    // addition rounds it to the nearest integer (ties to even) held in the low mantissa
    // bits, and the exact difference `x - r` moves a tie that went down up by one.
    const MAGIC: f32 = 12_582_912.0; // 1.5 * 2^23
    #[allow(clippy::manual_clamp)] // `clamp` keeps NaN; this maps it to 0
    let x = c.max(0.0).min(1.0) * 255.0;
    let m = x + MAGIC;
    let r = m - MAGIC;
    let i = (m.to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
    (i + i32::from(x - r >= 0.5)) as u8
}

/// [`quantise`] of each component.
#[inline]
pub fn quantise4(c: [f32; 4]) -> [u8; 4] {
    [
        quantise(c[0]),
        quantise(c[1]),
        quantise(c[2]),
        quantise(c[3]),
    ]
}

/// [`quantise4`] of every colour of `src` into `dst` (as many as the shorter holds).
/// Written over the flat components so that it vectorises; the rasteriser inlines it into
/// its per-instruction-set copies of the band loop.
#[inline(always)]
pub fn quantise_into(src: &[[f32; 4]], dst: &mut [[u8; 4]]) {
    let n = src.len().min(dst.len());
    let (src, dst) = (src[..n].as_flattened(), dst[..n].as_flattened_mut());
    for (d, &c) in dst.iter_mut().zip(src) {
        *d = quantise(c);
    }
}

impl Framebuffer {
    pub fn new(width: u32, height: u32, clear: [f32; 4], keep_f32: bool) -> Framebuffer {
        let n = width as usize * height as usize;
        Framebuffer {
            width,
            height,
            rgba8: vec![clear.map(quantise); n],
            rgba32f: keep_f32.then(|| vec![clear; n]),
        }
    }

    /// Make this a `width` x `height` framebuffer (with the f32 copy when `keep_f32`) for a
    /// renderer that writes every pixel, keeping its memory when it holds enough: the
    /// pixels are then stale until drawn over. Only a buffer too small is allocated
    /// afresh, zeroed (fresh pages cost nothing until touched). A frame drawn into a new
    /// buffer each time paid the kernel's zeroing of its pages on first write, 4-18 % of
    /// peer-fig2's frame (docs/perf.md, "The frame's memory kept").
    pub fn reshape(&mut self, width: u32, height: u32, keep_f32: bool) {
        let n = width as usize * height as usize;
        self.width = width;
        self.height = height;
        if self.rgba8.len() >= n {
            self.rgba8.truncate(n);
        } else {
            self.rgba8 = vec![[0; 4]; n];
        }
        match &mut self.rgba32f {
            Some(f) if keep_f32 && f.len() >= n => f.truncate(n),
            f if keep_f32 => *f = Some(vec![[0.0; 4]; n]),
            f => *f = None,
        }
    }

    /// Pixel (x, y), y up from the bottom row.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        self.rgba8[(y * self.width + x) as usize]
    }

    /// The RGBA8 bytes with the top row first, as image files hold them.
    pub fn top_down_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.rgba8.len() * 4);
        for row in self.rgba8.chunks(self.width.max(1) as usize).rev() {
            for p in row {
                out.extend_from_slice(p);
            }
        }
        out
    }

    /// Encode as PNG bytes.
    pub fn encode_png(&self) -> Result<Vec<u8>, WriteError> {
        let mut buf = Vec::new();
        let encoder = image::codecs::png::PngEncoder::new(&mut buf);
        image::ImageEncoder::write_image(
            encoder,
            &self.top_down_bytes(),
            self.width,
            self.height,
            image::ExtendedColorType::Rgba8,
        )
        .map_err(|e| WriteError(format!("cannot encode PNG: {e}")))?;
        Ok(buf)
    }

    /// Write a PNG through a temporary file in the same directory and a rename, so that
    /// on any error nothing half-written is left at `path`.
    pub fn write_png(&self, path: &Path) -> Result<(), WriteError> {
        let bytes = self.encode_png()?;
        write_atomically(path, &bytes)
    }
}

/// Write `bytes` to `path` via `path`'s directory: a temporary sibling, fsync, rename.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let shown = path.display();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| WriteError(format!("`{shown}` names no file")))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        WriteError(format!("cannot write `{shown}`: {e}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantise_is_round_half_away() {
        let mut c = -0.01f32;
        while c < 1.01 {
            for x in [
                c,
                f32::from_bits(c.to_bits() + 1),
                f32::from_bits(c.to_bits() - 1),
            ] {
                let want = (x.clamp(0.0, 1.0) * 255.0).round() as u8;
                assert_eq!(quantise(x), want, "{x}");
            }
            c += 1.0 / 4096.0;
        }
        for k in 0..=255u32 {
            let x = (k as f32 + 0.5) / 255.0;
            assert_eq!(
                quantise(x),
                (x.clamp(0.0, 1.0) * 255.0).round() as u8,
                "{x}"
            );
        }
    }

    #[test]
    fn quantise_into_is_quantise4_per_colour() {
        // Every kind of value the scalar form handles: ties, near-ties, out of range,
        // NaN and infinities; lengths around the vector widths.
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let special = [
            f32::NAN,
            f32::INFINITY,
            -f32::INFINITY,
            -0.0,
            1.0,
            0.5 / 255.0,
        ];
        for len in [0usize, 1, 3, 4, 7, 8, 15, 16, 17, 33, 64, 131] {
            let src: Vec<[f32; 4]> = (0..len)
                .map(|_| {
                    std::array::from_fn(|_| {
                        let r = next();
                        match r % 4 {
                            0 => special[(r >> 8) as usize % special.len()],
                            1 => ((r >> 8) % 256) as f32 / 255.0 + 0.5 / 255.0,
                            _ => (r >> 40) as f32 / (1u64 << 24) as f32 * 1.2 - 0.1,
                        }
                    })
                })
                .collect();
            let mut dst = vec![[7u8; 4]; len];
            quantise_into(&src, &mut dst);
            let want: Vec<[u8; 4]> = src.iter().map(|&c| quantise4(c)).collect();
            assert_eq!(dst, want, "length {len}");
        }
    }

    #[test]
    fn quantise_rounds_and_maps_nan() {
        assert_eq!(quantise(0.0), 0);
        assert_eq!(quantise(1.0), 255);
        assert_eq!(quantise(0.5), 128);
        assert_eq!(quantise(f32::NAN), 0);
        assert_eq!(quantise(2.0), 255);
    }

    #[test]
    fn png_rows_are_flipped_to_top_first() {
        let mut fb = Framebuffer::new(1, 2, [0.0; 4], false);
        fb.rgba8[0] = [255, 0, 0, 255]; // bottom
        assert_eq!(fb.top_down_bytes(), vec![0, 0, 0, 0, 255, 0, 0, 255]);
    }

    #[test]
    fn failed_write_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("texshade-fb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fb = Framebuffer::new(2, 2, [1.0; 4], false);
        // A directory in the way of the rename: the write fails, no temp file remains.
        let target = dir.join("blocked.png");
        std::fs::create_dir_all(target.join("x")).unwrap();
        assert!(fb.write_png(&target).is_err());
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1);
        let ok = dir.join("ok.png");
        fb.write_png(&ok).unwrap();
        assert!(ok.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
