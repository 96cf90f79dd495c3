//! Lookups per second of every sampler kernel ([`Texture::sample_lanes`],
//! [`Texture::sample_depth_lanes`]), one criterion group per kernel, each over the texture
//! states that pick it (the peer cases' among them): batches of [`BATCH`] lanes whose
//! coordinates step across the texture as a raster scan's fragments do.
//!
//! `cargo bench --bench samplers` (or `-- trilinear` for one group). The copy that runs is
//! the fastest the CPU has; `TEXSHADE_TEXTURE_PATH=scalar` or `avx2` measures a slower one.

use std::hint::black_box;

use criterion::{criterion_group, BenchmarkId, Criterion, Throughput};
use texshade::pipeline::texture::{Filter, Format, Shape, Texture, Wrap};
use texshade::vm::exec::BATCH;

/// Batches per timed iteration.
const BATCHES: usize = 64;

type Lanes = [[f32; BATCH]; 4];
/// Coordinate batches and their LOD columns.
type Batches = Vec<(Lanes, Vec<f32>)>;

/// `BATCHES` batches of coordinates: a scan of rows of `BATCH` fragments, `(s, t)` over
/// `[lo, hi]^2`, `q` from `q` (a constant, or varying across the row where `q.1 != q.0`),
/// `r` the third component (directions for environment maps).
fn scan(lo: f32, hi: f32, q: (f32, f32), r: f32) -> Batches {
    let rows = BATCHES;
    (0..rows)
        .map(|row| {
            let mut c = [[0.0f32; BATCH]; 4];
            let mut lod = vec![0.0f32; BATCH];
            let t = row as f32 / rows as f32;
            for i in 0..BATCH {
                let s = i as f32 / BATCH as f32;
                let qv = q.0 + (q.1 - q.0) * s;
                c[0][i] = (lo + (hi - lo) * s) * qv;
                c[1][i] = (lo + (hi - lo) * t) * qv;
                c[2][i] = r;
                c[3][i] = qv;
                lod[i] = 2.17 + 0.1 * s;
            }
            (c, lod)
        })
        .collect()
}

/// `BATCHES` batch rows of fragments along a direction `angle` degrees from the s axis,
/// `step` texels of a `side`-texel texture apart (the rows a pixel apart across it), `q`
/// varying along each row from `q.0` to `q.1`: a rotated texture mapping's spans, which
/// cross texel rows (the projective peer's second set: about 4 columns and 2 rows per
/// sixteen lanes).
#[allow(clippy::needless_range_loop)]
fn rotated(side: u32, angle: f32, step: f32, q: (f32, f32)) -> Batches {
    let (sin, cos) = angle.to_radians().sin_cos();
    let d = step / side as f32;
    (0..BATCHES)
        .map(|row| {
            let mut c = [[0.0f32; BATCH]; 4];
            let (u0, v0) = (0.3 - row as f32 * d * sin, 0.2 + row as f32 * d * cos);
            for i in 0..BATCH {
                let f = i as f32;
                let qv = q.0 + (q.1 - q.0) * f / BATCH as f32;
                c[0][i] = (u0 + f * d * cos) * qv;
                c[1][i] = (v0 + f * d * sin) * qv;
                c[3][i] = qv;
            }
            (c, vec![0.0; BATCH])
        })
        .collect()
}

fn rgba8(w: u32, h: u32, format: Format, filter: Filter, wrap: Wrap) -> Texture {
    let bytes: Vec<u8> = (0..w * h * 4)
        .map(|k| (k.wrapping_mul(2_654_435_761) >> 11) as u8)
        .collect();
    Texture::from_rgba8(w, h, &bytes, format, filter, wrap).expect("texture")
}

fn env(shape: Shape, side: u32, filter: Filter) -> Texture {
    let faces = if shape == Shape::Cube { 6 } else { 2 };
    let texels = (0..side * side * faces)
        .map(|k| {
            let x = (k.wrapping_mul(2_654_435_761) >> 8) as f32 / 16_777_216.0;
            [x, 1.0 - x, x * 0.5, 1.0]
        })
        .collect();
    let mut t = Texture::new(
        side,
        side * faces,
        texels,
        Format::Float,
        filter,
        Wrap::Clamp,
    )
    .expect("texture");
    t.shape = shape;
    t
}

fn colour_group(c: &mut Criterion, name: &str, cases: Vec<(&str, Texture, Batches)>) {
    let mut g = c.benchmark_group(format!("sampler/{name}"));
    g.throughput(Throughput::Elements((BATCHES * BATCH) as u64));
    for (case, tex, batches) in &cases {
        g.bench_with_input(BenchmarkId::from_parameter(case), batches, |b, batches| {
            let mut out = [[0.0f32; BATCH]; 4];
            b.iter(|| {
                for (coords, lod) in batches {
                    tex.sample_lanes(coords.each_ref(), BATCH, Some(lod), &mut out);
                    black_box(&out);
                }
            })
        });
    }
    g.finish();
}

fn samplers(c: &mut Criterion) {
    let plain = (1.0, 1.0);
    colour_group(
        c,
        "nearest",
        vec![
            (
                "rgba8-256-repeat",
                rgba8(256, 256, Format::Unsigned, Filter::Nearest, Wrap::Repeat),
                scan(-0.5, 1.5, plain, 0.0),
            ),
            (
                "rgba8-300x200-clamp",
                rgba8(300, 200, Format::Unsigned, Filter::Nearest, Wrap::Clamp),
                scan(-0.05, 1.05, plain, 0.0),
            ),
        ],
    );
    colour_group(
        c,
        "bilinear",
        vec![
            (
                "rgba8-256-repeat-fig2",
                rgba8(256, 256, Format::Unsigned, Filter::Bilinear, Wrap::Repeat),
                scan(0.0, 1.0, plain, 0.0),
            ),
            (
                "rgba8-256-repeat-projective",
                rgba8(256, 256, Format::Unsigned, Filter::Bilinear, Wrap::Repeat),
                scan(0.0, 1.0, (0.5, 2.0), 0.0),
            ),
            (
                "rgba8-300x200-clamp",
                rgba8(300, 200, Format::Unsigned, Filter::Bilinear, Wrap::Clamp),
                scan(-0.05, 1.05, plain, 0.0),
            ),
            (
                "rgba8-300x200-repeat",
                rgba8(300, 200, Format::Unsigned, Filter::Bilinear, Wrap::Repeat),
                scan(-0.5, 1.5, plain, 0.0),
            ),
            // Magnified as the peer scenes are (fig2: 8 pixels per texel; clamp: about
            // 6, across the left edge): 16 or 24 texels across a batch row.
            (
                "rgba8-256-repeat-fig2-zoom",
                rgba8(256, 256, Format::Unsigned, Filter::Bilinear, Wrap::Repeat),
                scan(0.3, 0.3625, plain, 0.0),
            ),
            (
                "rgba8-256-repeat-projective-zoom",
                rgba8(256, 256, Format::Unsigned, Filter::Bilinear, Wrap::Repeat),
                scan(0.3, 0.3625, (0.9, 1.1), 0.0),
            ),
            // Rotated spans (the row window of the tuned path): the projective peer's
            // second set, and a steeper one reading three or four rows per 16 lanes.
            (
                "rgba8-256-repeat-projective-rotated",
                rgba8(256, 256, Format::Unsigned, Filter::Bilinear, Wrap::Repeat),
                rotated(256, -26.6, 0.28, (1.0, 1.4)),
            ),
            (
                "rgba8-256-repeat-rotated-steep",
                rgba8(256, 256, Format::Unsigned, Filter::Bilinear, Wrap::Repeat),
                rotated(256, 60.0, 0.21, (1.0, 1.0)),
            ),
            (
                "rgba8-300x200-clamp-zoom",
                rgba8(300, 200, Format::Unsigned, Filter::Bilinear, Wrap::Clamp),
                scan(-0.02, 0.06, plain, 0.0),
            ),
            (
                "unsigned-16-clamp-brdf",
                rgba8(16, 16, Format::Unsigned, Filter::Bilinear, Wrap::Clamp),
                scan(0.0, 1.0, (3.4, 3.9), 0.0),
            ),
            (
                "signed-16-clamp-brdf",
                rgba8(16, 16, Format::Signed, Filter::Bilinear, Wrap::Clamp),
                scan(0.0, 1.0, (3.4, 3.9), 0.0),
            ),
        ],
    );
    colour_group(
        c,
        "trilinear",
        vec![
            (
                "rgba8-1024-repeat-mip",
                rgba8(
                    1024,
                    1024,
                    Format::Unsigned,
                    Filter::Trilinear,
                    Wrap::Repeat,
                ),
                scan(0.0, 9.0 / 4.5, plain, 0.0),
            ),
            (
                // The peer case's spacing: 4.5 level-0 texels from lane to lane.
                "rgba8-1024-repeat-mip-rows",
                rgba8(
                    1024,
                    1024,
                    Format::Unsigned,
                    Filter::Trilinear,
                    Wrap::Repeat,
                ),
                scan(0.0, 4.5 * BATCH as f32 / 1024.0, plain, 0.0),
            ),
            (
                "rgba8-300x200-clamp",
                rgba8(300, 200, Format::Unsigned, Filter::Trilinear, Wrap::Clamp),
                scan(0.0, 1.0, plain, 0.0),
            ),
        ],
    );
    colour_group(
        c,
        "cube",
        vec![
            (
                "bilinear-128",
                env(Shape::Cube, 130, Filter::Bilinear),
                scan(-1.0, 1.0, plain, 0.6),
            ),
            (
                "nearest-128",
                env(Shape::Cube, 130, Filter::Nearest),
                scan(-1.0, 1.0, plain, 0.6),
            ),
        ],
    );
    colour_group(
        c,
        "paraboloid",
        vec![(
            "bilinear-128",
            env(Shape::DualParaboloid, 130, Filter::Bilinear),
            scan(-1.0, 1.0, plain, -0.3),
        )],
    );

    let mut g = c.benchmark_group("sampler/depth");
    g.throughput(Throughput::Elements((BATCHES * BATCH) as u64));
    for (case, wrap) in [
        ("1024-clamp-shadow", Wrap::Clamp),
        ("1024-border", Wrap::Border),
    ] {
        let tex = rgba8(1024, 1024, Format::Depth, Filter::Nearest, wrap);
        let batches = scan(0.1, 0.9, plain, 0.5);
        g.bench_function(BenchmarkId::from_parameter(case), |b| {
            let mut out = [0.0f32; BATCH];
            b.iter(|| {
                for (coords, _) in &batches {
                    tex.sample_depth_lanes(coords.each_ref(), BATCH, &mut out);
                    black_box(&out);
                }
            })
        });
    }
    g.finish();
}

criterion_group!(benches, samplers);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
