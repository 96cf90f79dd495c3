//! The unorm8 sampler against its scalar reference (every kernel, bit for bit) and against
//! the exact sampler (within the stated bound).

use super::*;
use crate::texture::{Filter, Format, Texture, Wrap};

fn rng(seed: u64) -> impl FnMut() -> u64 {
    let mut state = seed | 1;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    }
}

fn texture(w: u32, h: u32, format: Format, filter: Filter, wrap: Wrap, seed: u64) -> Texture {
    let mut next = rng(seed);
    let bytes: Vec<u8> = (0..w * h * 4).map(|_| next() as u8).collect();
    Texture::from_rgba8(w, h, &bytes, format, filter, wrap).unwrap()
}

const SPECIALS: [f32; 14] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5 / 256.0,
    1.0 - f32::EPSILON,
    63.99,
    1e30,
    -3e38,
    16_384.0 / 8.0,
    -70_000.0 / 256.0,
];

/// Coordinates of a sweep: random in [-1.5, 2.5], every texel edge and centre of a side
/// of `side` texels (and just beside them), and specials, with q 1, random or special.
#[allow(clippy::needless_range_loop)]
fn coords<const N: usize>(next: &mut impl FnMut() -> u64, side: u32, case: usize) -> [[f32; N]; 4] {
    let mut c = [[0.0f32; N]; 4];
    for i in 0..N {
        for k in [0, 1, 3] {
            let r = next();
            let unit = (r >> 16) as u32 as f32 / u32::MAX as f32;
            c[k][i] = match (r % 8, k) {
                (0, 3) => SPECIALS[(r >> 8) as usize % SPECIALS.len()],
                (1..=4, 3) => 1.0,
                (_, 3) => 0.25 + unit * 2.0,
                (0, _) if case.is_multiple_of(2) => SPECIALS[(r >> 8) as usize % SPECIALS.len()],
                (1 | 2, _) => {
                    // A texel edge or centre, or one ulp beside it.
                    let e = ((r >> 8) % (2 * side as u64 + 5)) as f32 * 0.5 - 1.0;
                    let x = e / side as f32;
                    match (r >> 40) % 3 {
                        0 => x,
                        1 => f32::from_bits(x.to_bits().wrapping_add(1)),
                        _ => f32::from_bits(x.to_bits().wrapping_sub(1)),
                    }
                }
                _ => unit * 4.0 - 1.5,
            };
        }
    }
    c
}

#[test]
#[allow(clippy::needless_range_loop)]
fn every_kernel_is_the_scalar_reference_bit_for_bit() {
    let mut next = rng(0x5eed);
    const N: usize = 128;
    let sizes = [
        (16, 16),
        (1, 1),
        (5, 3),
        (256, 2),
        (3, 64),
        (300, 200),
        (8, 1),
    ];
    for (case, &(w, h)) in sizes.iter().cycle().take(42).enumerate() {
        let format = if case % 3 == 2 {
            Format::Signed
        } else {
            Format::Unsigned
        };
        let wrap = [Wrap::Repeat, Wrap::Clamp][case % 2];
        let filter = [Filter::Bilinear, Filter::Trilinear][(case / 2) % 2];
        let tex = texture(w, h, format, filter, wrap, case as u64 + 1);
        let u8t = Unorm8Texture::new(&tex).expect("an 8-bit texture");
        let c = coords::<N>(&mut next, w.max(h), case);
        let lod: Vec<f32> = (0..N)
            .map(|_| (next() % 1000) as f32 / 100.0 - 2.0)
            .collect();
        for kernel in Kernel::available() {
            for n in [N, 61, 16, 7, 0] {
                let mut out = [[7.0f32; N]; 4];
                let mut q = [[7i16; N]; 4];
                u8t.sample_lanes_on(kernel, c.each_ref(), n, Some(&lod), &mut out);
                u8t.sample_lanes_q_on(kernel, c.each_ref(), n, Some(&lod), &mut q);
                for i in 0..N {
                    let coord = [c[0][i], c[1][i], c[2][i], c[3][i]];
                    let (want, want_q) = if i < n {
                        (u8t.sample(coord, lod[i]), u8t.sample_q(coord, lod[i]))
                    } else {
                        ([7.0; 4], [7; 4])
                    };
                    for ch in 0..4 {
                        let what = format!(
                            "{w}x{h} {format:?} {filter:?} {wrap:?} {kernel:?} n {n} lane {i} {coord:?}"
                        );
                        assert_eq!(out[ch][i].to_bits(), want[ch].to_bits(), "{what}");
                        assert_eq!(q[ch][i], want_q[ch], "{what}");
                    }
                }
            }
        }
    }
}

/// Trilinear batches whose lanes all read the same two levels (the vector path of
/// `trilinear_words`: each level by the position and blend passes) give the scalar
/// reference's bits on every kernel: every level floor (the top one, clamped past it, below
/// 0, NaN), per-lane fractions, power-of-two and other sizes (their lower levels), both
/// wraps and formats, full and partial batches.
#[test]
#[allow(clippy::needless_range_loop)]
fn uniform_level_trilinear_is_the_scalar_reference() {
    let mut next = rng(0x7e1);
    const N: usize = 128;
    for (case, &(w, h)) in [(64, 64), (300, 200), (16, 4), (5, 3)].iter().enumerate() {
        for (variant, wrap) in [Wrap::Repeat, Wrap::Clamp].into_iter().enumerate() {
            let format = [Format::Unsigned, Format::Signed][(case + variant) % 2];
            let tex = texture(w, h, format, Filter::Trilinear, wrap, 40 + case as u64);
            let u8t = Unorm8Texture::new(&tex).expect("an 8-bit texture");
            let top = u8t.levels.len() - 1;
            assert!(top > 0, "{w}x{h} has mip levels");
            let c = coords::<N>(&mut next, w.max(h), case + variant);
            let floors = (0..=top as i32 + 1)
                .map(|l| l as f32)
                .chain([-3.0, f32::NAN]);
            for floor in floors {
                let lod: Vec<f32> = (0..N)
                    .map(|i| match i % 5 {
                        0 => floor,
                        _ => floor + (next() % 1000) as f32 / 1000.0,
                    })
                    .collect();
                for kernel in Kernel::available() {
                    for n in [N, 61, 16, 1, 0] {
                        let mut q = [[7i16; N]; 4];
                        u8t.sample_lanes_q_on(kernel, c.each_ref(), n, Some(&lod), &mut q);
                        for i in 0..N {
                            let coord = [c[0][i], c[1][i], c[2][i], c[3][i]];
                            let want = if i < n {
                                u8t.sample_q(coord, lod[i])
                            } else {
                                [7; 4]
                            };
                            for ch in 0..4 {
                                assert_eq!(
                                    q[ch][i], want[ch],
                                    "{w}x{h} {wrap:?} {kernel:?} lod {} n {n} lane {i} {coord:?}",
                                    lod[i]
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}

/// |unorm8 - exact| within [`Unorm8Texture::bound`] on every channel of sweeps of every
/// filter, wrap, format and size class; nearest lookups have no unorm8 form (exact).
#[test]
#[allow(clippy::needless_range_loop)]
fn unorm8_is_within_its_bound_of_exact() {
    let mut next = rng(0xb0b);
    const N: usize = 256;
    let mut worst = [0.0f32; 4];
    for case in 0..48 {
        let (w, h) = match case % 4 {
            0 => (1 << (next() % 8), 1 << (next() % 6)),
            _ => (1 + (next() % 40) as u32, 1 + (next() % 20) as u32),
        };
        let format = [Format::Unsigned, Format::Signed][case % 2];
        let wrap = [Wrap::Repeat, Wrap::Clamp][(case / 2) % 2];
        let filter = [Filter::Bilinear, Filter::Trilinear][(case / 4) % 2];
        let tex = texture(w, h, format, filter, wrap, 100 + case as u64);
        assert!(Unorm8Texture::new(&Texture {
            filter: Filter::Nearest,
            ..tex.clone()
        })
        .is_none());
        let u8t = Unorm8Texture::new(&tex).unwrap();
        let bound = u8t.bound();
        let c = coords::<N>(&mut next, w.max(h), case);
        let lod: Vec<f32> = (0..N)
            .map(|_| (next() % 900) as f32 / 100.0 - 1.0)
            .collect();
        let mut out = [[0.0f32; N]; 4];
        u8t.sample_lanes(c.each_ref(), N, Some(&lod), &mut out);
        for i in 0..N {
            let coord = [c[0][i], c[1][i], c[2][i], c[3][i]];
            let exact = tex.sample(coord, lod[i]);
            for ch in 0..4 {
                if !exact[ch].is_finite() {
                    continue; // the exact filter's own inf - inf weights
                }
                let d = (out[ch][i] - exact[ch]).abs();
                let slot = (filter == Filter::Trilinear) as usize * 2
                    + (format == Format::Signed) as usize;
                worst[slot] = worst[slot].max(d / bound);
                assert!(
                    d <= bound,
                    "{w}x{h} {format:?} {filter:?} {wrap:?} lane {i} {coord:?} lod {}: {} vs {} ({d} > {bound})",
                    lod[i],
                    out[ch][i],
                    exact[ch]
                );
            }
        }
    }
    // The bound is not vacuous: the sweep comes within sight of it.
    assert!(worst.iter().all(|&w| w > 0.25), "{worst:?}");
}

#[test]
fn nearest_and_texel_centres_are_exact() {
    // At a texel centre every weight is 0: the stored byte.
    let tex = texture(8, 4, Format::Unsigned, Filter::Bilinear, Wrap::Repeat, 9);
    let u8t = Unorm8Texture::new(&tex).unwrap();
    for j in 0..4 {
        for i in 0..8 {
            let c = [(i as f32 + 0.5) / 8.0, (j as f32 + 0.5) / 4.0, 0.0, 1.0];
            assert_eq!(u8t.sample(c, 0.0), tex.sample(c, 0.0));
        }
    }
}

#[test]
fn only_8_bit_flat_filtered_colour_textures_have_a_view() {
    let t = |format, filter| texture(4, 4, format, filter, Wrap::Repeat, 3);
    assert!(Unorm8Texture::new(&t(Format::Unsigned, Filter::Bilinear)).is_some());
    assert!(Unorm8Texture::new(&t(Format::Signed, Filter::Trilinear)).is_some());
    assert!(Unorm8Texture::new(&t(Format::Float, Filter::Bilinear)).is_none());
    assert!(Unorm8Texture::new(&t(Format::Depth, Filter::Bilinear)).is_none());
    assert!(Unorm8Texture::new(&t(Format::Unsigned, Filter::Nearest)).is_none());
    // Texels off the byte grid (a procedural gradient) sample exactly.
    let off = Texture::new(
        2,
        1,
        vec![[0.3; 4], [0.7; 4]],
        Format::Unsigned,
        Filter::Bilinear,
        Wrap::Clamp,
    )
    .unwrap();
    assert!(Unorm8Texture::new(&off).is_none());
    let on = Texture::new(
        2,
        1,
        vec![[0.2; 4], [0.6; 4]], // 51 / 255 and 153 / 255
        Format::Unsigned,
        Filter::Bilinear,
        Wrap::Clamp,
    )
    .unwrap();
    assert!(Unorm8Texture::new(&on).is_some());
}

#[test]
fn byte_conversions_are_exact_for_every_byte() {
    for c in 0..256u32 {
        for signed in [false, true] {
            let real = if signed {
                (2.0 * c as f64 - 255.0) / 255.0
            } else {
                c as f64 / 255.0
            };
            let nearest = (real * 8192.0).round_ties_even() as i16;
            assert_eq!(decode_q(c, signed), nearest, "{c} {signed}");
            // Equal to quantising the f32 decoding, as lowp's input contract asks.
            let f = decode(c, signed);
            assert_eq!(nearest, (f as f64 * 8192.0).round_ties_even() as i16);
            let (b, exact) = to_byte(f, signed);
            assert!(exact && b as u32 == c);
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("fma") {
            let mut px = [0u32; 1];
            px[0] = c * 0x0101_0101;
            for signed in [false, true] {
                let mut out = [[0.0f32; 1]; 4];
                // SAFETY: AVX2 and FMA (the AVX2 kernel's features) are present when it
                // is listed.
                if Kernel::available().contains(&Kernel::Avx2) {
                    unsafe { decode_fma(signed, &px, 1, &mut out) };
                    for o in out {
                        assert_eq!(o[0].to_bits(), decode(c, signed).to_bits(), "{c} {signed}");
                    }
                }
            }
        }
    }
}

#[test]
fn precision_names() {
    assert_eq!(Precision::parse("unorm8"), Ok(Precision::Unorm8));
    assert_eq!(Precision::parse("exact"), Ok(Precision::Exact));
    assert!(Precision::parse("fast")
        .unwrap_err()
        .contains("exact, unorm8"));
    for (name, p) in Precision::ALL {
        assert_eq!(p.name(), name);
    }
}

/// Not a test: the lookups per second of the exact sampler and of each unorm8 kernel on
/// the same texture and coordinates (a 256x256 RGBA8 repeat and a 300x300 clamp texture,
/// fig2's coordinate set 1 of neighbouring fragments along rows of 512 or 2048, as a
/// raster gives them; best of interleaved rounds).
/// `cargo test --release -p texshade-pipeline --lib unorm8_speed -- --ignored --nocapture`
#[test]
#[ignore]
#[allow(clippy::needless_range_loop)]
fn unorm8_speed() {
    use std::hint::black_box;
    use std::time::Instant;
    const N: usize = 128;
    for (wrap, size, row) in [
        (Wrap::Repeat, 256, 512),
        (Wrap::Repeat, 256, 2048),
        (Wrap::Clamp, 300, 512),
    ] {
        let tex = texture(size, size, Format::Unsigned, Filter::Bilinear, wrap, 5);
        let u8t = Unorm8Texture::new(&tex).unwrap();
        let batches: Vec<[[f32; N]; 4]> = (0..512)
            .map(|b| {
                let mut c = [[0.0f32; N]; 4];
                for i in 0..N {
                    let x = (b * N + i) % row;
                    let y = (b * N + i) / row;
                    c[0][i] = x as f32 / row as f32 * 1.7 + 0.1;
                    c[1][i] = y as f32 / row as f32 * 1.7 + 0.1;
                    c[3][i] = 1.0;
                }
                c
            })
            .collect();
        let lookups = (batches.len() * N) as f64;
        let time = |f: &mut dyn FnMut()| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e9 / lookups
        };
        let mut best = vec![f64::INFINITY; 1 + 2 * Kernel::available().len()];
        for _ in 0..30 {
            let mut out = [[0.0f32; N]; 4];
            let mut q = [[0i16; N]; 4];
            best[0] = best[0].min(time(&mut || {
                for c in &batches {
                    tex.sample_lanes(black_box(c.each_ref()), N, None, &mut out);
                    black_box(&out);
                }
            }));
            for (j, &k) in Kernel::available().iter().enumerate() {
                best[1 + 2 * j] = best[1 + 2 * j].min(time(&mut || {
                    for c in &batches {
                        u8t.sample_lanes_on(k, black_box(c.each_ref()), N, None, &mut out);
                        black_box(&out);
                    }
                }));
                best[2 + 2 * j] = best[2 + 2 * j].min(time(&mut || {
                    for c in &batches {
                        u8t.sample_lanes_q_on(k, black_box(c.each_ref()), N, None, &mut q);
                        black_box(&q);
                    }
                }));
            }
        }
        println!(
            "{wrap:?} {size}x{size}, {row} fragments a row: exact {:.2} ns/lookup",
            best[0]
        );
        for (j, k) in Kernel::available().iter().enumerate() {
            println!(
                "  unorm8 {k:?}: f32 {:.2} ns ({:.2}x exact), q13 {:.2} ns ({:.2}x exact)",
                best[1 + 2 * j],
                best[0] / best[1 + 2 * j],
                best[2 + 2 * j],
                best[0] / best[2 + 2 * j]
            );
        }
    }
}
