//! Arbitrary bytes as a PNG texture file through `Texture::decode_png`, the path
//! `Texture::load_png` (scene `file = "x.png"` textures) takes with its decode limits.
//! The last byte picks the format, filter and wrap (a PNG ignores bytes after its `IEND`
//! chunk, so real files stay valid seeds); when it is odd and the input lacks the PNG
//! signature, the signature is put in front, so the fuzzer reaches the chunks quickly. Must hold: no panic and no
//! allocation past the limits (libFuzzer's -rss_limit_mb catches one); what decodes is
//! within MAX_TEXTURE_SIDE and MAX_TEXTURE_TEXELS, every texel of every mipmap level is
//! finite (in [0, 1] for `unsigned`), samples are finite, and an `unsigned` or `float`
//! texture's RGBA8 bytes (level 0 times 255) re-encode as a PNG that decodes to the same
//! texels.
#![no_main]

use std::io::Cursor;

use libfuzzer_sys::fuzz_target;
use texshade_pipeline::texture::{
    Filter, Format, Texture, Wrap, MAX_TEXTURE_SIDE, MAX_TEXTURE_TEXELS,
};

const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

fuzz_target!(|data: &[u8]| {
    let Some(&pick) = data.last() else {
        return;
    };
    let bytes = if pick & 1 == 1 && !data.starts_with(SIGNATURE) {
        [SIGNATURE, data].concat()
    } else {
        data.to_vec()
    };
    let format = [
        Format::Unsigned,
        Format::Signed,
        Format::Float,
        Format::Depth,
        Format::Stencil,
    ][(pick >> 1) as usize % 5];
    let filter = [Filter::Nearest, Filter::Bilinear, Filter::Trilinear][(pick >> 4) as usize % 3];
    let wrap = [Wrap::Repeat, Wrap::Clamp][(pick >> 6) as usize % 2];
    let Ok(tex) = Texture::decode_png(&bytes, format, filter, wrap) else {
        return;
    };
    let (w, h) = (tex.width(), tex.height());
    assert!(w >= 1 && h >= 1 && w <= MAX_TEXTURE_SIDE && h <= MAX_TEXTURE_SIDE);
    assert!(u64::from(w) * u64::from(h) <= MAX_TEXTURE_TEXELS);
    for level in &tex.levels {
        assert_eq!(
            level.texels.len(),
            level.width as usize * level.height as usize
        );
        assert!(level.texels.iter().flatten().all(|c| c.is_finite()));
        if format == Format::Unsigned {
            assert!(level
                .texels
                .iter()
                .flatten()
                .all(|c| (0.0..=1.0).contains(c)));
        }
    }
    for coord in [
        [0.5, 0.5, 0.0, 1.0],
        [-3.25, 7.5, 0.0, 1.0],
        [0.1, 0.9, 0.0, 2.0],
    ] {
        for lod in [0.0, 1.5, 40.0] {
            assert!(tex.sample(coord, lod).iter().all(|c| c.is_finite()));
        }
    }
    if matches!(format, Format::Unsigned | Format::Float) {
        // Both store byte / 255 per channel, so level 0 gives the RGBA8 bytes back.
        let rgba: Vec<u8> = tex.levels[0]
            .texels
            .iter()
            .flatten()
            .map(|&c| (c * 255.0).round() as u8)
            .collect();
        let mut png = Vec::new();
        image::write_buffer_with_format(
            &mut Cursor::new(&mut png),
            &rgba,
            w,
            h,
            image::ExtendedColorType::Rgba8,
            image::ImageFormat::Png,
        )
        .expect("RGBA8 encodes");
        let again = Texture::decode_png(&png, format, filter, wrap).expect("re-decodes");
        assert_eq!(
            again.levels, tex.levels,
            "PNG round trip changed the texels"
        );
    }
});
