//! Sweeps of every sampler kernel on every copy this CPU runs against the one-sample
//! reference ([`Texture::sample`], [`Texture::sample_depth`]), bit for bit: every format,
//! wrap, filter and shape, power-of-two and other sizes, coordinates at and around every
//! texel edge and wrap seam, NaN, infinite and huge coordinates and `q`, every mip level
//! boundary, cube and paraboloid face seams, and batch lengths that leave tails.

// Channels and lanes index several arrays at once.
#![allow(clippy::needless_range_loop)]

use super::lanes::LanePath;
use super::simd::IsaKind;
use super::*;

/// A xorshift stream (seeded: the sweeps are the same every run).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

const SPECIALS: [f32; 22] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    1e30,
    -1e30,
    3e38,
    -3e38,
    4_194_304.0,
    8_388_608.0,
    16_777_216.0,
    2_147_483_648.0,
    1_099_511_627_776.0,
    -1_099_511_627_776.0,
    2.2e12,
    1e-30,
    f32::MIN_POSITIVE,
    1.0 - f32::EPSILON / 2.0,
];

/// Coordinates for a `w` x `h` texture: texel edges and centres across two periods on
/// either side (and one ulp off them), seams, specials, random values.
fn coordinate_values(w: u32, h: u32, rng: &mut Rng) -> [Vec<f32>; 2] {
    let axis = |n: u32, rng: &mut Rng| {
        let mut v = Vec::new();
        let nf = n as f32;
        for k in -(2 * n as i32) - 1..=(2 * n as i32) + 1 {
            for off in [0.0, 0.5] {
                let x = (k as f32 + off) / nf;
                v.extend([
                    x,
                    f32::from_bits(x.to_bits() + 1),
                    x - f32::EPSILON * x.abs(),
                ]);
            }
        }
        v.extend(SPECIALS);
        for _ in 0..64 {
            v.push((rng.unit() - 0.3) * 7.0);
        }
        v
    };
    [axis(w, rng), axis(h, rng)]
}

/// Values of `q`: 1 mostly, and every special.
const QS: [f32; 12] = [
    1.0,
    1.0,
    2.0,
    0.5,
    -1.0,
    0.0,
    -0.0,
    f32::NAN,
    f32::INFINITY,
    1e-30,
    1e30,
    3.0,
];

const N: usize = 64;
type Lanes = [[f32; N]; 4];
/// A batch call on one copy: coordinates, length, LOD column, output.
type Run<'a> = &'a dyn Fn(&Lanes, usize, &[f32; N], &mut Lanes);

/// Every lookup of `lookups` through `run` (a batch call on one copy), in batches of
/// several lengths, against `want`, bit for bit; lanes past each batch's length untouched.
fn check_batches(
    lookups: &[([f32; 4], f32)],
    what: &str,
    run: Run,
    want: &dyn Fn([f32; 4], f32) -> [f32; 4],
) {
    let lens = [N, 37, 16, 9, 1];
    let mut at = 0;
    let mut which = 0;
    while at < lookups.len() {
        let n = lens[which % lens.len()].min(lookups.len() - at);
        which += 1;
        let mut coords = [[0.0f32; N]; 4];
        let mut lod = [0.0f32; N];
        for (i, (c, l)) in lookups[at..at + n].iter().enumerate() {
            for k in 0..4 {
                coords[k][i] = c[k];
            }
            lod[i] = *l;
        }
        // Lanes past `n` hold leftovers, as the VM's arrays do.
        for i in n..N {
            coords[0][i] = 1e38;
            coords[1][i] = f32::NAN;
            coords[3][i] = 0.3;
            lod[i] = 99.0;
        }
        let sentinel = f32::from_bits(0x7fc0_1234);
        let mut out = [[sentinel; N]; 4];
        run(&coords, n, &lod, &mut out);
        for i in 0..N {
            let c = [coords[0][i], coords[1][i], coords[2][i], coords[3][i]];
            for k in 0..4 {
                if i < n {
                    let w = want(c, lod[i]);
                    assert_eq!(
                        out[k][i].to_bits(),
                        w[k].to_bits(),
                        "{what}: lane {i} of {n}, coords {c:?} lod {}, channel {k}: got {} want {}",
                        lod[i],
                        out[k][i],
                        w[k]
                    );
                } else {
                    assert_eq!(
                        out[k][i].to_bits(),
                        sentinel.to_bits(),
                        "{what}: lane {i} past {n}"
                    );
                }
            }
        }
        at += n;
    }
}

fn bytes(w: u32, h: u32, rng: &mut Rng) -> Vec<u8> {
    (0..w * h * 4).map(|_| rng.next() as u8).collect()
}

/// Textures of every format for one size, filter and wrap.
fn textures(w: u32, h: u32, filter: Filter, wrap: Wrap, rng: &mut Rng) -> Vec<Texture> {
    let mut v = Vec::new();
    for format in [
        Format::Unsigned,
        Format::Signed,
        Format::Depth,
        Format::Stencil,
    ] {
        v.push(Texture::from_rgba8(w, h, &bytes(w, h, rng), format, filter, wrap).unwrap());
    }
    let floats = (0..w * h)
        .map(|_| [rng.unit() * 4.0 - 2.0, rng.unit(), -rng.unit(), 0.25])
        .collect();
    v.push(Texture::new(w, h, floats, Format::Float, filter, wrap).unwrap());
    // An unsigned texture without its bytes (a procedural one).
    let unorm = (0..w * h)
        .map(|_| [rng.unit(), rng.unit(), rng.unit(), 1.0])
        .collect();
    v.push(Texture::new(w, h, unorm, Format::Unsigned, filter, wrap).unwrap());
    v
}

fn lookups_for(tx: &Texture, rng: &mut Rng) -> Vec<([f32; 4], f32)> {
    let [us, vs] = coordinate_values(tx.width(), tx.height(), rng);
    let top = (tx.levels.len() - 1) as f32;
    let mut lods: Vec<f32> = vec![f32::NAN, f32::NEG_INFINITY, f32::INFINITY, -1.0, -0.0];
    for l in 0..=tx.levels.len() {
        let l = l as f32;
        lods.extend([
            l,
            l + 0.25,
            l + 0.5,
            f32::from_bits(l.to_bits() + 1),
            l - 1e-6,
        ]);
    }
    lods.push(top + 0.75);
    let mut out = Vec::new();
    let count = us.len().max(vs.len()) * 3;
    for k in 0..count {
        let u = us[k % us.len()];
        let v = vs[(k * 7 + k / vs.len()) % vs.len()];
        let q = QS[k % QS.len()];
        // With q != 1 the lookup divides: scale s and t so that most still land near texels.
        let (s, t) = if q.is_finite() && q != 0.0 {
            (u * q, v * q)
        } else {
            (u, v)
        };
        let lod = if rng.next().is_multiple_of(4) {
            lods[rng.next() as usize % lods.len()]
        } else {
            // Coherent levels within a group, as neighbouring fragments have them.
            lods[(k / 16) % lods.len()]
        };
        out.push(([s, t, rng.unit(), q], lod));
    }
    out
}

#[test]
fn flat_colour_kernels_match_the_reference_on_every_copy() {
    let mut rng = Rng(0x2545_f491_4f6c_dd1d);
    let sizes = [
        (1, 1),
        (2, 2),
        (8, 4),
        (3, 5),
        (5, 3),
        (1, 7),
        (6, 1),
        (16, 16),
        (12, 10),
    ];
    for (w, h) in sizes {
        for filter in [Filter::Nearest, Filter::Bilinear, Filter::Trilinear] {
            for wrap in [Wrap::Repeat, Wrap::Clamp, Wrap::Border] {
                for tx in textures(w, h, filter, wrap, &mut rng) {
                    let lookups = lookups_for(&tx, &mut rng);
                    for isa in IsaKind::available() {
                        let what = format!("{w}x{h} {:?} {filter:?} {wrap:?} {isa:?}", tx.format);
                        check_batches(
                            &lookups,
                            &what,
                            &|c, n, lod, out| {
                                tx.sample_lanes_on(isa, c.each_ref(), n, Some(lod), out)
                            },
                            &|c, l| tx.sample(c, l),
                        );
                    }
                    // What `sample_lanes` runs (the tuned RGBA8 paths included).
                    check_batches(
                        &lookups,
                        &format!("{w}x{h} {:?} {filter:?} {wrap:?} best", tx.format),
                        &|c, n, lod, out| tx.sample_lanes(c.each_ref(), n, Some(lod), out),
                        &|c, l| tx.sample(c, l),
                    );
                }
            }
        }
    }
}

/// A flat texture's lookups at the projected coordinates [`Texture::project_lanes`]
/// makes (every copy of the projection, then what `sample_lanes` runs and every kernel
/// copy) give the reference's value at the original ones: every format, wrap and filter,
/// q of every sign and class. What the batched VM's lookups of one coordinate set share.
#[test]
fn lookups_at_projected_coordinates_match_the_reference() {
    let mut rng = Rng(0x6a09_e667_f3bc_c908);
    for (w, h) in [(16, 16), (8, 4), (5, 3), (1, 7)] {
        for filter in [Filter::Nearest, Filter::Bilinear, Filter::Trilinear] {
            for wrap in [Wrap::Repeat, Wrap::Clamp, Wrap::Border] {
                for tx in textures(w, h, filter, wrap, &mut rng) {
                    assert!(tx.reads_projected());
                    let mut lookups = lookups_for(&tx, &mut rng);
                    // q of the classes `QS` lacks, at random coordinates.
                    for (k, q) in [f32::NEG_INFINITY, -3.8, -1e-30, f32::MIN_POSITIVE, 3.6]
                        .into_iter()
                        .cycle()
                        .take(80)
                        .enumerate()
                    {
                        let (s, t) = (rng.unit() * 3.0 - 1.0, rng.unit() * 3.0 - 1.0);
                        lookups.push(([s * q, t * q, 0.5, q], (k % 5) as f32 * 0.6));
                    }
                    for isa in IsaKind::available() {
                        let project = |c: &Lanes, n: usize| {
                            let mut p = [[f32::NAN; N]; 4];
                            super::kernel::project_lanes(isa, c.each_ref(), n, &mut p);
                            p
                        };
                        let what = format!("{w}x{h} {:?} {filter:?} {wrap:?} {isa:?}", tx.format);
                        check_batches(
                            &lookups,
                            &format!("{what} projected, best"),
                            &|c, n, lod, out| {
                                tx.sample_lanes(project(c, n).each_ref(), n, Some(lod), out)
                            },
                            &|c, l| tx.sample(c, l),
                        );
                        check_batches(
                            &lookups,
                            &format!("{what} projected, kernel"),
                            &|c, n, lod, out| {
                                tx.sample_lanes_on(isa, project(c, n).each_ref(), n, Some(lod), out)
                            },
                            &|c, l| tx.sample(c, l),
                        );
                    }
                }
            }
        }
    }
}

/// A texture big enough for many mip levels, non-square and not a power of two, looked
/// up at every level boundary: the kernels pick each lane's two levels.
#[test]
fn trilinear_kernels_match_at_every_level_boundary() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for (w, h) in [(64, 64), (100, 37), (256, 4)] {
        for wrap in [Wrap::Repeat, Wrap::Clamp] {
            let b = bytes(w, h, &mut rng);
            let tx =
                Texture::from_rgba8(w, h, &b, Format::Unsigned, Filter::Trilinear, wrap).unwrap();
            let top = tx.levels.len() as f32 - 1.0;
            let mut lookups = Vec::new();
            let odd = [
                f32::NAN,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::MAX,
                1e30,
                -1e30,
            ];
            for k in 0..2000 {
                let l = (k % 40) as f32 * (top + 2.0) / 40.0 - 1.0;
                let lod = match k % 5 {
                    0 => l.round(),
                    1 => f32::from_bits(l.round().to_bits().wrapping_add(1)),
                    _ => l,
                };
                // Whole batches on one level pair (the plan holds only the levels a
                // batch reads), some with one far lane.
                let lod = match (k / 64) % 4 {
                    0 => lod,
                    1 => (k / 256) as f32 % (top + 1.0) + 0.375,
                    2 if k % 23 == 0 => odd[(k / 23) % odd.len()],
                    2 => ((k / 256) as f32 % (top + 1.0)).floor(),
                    _ if k % 7 == 0 => odd[(k / 7) % odd.len()],
                    _ => lod,
                };
                let c = [rng.unit() * 3.0 - 1.0, rng.unit() * 3.0 - 1.0, 0.0, 1.0];
                lookups.push((c, lod));
            }
            for isa in IsaKind::available() {
                check_batches(
                    &lookups,
                    &format!("{w}x{h} {wrap:?} trilinear {isa:?}"),
                    &|c, n, lod, out| tx.sample_lanes_on(isa, c.each_ref(), n, Some(lod), out),
                    &|c, l| tx.sample(c, l),
                );
            }
            // A missing or short LOD column reads 0.
            let mut coords = [[0.3f32; N]; 4];
            coords[0][5] = 0.77;
            let mut out = [[0.0f32; N]; 4];
            tx.sample_lanes(coords.each_ref(), N, Some(&[2.5; 10]), &mut out);
            for i in 0..N {
                let want = tx.sample(
                    [coords[0][i], 0.3, 0.3, 0.3],
                    if i < 10 { 2.5 } else { 0.0 },
                );
                assert_eq!(out[0][i].to_bits(), want[0].to_bits(), "lane {i}");
            }
        }
    }
}

/// Directions for environment lookups: random, every axis, face seams (two or three
/// components of equal size), and degenerate ones.
fn directions(rng: &mut Rng) -> Vec<[f32; 4]> {
    let mut v = Vec::new();
    let vals = [
        0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 0.999_999, 1e-20, -3e38, 3e38,
    ];
    for &x in &vals {
        for &y in &vals {
            for &z in &vals {
                v.push([x, y, z, 1.0]);
            }
        }
    }
    for s in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e-36] {
        v.push([s, 0.3, 0.2, 1.0]);
        v.push([0.1, s, -0.2, 1.0]);
    }
    for _ in 0..1500 {
        let mut d = [0.0f32; 4];
        for c in d.iter_mut().take(3) {
            *c = rng.unit() * 2.0 - 1.0;
        }
        // Near a seam: two components almost equal in size.
        if rng.next().is_multiple_of(3) {
            let (a, b) = ((rng.next() % 3) as usize, (rng.next() % 3) as usize);
            let sign = if rng.next().is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            d[b] = sign * f32::from_bits(d[a].abs().to_bits() + (rng.next() % 3) as u32);
        }
        d[3] = QS[rng.next() as usize % QS.len()];
        v.push(d);
    }
    v
}

#[test]
fn environment_kernels_match_the_reference_on_every_copy() {
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let dirs: Vec<([f32; 4], f32)> = directions(&mut rng).into_iter().map(|d| (d, 0.0)).collect();
    for shape in [Shape::Cube, Shape::DualParaboloid] {
        let faces = if shape == Shape::Cube { 6 } else { 2 };
        for side in [1u32, 2, 3, 4, 9, 16] {
            for filter in [Filter::Nearest, Filter::Bilinear, Filter::Trilinear] {
                let texels = (0..side * side * faces)
                    .map(|_| [rng.unit(), rng.unit() * 2.0 - 1.0, rng.unit(), 1.0])
                    .collect();
                let mut tx = Texture::new(
                    side,
                    side * faces,
                    texels,
                    Format::Float,
                    filter,
                    Wrap::Clamp,
                )
                .unwrap();
                tx.shape = shape;
                for isa in IsaKind::available() {
                    check_batches(
                        &dirs,
                        &format!("{shape:?} side {side} {filter:?} {isa:?}"),
                        &|c, n, lod, out| tx.sample_lanes_on(isa, c.each_ref(), n, Some(lod), out),
                        &|c, l| tx.sample(c, l),
                    );
                }
            }
        }
    }
}

/// Runs of neighbouring directions (a raster span over an environment map: the f32
/// window of the bilinear environment kernel) across face centres, edges, corners and the
/// paraboloid's rim, a fraction of a texel to several texels apart, on faces at the
/// window's width and wider.
#[test]
fn coherent_environment_spans_match_across_faces_and_seams() {
    let mut rng = Rng(0x0bad_5eed_1234_9876);
    #[cfg(target_arch = "x86_64")]
    let before = super::avx2::hits(0);
    let mut dirs = Vec::new();
    let starts = [
        [1.0, 0.0, 0.0],
        [-0.3, 1.0, 0.2],
        [0.1, -0.2, -1.0],
        [1.0, 1.0, 0.3],
        [-1.0, 0.999, -1.0],
        [0.7, 0.2, 0.0],
        [0.0, 0.0, 1.0],
    ];
    for d in starts {
        for step in [0.002f32, 0.01, 0.05] {
            for axis in 0..3 {
                for k in 0..48 {
                    let mut v = [d[0], d[1], d[2], 1.0];
                    v[axis] += (k as f32 - 24.0) * step;
                    v[(axis + 1) % 3] += rng.unit() * step * 0.1;
                    dirs.push((v, 0.0));
                }
            }
        }
    }
    for shape in [Shape::Cube, Shape::DualParaboloid] {
        let faces = if shape == Shape::Cube { 6 } else { 2 };
        for side in [8u32, 9, 16, 64] {
            let texels = (0..side * side * faces)
                .map(|_| [rng.unit(), rng.unit() * 2.0 - 1.0, rng.unit(), 1.0])
                .collect();
            let mut tx = Texture::new(
                side,
                side * faces,
                texels,
                Format::Float,
                Filter::Bilinear,
                Wrap::Clamp,
            )
            .unwrap();
            tx.shape = shape;
            for isa in IsaKind::available() {
                check_batches(
                    &dirs,
                    &format!("coherent {shape:?} side {side} {isa:?}"),
                    &|c, n, lod, out| tx.sample_lanes_on(isa, c.each_ref(), n, Some(lod), out),
                    &|c, l| tx.sample(c, l),
                );
            }
        }
    }
    #[cfg(target_arch = "x86_64")]
    if IsaKind::available().contains(&IsaKind::Avx2) {
        let ran = super::avx2::hits(0) - before;
        assert!(ran > 200, "the AVX2 f32 window ran {ran} times");
    }
}

/// Depth lookups of lanes `0..n` on `isa` into channel 0 of `out`, the other channels of
/// those lanes zero (the shape [`check_batches`] compares).
fn depth_into(tx: &Texture, isa: IsaKind, c: &Lanes, n: usize, out: &mut Lanes) {
    let mut d = [out[0][0]; N];
    d.copy_from_slice(&out[0]);
    tx.sample_depth_lanes_on(isa, c.each_ref(), n, &mut d);
    out[0] = d;
    for k in 1..4 {
        out[k][..n].fill(0.0);
    }
}

#[test]
fn depth_kernels_match_the_reference_on_every_copy() {
    let mut rng = Rng(0x0dd_ba11_cafe_f00d);
    for (w, h) in [(1, 1), (2, 1), (8, 8), (7, 5), (32, 3)] {
        for wrap in [Wrap::Border, Wrap::Clamp, Wrap::Repeat] {
            let b = bytes(w, h, &mut rng);
            let byte_map =
                Texture::from_rgba8(w, h, &b, Format::Depth, Filter::Nearest, wrap).unwrap();
            let floats = (0..w * h).map(|_| [rng.unit(), 0.0, 0.0, 1.0]).collect();
            let float_map =
                Texture::new(w, h, floats, Format::Depth, Filter::Bilinear, wrap).unwrap();
            for tx in [byte_map, float_map] {
                let lookups = lookups_for(&tx, &mut rng);
                for isa in IsaKind::available() {
                    check_batches(
                        &lookups,
                        &format!("depth {w}x{h} {wrap:?} {isa:?}"),
                        &|c, n, _, out| depth_into(&tx, isa, c, n, out),
                        &|c, _| [tx.sample_depth(c), 0.0, 0.0, 0.0],
                    );
                }
            }
        }
    }
}

/// A texture whose texel array was edited out of shape still samples as the reference
/// does (the kernels decline it; the reference reads what is there).
#[test]
fn edited_textures_fall_back_to_the_reference() {
    let mut tx = Texture::new(
        4,
        4,
        vec![[0.5; 4]; 16],
        Format::Float,
        Filter::Bilinear,
        Wrap::Repeat,
    )
    .unwrap();
    tx.levels[0].texels.truncate(10);
    let coords = [[0.9f32; N]; 4];
    let mut out = [[0.0f32; N]; 4];
    tx.sample_lanes(coords.each_ref(), N, None, &mut out);
    let want = tx.sample([0.9; 4], 0.0);
    assert_eq!(out[0][3].to_bits(), want[0].to_bits());
}

/// At an integral LOD the reference returns the lower level's value without blending:
/// a `-0.0` there stays `-0.0` even where the upper level is positive (a blend would make
/// it `+0.0`).
#[test]
fn integral_lods_keep_the_lower_level_bit_for_bit() {
    let mut texels = vec![[1.0f32; 4]; 16];
    texels[0][0] = -0.0;
    texels[1][0] = -1.0;
    texels[4][0] = -1.0;
    texels[5][0] = 10.0;
    let tx = Texture::new(4, 4, texels, Format::Float, Filter::Trilinear, Wrap::Clamp).unwrap();
    let c = [0.125, 0.125, 0.0, 1.0];
    assert_eq!(tx.sample(c, 0.0)[0].to_bits(), (-0.0f32).to_bits());
    assert!(tx.sample(c, 1.0)[0] > 0.0);
    let lookups = vec![(c, 0.0); 20];
    for isa in IsaKind::available() {
        check_batches(
            &lookups,
            &format!("-0 at lod 0 {isa:?}"),
            &|c, n, lod, out| tx.sample_lanes_on(isa, c.each_ref(), n, Some(lod), out),
            &|c, l| tx.sample(c, l),
        );
    }
}

/// Footprints close together, as neighbouring fragments have them (the AVX-512 window,
/// sometimes just too wide for it), centred at every edge and corner and inside, on RGBA8
/// textures of every wrap and of sizes that are not powers of two.
#[test]
fn coherent_rgba8_footprints_match_at_every_edge() {
    let mut rng = Rng(0x5851_f42d_4c95_7f2d);
    for (w, h) in [(300, 200), (17, 5), (40, 40), (16, 3)] {
        for wrap in [Wrap::Clamp, Wrap::Repeat, Wrap::Border] {
            for filter in [Filter::Bilinear, Filter::Nearest] {
                let b = bytes(w, h, &mut rng);
                let tx = Texture::from_rgba8(w, h, &b, Format::Unsigned, filter, wrap).unwrap();
                let mut lookups = Vec::new();
                for cu in [0.0, 1.0, 0.5, -1.0, 2.0, rng.unit()] {
                    for cv in [0.0, 1.0, 0.5, rng.unit()] {
                        for spread in [4.0, 7.0, 7.6, 20.0] {
                            for _ in 0..16 {
                                let du = (rng.unit() - 0.5) * spread / w as f32;
                                let dv = (rng.unit() - 0.5) * 1.6 / h as f32;
                                lookups.push(([cu + du, cv + dv, 0.0, 1.0], 0.0));
                            }
                        }
                    }
                }
                for isa in IsaKind::available() {
                    check_batches(
                        &lookups,
                        &format!("coherent {w}x{h} {wrap:?} {filter:?} {isa:?}"),
                        &|c, n, lod, out| tx.sample_lanes_on(isa, c.each_ref(), n, Some(lod), out),
                        &|c, l| tx.sample(c, l),
                    );
                }
            }
        }
    }
}

/// Runs of lookups along one texel row each (neighbouring fragments of a span on a
/// magnified texture: the f32 window of `Isa::window_f32` and the fused RGBA8 pass), left
/// to right and right to left, a few texels per sixteen lanes or just too many, centred on
/// every edge, corner and wrap seam; on every format (signed and float texels too), sizes
/// at the window's width and either side of it, not powers of two and 1-texel ones, and
/// the lower mip levels.
#[test]
fn span_footprints_match_at_every_edge_and_seam() {
    let mut rng = Rng(0x7f4a_7c15_9e37_79b9);
    #[cfg(target_arch = "x86_64")]
    let before = [0, 1].map(super::avx2::hits);
    let sizes = [(8, 3), (7, 4), (9, 9), (300, 200), (256, 64), (1, 1)];
    for (w, h) in sizes {
        for wrap in [Wrap::Repeat, Wrap::Clamp, Wrap::Border] {
            for filter in [Filter::Bilinear, Filter::Trilinear] {
                for tx in textures(w, h, filter, wrap, &mut rng) {
                    let mut lookups = Vec::new();
                    let (wf, hf) = (w as f32, h as f32);
                    for cu in [0.0, 1.0, -1.0, 1.0 - 0.5 / wf, rng.unit()] {
                        for cv in [0.0, 1.0 - 0.5 / hf, rng.unit()] {
                            for texels in [1.0, 5.0, 8.0, -5.5] {
                                let step = texels / 16.0 / wf;
                                let lod = (rng.next() % 3) as f32 * 0.5;
                                for k in 0..64 {
                                    let u = cu + (k as f32 - 32.0) * step;
                                    lookups.push(([u, cv, 0.0, 1.0], lod));
                                }
                            }
                        }
                    }
                    // Projective: the same spans at q = 2 (s and t doubled).
                    let projective: Vec<_> = lookups
                        .iter()
                        .map(|&(c, l)| ([c[0] * 2.0, c[1] * 2.0, 0.0, 2.0], l))
                        .collect();
                    lookups.extend(projective);
                    for isa in IsaKind::available() {
                        check_batches(
                            &lookups,
                            &format!("span {w}x{h} {:?} {filter:?} {wrap:?} {isa:?}", tx.format),
                            &|c, n, lod, out| {
                                tx.sample_lanes_on(isa, c.each_ref(), n, Some(lod), out)
                            },
                            &|c, l| tx.sample(c, l),
                        );
                    }
                    check_batches(
                        &lookups,
                        &format!("span {w}x{h} {:?} {filter:?} {wrap:?} best", tx.format),
                        &|c, n, lod, out| tx.sample_lanes(c.each_ref(), n, Some(lod), out),
                        &|c, l| tx.sample(c, l),
                    );
                    // The tuned power-of-two RGBA8 paths, each (the AVX2 one's f32 window).
                    if tx.packed_pow2_bilinear() {
                        for path in LanePath::available() {
                            check_batches(
                                &lookups,
                                &format!("span {w}x{h} {filter:?} {wrap:?} {path:?}"),
                                &|c, n, _, out| tx.bilinear_lanes(path, c.each_ref(), n, out),
                                &|c, l| tx.sample(c, l),
                            );
                        }
                    }
                    if tx.format == Format::Depth {
                        for isa in IsaKind::available() {
                            check_batches(
                                &lookups,
                                &format!("span depth {w}x{h} {filter:?} {wrap:?} {isa:?}"),
                                &|c, n, _, out| depth_into(&tx, isa, c, n, out),
                                &|c, _| [tx.sample_depth(c), 0.0, 0.0, 0.0],
                            );
                        }
                    }
                }
            }
        }
    }
    // The AVX2 windows ran: f32 texels (bilinear spans) and row words (depth spans).
    #[cfg(target_arch = "x86_64")]
    if IsaKind::available().contains(&IsaKind::Avx2) {
        let ran = [0, 1].map(|k| super::avx2::hits(k) - before[k]);
        assert!(
            ran[0] > 1000 && ran[1] > 1000,
            "AVX2 windows ran {ran:?} times"
        );
    }
}

/// The AVX-512 windows are taken where the span sweep above means them to be (a group
/// reading two rows of a few texels, or one row of up to sixteen words), declined
/// otherwise, and copy the texels they stand for.
#[cfg(target_arch = "x86_64")]
#[test]
fn windows_take_coherent_groups_and_copy_their_texels() {
    use super::simd::{Avx512, Isa, F32_WINDOW, ROW_WINDOW};
    use std::arch::x86_64::{__m512, __m512i};
    if !IsaKind::available().contains(&IsaKind::Avx512) {
        return;
    }
    let (w, h) = (20i32, 3i32);
    let texels: Vec<[f32; 4]> = (0..w * h)
        .map(|k| [k as f32, -(k as f32), k as f32 + 0.5, 1.0 / (k + 1) as f32])
        .collect();
    let words: Vec<u32> = (0..w * h).map(|k| 1000 + k as u32).collect();
    let f32s = texels.as_ptr() as *const f32;
    // SAFETY: the CPU runs AVX-512 (checked above); every index is inside the arrays.
    unsafe {
        let lanes = |f: &dyn Fn(i32) -> i32| {
            let v: Vec<i32> = (0..16).map(f).collect();
            Avx512::load_i(v.as_ptr())
        };
        let at = |v: __m512i| {
            let mut o = [0i32; 16];
            Avx512::store_i(o.as_mut_ptr(), v);
            o
        };
        let f = |v: __m512| {
            let mut o = [0f32; 16];
            Avx512::store(o.as_mut_ptr(), v);
            o
        };
        // Columns 15..=19: the window clamped to the row's last eight texels.
        let i0 = lanes(&|l| 15 + l * 4 / 16);
        let i1 = lanes(&|l| 16 + l * 4 / 16);
        let (j0, j1) = (lanes(&|_| 1), lanes(&|_| 2));
        let t = Avx512::window_f32(f32s, w, (i0, i1), (j0, j1)).expect("a window");
        let (ci0, ci1) = (at(i0), at(i1));
        for l in 0..16 {
            for c in 0..4 {
                let k = |i: i32, j: i32| texels[(j * w + i) as usize][c].to_bits();
                assert_eq!(f(t[0][c])[l].to_bits(), k(ci0[l], 1));
                assert_eq!(f(t[1][c])[l].to_bits(), k(ci1[l], 1));
                assert_eq!(f(t[2][c])[l].to_bits(), k(ci0[l], 2));
                assert_eq!(f(t[3][c])[l].to_bits(), k(ci1[l], 2));
            }
        }
        let wide = lanes(&|l| 10 + l * F32_WINDOW as i32 / 16 + l / 15);
        assert!(Avx512::window_f32(f32s, w, (wide, wide), (j0, j1)).is_none());
        let rows = lanes(&|l| l / 8);
        assert!(Avx512::window_f32(f32s, w, (i0, i1), (rows, j1)).is_none());
        assert!(Avx512::window_f32(f32s, 7, (i0, i1), (j0, j1)).is_none());
        // One row of words.
        let i = lanes(&|l| 6 + l * 11 / 15);
        let got = at(Avx512::window_row(words.as_ptr(), w, i, j1).expect("a row window"));
        let ci = at(i);
        for l in 0..16 {
            assert_eq!(got[l], words[(2 * w + ci[l]) as usize] as i32);
        }
        let wide = lanes(&|l| l * (ROW_WINDOW as i32 + 2) / 15);
        assert!(Avx512::window_row(words.as_ptr(), w, wide, j1).is_none());
        assert!(Avx512::window_row(words.as_ptr(), w, i, rows).is_none());
    }
}
/// Rows of fragments as a raster scan makes them, at several minifications, across every
/// edge and corner of trilinear textures of every wrap (the AVX-512 kernel's plane
/// window: one row or two, footprints within 32 columns, straddling a repeat edge or
/// not, batches cut to any length), and the same rows on Float textures (planes without
/// packed bytes at level 0). The window must have run.
#[test]
fn coherent_trilinear_footprints_match_at_every_edge() {
    let mut rng = Rng(0x2f1e_8d4c_9b3a_7655);
    let before = super::kernel::WINDOWS.load(std::sync::atomic::Ordering::Relaxed);
    #[cfg(target_arch = "x86_64")]
    let before_avx2 = super::avx2::hits(2);
    for (w, h) in [(1024, 64), (300, 200), (37, 21), (64, 64)] {
        for wrap in [Wrap::Repeat, Wrap::Clamp, Wrap::Border] {
            let b = bytes(w, h, &mut rng);
            let txs = [
                Texture::from_rgba8(w, h, &b, Format::Unsigned, Filter::Trilinear, wrap).unwrap(),
                Texture::from_rgba8(w, h, &b, Format::Float, Filter::Trilinear, wrap).unwrap(),
            ];
            let top = txs[0].levels.len() as f32 - 1.0;
            let mut lookups = Vec::new();
            for cu in [0.0, 1.0, 0.5, -1.0, 2.0, rng.unit()] {
                for cv in [0.0, 1.0, 0.5, rng.unit()] {
                    for scale in [1.0f32, 2.25, 4.5, 9.0, 40.0] {
                        // One row of 16 fragments, `scale` level-0 texels apart, at the
                        // LOD that scale gives, and its neighbour a pixel below.
                        let lod = scale.log2().min(top + 1.0);
                        for row in 0..2 {
                            let v = cv + row as f32 * scale / h as f32 + 0.3 / h as f32;
                            for k in 0..16 {
                                let u = cu + (k as f32 - 8.0) * scale / w as f32;
                                lookups.push(([u, v, 0.0, 1.0], lod));
                            }
                        }
                    }
                }
            }
            for tx in &txs {
                for isa in IsaKind::available() {
                    check_batches(
                        &lookups,
                        &format!("trilinear rows {w}x{h} {wrap:?} {:?} {isa:?}", tx.format),
                        &|c, n, lod, out| tx.sample_lanes_on(isa, c.each_ref(), n, Some(lod), out),
                        &|c, l| tx.sample(c, l),
                    );
                }
            }
        }
    }
    let after = super::kernel::WINDOWS.load(std::sync::atomic::Ordering::Relaxed);
    if IsaKind::available().contains(&IsaKind::Avx512) {
        assert!(
            after - before > 1000,
            "the plane window ran {} times",
            after - before
        );
    }
    #[cfg(target_arch = "x86_64")]
    if IsaKind::available().contains(&IsaKind::Avx2) {
        let ran = super::avx2::hits(2) - before_avx2;
        assert!(ran > 1000, "the AVX2 plane window ran {ran} times");
    }
    eprintln!("the plane window ran {} times", after - before);
}

/// Spans of the tuned power-of-two repeat RGBA8 path (`avx512::bilinear_rgba8`) as a
/// rotated, sheared or projected texture mapping makes them: lanes step along a
/// direction at every angle, from half a texel to twenty per sixteen lanes, so a group
/// reads one texel row, two (the windows), or up to twenty (gathers); centred on a
/// corner (both repeat seams: rows `h - 1` and 0 in one group), on a texel centre and
/// inside; with q = 1 and with q varying along the span (each lane divides); some groups
/// with a NaN, infinite or huge coordinate in one lane; batches cut to every length.
/// Every lane path against the reference, bit for bit; on AVX-512 the f32 window, the
/// 16x3 byte window and the gathers must all have run.
#[test]
fn rotated_spans_match_on_the_tuned_rgba8_path() {
    use super::lanes::LanePath;
    #[cfg(target_arch = "x86_64")]
    let counts = || {
        let g = super::avx512::GROUPS.with(|g| g.get());
        [g.f32_window, g.window, g.gathered]
    };
    #[cfg(not(target_arch = "x86_64"))]
    let counts = || [0; 3];
    let before = counts();
    let mut rng = Rng(0x4b1d_9e37_3c6e_f372);
    let angles = [
        0.0f32, 90.0, 180.0, 270.0, 7.0, 23.0, 37.0, 52.0, 115.0, 160.0, 201.0, 333.0,
    ];
    for (w, h) in [(256, 256), (8, 8), (16, 4), (64, 32), (4, 16)] {
        let b = bytes(w, h, &mut rng);
        let tx = Texture::from_rgba8(w, h, &b, Format::Unsigned, Filter::Bilinear, Wrap::Repeat)
            .unwrap();
        assert!(tx.packed_pow2_bilinear());
        let (wf, hf) = (w as f32, h as f32);
        let mut lookups = Vec::new();
        for (cu, cv) in [(0.0, 0.0), (0.5 / wf, 2.5 / hf), (rng.unit(), rng.unit())] {
            for angle in angles {
                let (sin, cos) = angle.to_radians().sin_cos();
                for texels in [0.5f32, 2.0, 5.0, 9.0, 20.0] {
                    for projective in [false, true] {
                        let start = lookups.len();
                        for k in 0..32 {
                            let d = (k as f32 - 16.0) * texels / 16.0;
                            let (u, v) = (cu + d * cos / wf, cv + d * sin / hf);
                            let q = if projective {
                                0.75 + 0.03 * k as f32
                            } else {
                                1.0
                            };
                            lookups.push(([u * q, v * q, 0.0, q], 0.0));
                        }
                        if rng.next().is_multiple_of(5) {
                            let lane = start + rng.next() as usize % 32;
                            let x = SPECIALS[rng.next() as usize % SPECIALS.len()];
                            lookups[lane].0[[0, 1, 3][rng.next() as usize % 3]] = x;
                        }
                    }
                }
            }
        }
        for path in LanePath::available() {
            check_batches(
                &lookups,
                &format!("rotated spans {w}x{h} {path:?}"),
                &|c, n, _, out| tx.bilinear_lanes(path, c.each_ref(), n, out),
                &|c, l| tx.sample(c, l),
            );
        }
        // Positions kept by a lookup and read by another texture's of the same size at
        // the same coordinates (what `batched` does for one coordinate set), the rows
        // starting as garbage.
        let b2 = bytes(w, h, &mut rng);
        let other =
            Texture::from_rgba8(w, h, &b2, Format::Unsigned, Filter::Bilinear, Wrap::Repeat)
                .unwrap();
        assert_eq!(other.position_key(), tx.position_key());
        assert_eq!(tx.position_key().is_some(), super::lanes::keeps_positions());
        let garbage = [[f32::from_bits(0x7fc0_4321); N]; 4];
        check_batches(
            &lookups,
            &format!("rotated spans {w}x{h} keeping"),
            &|c, n, _, out| {
                let mut kept = garbage;
                tx.sample_lanes_keeping(c.each_ref(), n, &mut kept, out);
            },
            &|c, l| tx.sample(c, l),
        );
        check_batches(
            &lookups,
            &format!("rotated spans {w}x{h} kept"),
            &|c, n, _, out| {
                let (mut kept, mut first) = (garbage, [[0.0; N]; 4]);
                let word = other.sample_lanes_keeping(c.each_ref(), n, &mut kept, &mut first);
                tx.sample_lanes_kept(c.each_ref(), &kept, word, n, out);
            },
            &|c, l| tx.sample(c, l),
        );
    }
    let after = counts();
    let ran = [0, 1, 2].map(|k| after[k] - before[k]);
    eprintln!(
        "groups: f32 window {}, 16x3 window {}, gathered {}",
        ran[0], ran[1], ran[2]
    );
    if LanePath::available().contains(&LanePath::Avx512) {
        assert!(ran.iter().all(|&r| r > 100), "groups by path: {ran:?}");
    }
}
