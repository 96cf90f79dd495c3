//! Texture files beyond one colour PNG: cube maps from six face images or one horizontal
//! cross, and depth maps from grey PNGs of 8 or 16 bits or from PFM float files.
//!
//! # Cube maps
//!
//! Six square faces of one size `n`, in OpenGL's order (+x, -x, +y, -y, +z, -z) and
//! orientation ([`super::layout`]): row 0 of a face's PNG is its `t = 0` row, as
//! `glTexImage2D` reads a face image. A horizontal cross is one image of `4n x 3n`:
//!
//! ```text
//!         +y
//!     -x  +z  +x  -z
//!         -y
//! ```
//!
//! (the top row of the picture first), which puts every face in the orientation above:
//! cut out, each tile is that face's image. The faces are stored as the analytic
//! environment maps are ([`crate::envmap`]: one bordered `(n + 2)`-square face after
//! another, [`Shape::Cube`]), and each border texel is the texel of the adjacent face
//! nearest to the border texel's direction, so bilinear filtering across a face edge
//! reads the neighbouring face (as OpenGL's seamless cube maps do, up to the corner
//! texels, which read one of their two neighbours).
//!
//! # Depth maps
//!
//! A depth texture reads one value per texel: a grey PNG of 8 bits (`byte / 255`, as
//! before) or 16 bits (`value / 65535`), or a PFM float file (`Pf`, one channel, rows
//! bottom first as texshade's row 0 is `v = 0`; every value finite). A colour PNG or a
//! colour PFM is refused: which channel would be depth is a guess.
//!
//! Every file is read through [`crate::file_limit`], the limit taken from its header.

use std::io::Cursor;
use std::path::Path;

use glam::Vec3;

use super::layout::{cube_direction, cube_lookup, CUBE_FACES};
use super::{
    check_size, decode_rgba8, png_limit, Filter, Format, Shape, Texture, TextureError, Wrap,
    MAX_TEXTURE_SIDE, MAX_TEXTURE_TEXELS, PNG_HEADER,
};

/// An RGBA8 image as read from a PNG: row 0 first.
#[derive(Clone, Debug, PartialEq)]
pub struct Rgba8Image {
    pub width: u32,
    pub height: u32,
    pub bytes: Vec<u8>,
}

/// Why a cube map cannot be made from its faces: `face` (0..6, OpenGL's order) names the
/// face at fault, `None` the whole (a cross image).
#[derive(Clone, Debug, PartialEq)]
pub struct CubeError {
    pub face: Option<usize>,
    pub error: TextureError,
}

impl CubeError {
    fn face(face: usize, error: TextureError) -> CubeError {
        CubeError {
            face: Some(face),
            error,
        }
    }

    fn whole(error: TextureError) -> CubeError {
        CubeError { face: None, error }
    }
}

/// The faces' names in OpenGL's order.
pub const FACE_NAMES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];

/// Where each face sits in a horizontal cross, as (column, row) of `n`-square tiles, row
/// 0 at the top of the picture.
const CROSS_TILES: [(u32, u32); 6] = [(2, 1), (0, 1), (1, 0), (1, 2), (1, 1), (3, 1)];

fn read_error(path: &Path, e: impl std::fmt::Display) -> TextureError {
    TextureError::Io(format!("cannot read `{}`: {e}", path.display()))
}

/// `e` with the file it is about named (a decoding error does not name it itself).
pub fn in_file(path: &Path, e: TextureError) -> TextureError {
    match e {
        TextureError::Decode(m) => TextureError::Decode(format!("`{}`: {m}", path.display())),
        e => e,
    }
}

fn limits() -> image::Limits {
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIDE);
    limits.max_image_height = Some(MAX_TEXTURE_SIDE);
    limits.max_alloc = Some(MAX_TEXTURE_TEXELS * 8);
    limits
}

/// Decode PNG bytes within the texture limits (size checked before the pixels are).
fn decode_png(bytes: &[u8]) -> Result<image::DynamicImage, TextureError> {
    let reader = || {
        let mut r = image::ImageReader::with_format(Cursor::new(bytes), image::ImageFormat::Png);
        r.limits(limits());
        r
    };
    let (w, h) = reader()
        .into_dimensions()
        .map_err(|e| TextureError::Decode(e.to_string()))?;
    check_size(w, h)?;
    reader()
        .decode()
        .map_err(|e| TextureError::Decode(e.to_string()))
}

/// A PNG file as RGBA8 (any PNG colour type; 16-bit channels rounded to 8).
pub fn read_rgba8(path: &Path) -> Result<Rgba8Image, TextureError> {
    let bytes = crate::file_limit::read_with_header(path, PNG_HEADER, png_limit)
        .map_err(|e| read_error(path, e))?;
    let img = decode_png(&bytes)
        .map_err(|e| in_file(path, e))?
        .into_rgba8();
    let (width, height) = img.dimensions();
    Ok(Rgba8Image {
        width,
        height,
        bytes: img.into_raw(),
    })
}

/// The filter of a cube map: nearest or bilinear (no mipmaps; trilinear is refused).
fn cube_filter(filter: Filter) -> Result<Filter, TextureError> {
    match filter {
        Filter::Trilinear => Err(TextureError::Decode(
            "a cube map has no mipmaps: its filter is `nearest` or `bilinear`".into(),
        )),
        f => Ok(f),
    }
}

fn cube_format(format: Format) -> Result<Format, TextureError> {
    match format {
        Format::Unsigned | Format::Signed => Ok(format),
        _ => Err(TextureError::Decode(
            "a cube map from image files is `unsigned` or `signed`".into(),
        )),
    }
}

/// A cube map from its six faces (OpenGL's order), each decoded per `format`.
pub fn cube_from_faces(
    faces: &[Rgba8Image; 6],
    format: Format,
    filter: Filter,
) -> Result<Texture, CubeError> {
    let format = cube_format(format).map_err(CubeError::whole)?;
    let filter = cube_filter(filter).map_err(CubeError::whole)?;
    let n = faces[0].width;
    for (k, f) in faces.iter().enumerate() {
        if f.width != f.height {
            return Err(CubeError::face(
                k,
                TextureError::Decode(format!(
                    "face {} is {}x{}: cube faces are square",
                    FACE_NAMES[k], f.width, f.height
                )),
            ));
        }
        if f.width != n {
            return Err(CubeError::face(
                k,
                TextureError::Decode(format!(
                    "face {} is {}x{}, face {} is {n}x{n}: the six faces have one size",
                    FACE_NAMES[k], f.width, f.height, FACE_NAMES[0]
                )),
            ));
        }
        if f.bytes.len() != 4 * n as usize * n as usize {
            return Err(CubeError::face(
                k,
                TextureError::Decode(format!(
                    "face {} holds {} bytes for {n}x{n} RGBA8 texels",
                    FACE_NAMES[k],
                    f.bytes.len()
                )),
            ));
        }
    }
    // Saturated sizes are refused by the size check.
    let side = n.saturating_add(2);
    let height = side.saturating_mul(CUBE_FACES);
    check_size(side, height).map_err(CubeError::whole)?;
    let texel = |face: usize, i: u32, j: u32| -> [f32; 4] {
        let at = 4 * (j as usize * n as usize + i as usize);
        faces[face]
            .bytes
            .get(at..at + 4)
            .map_or([0.0; 4], |p| decode_rgba8(p, format))
    };
    let nf = n as f64;
    let last = n - 1;
    let mut texels = Vec::with_capacity(side as usize * height as usize);
    for face in 0..CUBE_FACES {
        for j in 0..side {
            for i in 0..side {
                let inside = (1..=n).contains(&i) && (1..=n).contains(&j);
                if inside {
                    texels.push(texel(face as usize, i - 1, j - 1));
                    continue;
                }
                // A border texel: the adjacent face's texel nearest its direction.
                let s = (i as f64 - 0.5) / nf;
                let t = (j as f64 - 0.5) / nf;
                let d = cube_direction(face, s, t).as_vec3();
                let (g, s, t) = cube_lookup(Vec3::new(d.x, d.y, d.z));
                let at = |c: f32| ((c * n as f32) as u32).min(last);
                texels.push(texel(g as usize, at(s), at(t)));
            }
        }
    }
    let mut tex = Texture::new(side, height, texels, format, filter, Wrap::Clamp)
        .map_err(CubeError::whole)?;
    tex.shape = Shape::Cube;
    Ok(tex)
}

/// The six faces cut out of a horizontal cross image (see the module docs). Row 0 of
/// `cross` is the top of the picture (a PNG's first row).
pub fn faces_of_cross(cross: &Rgba8Image) -> Result<[Rgba8Image; 6], TextureError> {
    let (w, h) = (cross.width, cross.height);
    let n = w / 4;
    if n == 0 || w != 4 * n || h != 3 * n {
        return Err(TextureError::Decode(format!(
            "the cross is {w}x{h}: a horizontal cross of n x n faces is 4n x 3n"
        )));
    }
    if cross.bytes.len() != 4 * w as usize * h as usize {
        return Err(TextureError::Decode(format!(
            "the cross holds {} bytes for {w}x{h} RGBA8 texels",
            cross.bytes.len()
        )));
    }
    Ok(CROSS_TILES.map(|(col, row)| {
        let mut bytes = Vec::with_capacity(4 * n as usize * n as usize);
        for j in 0..n {
            let y = (row * n + j) as usize;
            let x = (col * n) as usize;
            let start = 4 * (y * w as usize + x);
            bytes.extend_from_slice(&cross.bytes[start..start + 4 * n as usize]);
        }
        Rgba8Image {
            width: n,
            height: n,
            bytes,
        }
    }))
}

/// Bytes of a depth file's header read before its limit is known (a PNG needs
/// [`PNG_HEADER`]; a PFM header is three short lines).
const DEPTH_HEADER: usize = 64;

/// A PFM header: channels (1 for `Pf`, 3 for `PF`), width, height, little-endian, and
/// where the data starts.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PfmHeader {
    channels: u32,
    width: u32,
    height: u32,
    little_endian: bool,
    data: usize,
}

/// Parse the header of a PFM file: `Pf` or `PF`, width, height and scale (its sign the
/// byte order: negative little-endian) separated by whitespace, one whitespace byte, then
/// the data.
fn pfm_header(bytes: &[u8]) -> Result<PfmHeader, String> {
    let channels = match bytes.get(..2) {
        Some(b"Pf") => 1,
        Some(b"PF") => 3,
        _ => return Err("not a PFM file (no `Pf` or `PF` signature)".into()),
    };
    let mut at = 2;
    let mut token = || -> Result<&str, String> {
        while bytes.get(at).is_some_and(u8::is_ascii_whitespace) {
            at += 1;
        }
        let start = at;
        while bytes.get(at).is_some_and(|b| !b.is_ascii_whitespace()) {
            at += 1;
        }
        if at == start || at >= bytes.len() {
            return Err(format!(
                "the PFM header (width, height, scale) does not end within its first {DEPTH_HEADER} bytes"
            ));
        }
        std::str::from_utf8(&bytes[start..at]).map_err(|_| "the PFM header is not text".into())
    };
    let dim = |s: &str, what: &str| {
        s.parse::<u32>()
            .map_err(|_| format!("the PFM {what} `{s}` is not a whole number"))
    };
    let width = dim(token()?, "width")?;
    let height = dim(token()?, "height")?;
    let scale_text = token()?;
    let scale: f32 = scale_text
        .parse()
        .map_err(|_| format!("the PFM scale `{scale_text}` is not a number"))?;
    if !(scale.is_finite() && scale != 0.0) {
        return Err(format!(
            "the PFM scale is {scale}: a non-zero number whose sign is the byte order"
        ));
    }
    // One whitespace byte ends the header.
    Ok(PfmHeader {
        channels,
        width,
        height,
        little_endian: scale < 0.0,
        data: at + 1,
    })
}

/// The most bytes a depth file with this header may have: a PNG's as for any texture, a
/// PFM's exactly its header and data.
fn depth_limit(header: &[u8]) -> Result<u64, String> {
    if header.starts_with(b"\x89PNG") {
        return png_limit(header);
    }
    let h = pfm_header(header)?;
    let texels = h.width as u64 * h.height as u64;
    if texels == 0 || texels > MAX_TEXTURE_TEXELS {
        return Err(format!(
            "the PFM is {}x{}: a texture has 1 to {MAX_TEXTURE_TEXELS} texels",
            h.width, h.height
        ));
    }
    Ok(h.data as u64 + texels * 4 * h.channels as u64)
}

/// Load a depth texture from a grey PNG (8 or 16 bits) or a one-channel PFM file.
pub fn load_depth(path: &Path, filter: Filter, wrap: Wrap) -> Result<Texture, TextureError> {
    let bytes = crate::file_limit::read_with_header(path, DEPTH_HEADER, depth_limit)
        .map_err(|e| read_error(path, e))?;
    decode_depth(&bytes, filter, wrap).map_err(|e| in_file(path, e))
}

/// [`load_depth`] of the file's bytes.
pub fn decode_depth(bytes: &[u8], filter: Filter, wrap: Wrap) -> Result<Texture, TextureError> {
    let (width, height, depths) = if bytes.starts_with(b"\x89PNG") {
        depth_png(bytes)?
    } else {
        depth_pfm(bytes)?
    };
    let texels = depths.into_iter().map(|d| [d, 0.0, 0.0, 1.0]).collect();
    Texture::new(width, height, texels, Format::Depth, filter, wrap)
}

fn depth_png(bytes: &[u8]) -> Result<(u32, u32, Vec<f32>), TextureError> {
    let img = decode_png(bytes)?;
    let (w, h) = (img.width(), img.height());
    let depths = match img {
        image::DynamicImage::ImageLuma8(g) => {
            g.into_raw().into_iter().map(|b| b as f32 / 255.0).collect()
        }
        image::DynamicImage::ImageLuma16(g) => g
            .into_raw()
            .into_iter()
            .map(|v| v as f32 / 65535.0)
            .collect(),
        other => {
            return Err(TextureError::Decode(format!(
                "the PNG is {:?}, a colour image: a depth texture is a grey PNG of 8 or 16 bits (or a `Pf` PFM float file)",
                other.color()
            )))
        }
    };
    Ok((w, h, depths))
}

fn depth_pfm(bytes: &[u8]) -> Result<(u32, u32, Vec<f32>), TextureError> {
    let h = pfm_header(bytes).map_err(TextureError::Decode)?;
    if h.channels != 1 {
        return Err(TextureError::Decode(
            "the PFM is `PF`, three channels: a depth texture is a grey `Pf` PFM (or a grey PNG)"
                .into(),
        ));
    }
    check_size(h.width, h.height)?;
    let n = h.width as usize * h.height as usize;
    let data = bytes.get(h.data..).unwrap_or(&[]);
    if data.len() != 4 * n {
        return Err(TextureError::Decode(format!(
            "the PFM data is {} bytes, {} for {}x{} floats",
            data.len(),
            4 * n,
            h.width,
            h.height
        )));
    }
    let mut depths = Vec::with_capacity(n);
    for (k, c) in data.chunks_exact(4).enumerate() {
        let b = [c[0], c[1], c[2], c[3]];
        let d = if h.little_endian {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        };
        if !d.is_finite() {
            let (i, j) = (k % h.width as usize, k / h.width as usize);
            return Err(TextureError::Decode(format!(
                "the PFM's texel ({i}, {j}) is {d}: depths are finite"
            )));
        }
        depths.push(d);
    }
    Ok((h.width, h.height, depths))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(n: u32, c: [u8; 4]) -> Rgba8Image {
        Rgba8Image {
            width: n,
            height: n,
            bytes: c.repeat(n as usize * n as usize),
        }
    }

    fn face_colours() -> [[u8; 4]; 6] {
        [
            [255, 0, 0, 255],
            [0, 255, 0, 255],
            [0, 0, 255, 255],
            [255, 255, 0, 255],
            [0, 255, 255, 255],
            [255, 0, 255, 255],
        ]
    }

    fn unorm(c: [u8; 4]) -> [f32; 4] {
        c.map(|b| b as f32 / 255.0)
    }

    #[test]
    fn each_axis_reads_its_face() {
        let cols = face_colours();
        let faces = cols.map(|c| solid(4, c));
        let tex = cube_from_faces(&faces, Format::Unsigned, Filter::Bilinear).unwrap();
        assert_eq!(tex.shape, Shape::Cube);
        let axes = [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        for (k, a) in axes.iter().enumerate() {
            let got = tex.sample([a[0], a[1], a[2], 1.0], 0.0);
            assert_eq!(got, unorm(cols[k]), "face {}", FACE_NAMES[k]);
        }
    }

    #[test]
    fn across_an_edge_the_filter_reads_the_neighbouring_face() {
        // Just past +z's right edge (x = z) is +x: a direction a little towards +z from
        // the edge blends only the two faces' colours.
        let cols = face_colours();
        let faces = cols.map(|c| solid(8, c));
        let tex = cube_from_faces(&faces, Format::Unsigned, Filter::Bilinear).unwrap();
        let got = tex.sample([0.99, 0.1, 1.0, 1.0], 0.0);
        let (px, pz) = (unorm(cols[0]), unorm(cols[4]));
        for c in 0..4 {
            let (lo, hi) = (px[c].min(pz[c]), px[c].max(pz[c]));
            assert!((lo..=hi).contains(&got[c]), "channel {c}: {got:?}");
        }
        // Both faces contribute (a clamped border would give +z alone).
        assert!(got[0] > 0.0 && got[2] > 0.0, "{got:?}");
    }

    #[test]
    fn a_cross_is_its_six_faces() {
        // Every texel of the cross distinct, so a misplaced tile shows.
        let n = 3u32;
        let (w, h) = (4 * n, 3 * n);
        let bytes: Vec<u8> = (0..w * h)
            .flat_map(|k| [(k % 251) as u8, (k / 251) as u8, 7, 255])
            .collect();
        let cross = Rgba8Image {
            width: w,
            height: h,
            bytes,
        };
        let faces = faces_of_cross(&cross).unwrap();
        // +z is the tile at column 1, row 1: its texel (0, 0) is the cross's (3, 3).
        let k = 3 * w + 3;
        assert_eq!(
            &faces[4].bytes[..4],
            &[(k % 251) as u8, (k / 251) as u8, 7, 255]
        );
        // -y is the tile at column 1, row 2; its last texel is the cross's (5, 8).
        let k = 8 * w + 5;
        let last = faces[3].bytes.len() - 4;
        assert_eq!(
            &faces[3].bytes[last..],
            &[(k % 251) as u8, (k / 251) as u8, 7, 255]
        );
        let a = cube_from_faces(&faces, Format::Unsigned, Filter::Nearest).unwrap();
        assert_eq!(a.width(), n + 2);
        assert_eq!(a.height(), 6 * (n + 2));
    }

    #[test]
    fn bad_faces_are_errors_naming_the_face() {
        let mut faces = face_colours().map(|c| solid(4, c));
        faces[3] = solid(2, [0; 4]);
        let e = cube_from_faces(&faces, Format::Unsigned, Filter::Bilinear).unwrap_err();
        assert_eq!(e.face, Some(3));
        assert!(e.error.to_string().contains("one size"), "{}", e.error);
        faces[3] = Rgba8Image {
            width: 4,
            height: 2,
            bytes: vec![0; 32],
        };
        let e = cube_from_faces(&faces, Format::Unsigned, Filter::Bilinear).unwrap_err();
        assert_eq!(e.face, Some(3));
        assert!(e.error.to_string().contains("square"), "{}", e.error);
        let good = face_colours().map(|c| solid(4, c));
        let e = cube_from_faces(&good, Format::Unsigned, Filter::Trilinear).unwrap_err();
        assert!(e.error.to_string().contains("mipmaps"), "{}", e.error);
        let e = cube_from_faces(&good, Format::Depth, Filter::Bilinear).unwrap_err();
        assert_eq!(e.face, None);
        let bad = Rgba8Image {
            width: 8,
            height: 8,
            bytes: vec![0; 256],
        };
        assert!(faces_of_cross(&bad)
            .unwrap_err()
            .to_string()
            .contains("4n x 3n"));
    }

    fn png(img: image::DynamicImage) -> Vec<u8> {
        let mut out = Vec::new();
        img.write_to(&mut Cursor::new(&mut out), image::ImageFormat::Png)
            .unwrap();
        out
    }

    #[test]
    fn sixteen_bit_grey_pngs_keep_their_depth() {
        let g =
            image::ImageBuffer::<image::Luma<u16>, _>::from_raw(2, 1, vec![1u16, 65535]).unwrap();
        let tex = decode_depth(
            &png(image::DynamicImage::ImageLuma16(g)),
            Filter::Nearest,
            Wrap::Clamp,
        )
        .unwrap();
        assert_eq!(tex.format, Format::Depth);
        assert_eq!(tex.levels[0].texels[0], [1.0 / 65535.0, 0.0, 0.0, 1.0]);
        assert_eq!(tex.sample_depth([0.75, 0.5, 0.0, 1.0]), 1.0);
        let g = image::GrayImage::from_raw(1, 1, vec![51]).unwrap();
        let tex = decode_depth(
            &png(image::DynamicImage::ImageLuma8(g)),
            Filter::Nearest,
            Wrap::Clamp,
        )
        .unwrap();
        assert_eq!(tex.levels[0].texels[0][0], 0.2);
    }

    #[test]
    fn a_colour_png_is_no_depth() {
        let c = image::RgbaImage::from_raw(1, 1, vec![1, 2, 3, 4]).unwrap();
        let e = decode_depth(
            &png(image::DynamicImage::ImageRgba8(c)),
            Filter::Nearest,
            Wrap::Clamp,
        )
        .unwrap_err();
        assert!(e.to_string().contains("colour image"), "{e}");
    }

    fn pfm(sig: &str, w: u32, h: u32, le: bool, values: &[f32]) -> Vec<u8> {
        let mut out = format!("{sig}\n{w} {h}\n{}\n", if le { "-1.0" } else { "1.0" }).into_bytes();
        for v in values {
            out.extend(if le { v.to_le_bytes() } else { v.to_be_bytes() });
        }
        out
    }

    #[test]
    fn pfm_files_are_float_depths_bottom_row_first() {
        for le in [true, false] {
            let bytes = pfm("Pf", 2, 2, le, &[0.125, 0.25, 0.5, 0.75]);
            let tex = decode_depth(&bytes, Filter::Nearest, Wrap::Border).unwrap();
            assert_eq!(tex.wrap, Wrap::Border);
            // Row 0 (v = 0) is the file's first row.
            assert_eq!(tex.sample_depth([0.25, 0.25, 0.0, 1.0]), 0.125);
            assert_eq!(tex.sample_depth([0.75, 0.75, 0.0, 1.0]), 0.75);
            assert_eq!(tex.sample_depth([1.5, 0.5, 0.0, 1.0]), f32::INFINITY);
        }
        assert_eq!(depth_limit(&pfm("Pf", 2, 3, true, &[])), Ok(12 + 24));
    }

    #[test]
    fn bad_pfm_files_are_errors() {
        let cases: [(Vec<u8>, &str); 6] = [
            (pfm("PF", 1, 1, true, &[0.0, 0.0, 0.0]), "three channels"),
            (pfm("Pf", 2, 1, true, &[0.5]), "data is 4 bytes"),
            (pfm("Pf", 1, 1, true, &[f32::NAN]), "finite"),
            (b"Pf\nx 1\n-1\n0000".to_vec(), "not a whole number"),
            (b"Pf\n1 1\n0\n0000".to_vec(), "non-zero"),
            (b"P6\n1 1\n255\n000".to_vec(), "not a PFM"),
        ];
        for (bytes, want) in cases {
            let e = decode_depth(&bytes, Filter::Nearest, Wrap::Clamp).unwrap_err();
            assert!(e.to_string().contains(want), "{want}: {e}");
        }
        assert!(depth_limit(&pfm("Pf", 0, 4, true, &[])).is_err());
        assert!(depth_limit(b"Pf 1 1").unwrap_err().contains("does not end"));
    }

    #[test]
    fn a_long_depth_file_is_refused_at_its_limit() {
        let dir = std::env::temp_dir().join(format!("texshade-depth-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("d.pfm");
        let mut bytes = pfm("Pf", 1, 1, true, &[0.5]);
        bytes.push(0);
        std::fs::write(&path, &bytes).unwrap();
        let e = load_depth(&path, Filter::Nearest, Wrap::Clamp).unwrap_err();
        assert!(
            e.to_string().contains("d.pfm") && e.to_string().contains("limit"),
            "{e}"
        );
        bytes.pop();
        std::fs::write(&path, &bytes).unwrap();
        assert!(load_depth(&path, Filter::Nearest, Wrap::Clamp).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
