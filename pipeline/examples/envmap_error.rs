//! The error of prefiltered environment-map lookups against the exact lobe integral, as a
//! function of layout, face size and lobe exponent (the table in docs/glossy.md):
//!
//! ```sh
//! cargo run --release -p texshade-pipeline --example envmap_error
//! ```
//!
//! Directions: 20000 fixed pseudo-random points uniform on the sphere. Errors are per
//! channel over R, G, B of the `day` sky (radiance up to 4 in the sun, about 0.2 to 1
//! elsewhere); texels are the map's total stored texels including borders.

use std::time::Instant;

use glam::DVec3;
use texshade_pipeline::envmap::{sample_direction, EnvLayout, EnvSpec, Sky};
use texshade_pipeline::texture::Filter;

fn directions(n: usize) -> Vec<DVec3> {
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let z = 2.0 * next() - 1.0;
            let phi = std::f64::consts::TAU * next();
            let r = (1.0 - z * z).max(0.0).sqrt();
            DVec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

fn main() {
    let sky = Sky::day();
    let dirs = directions(20_000);
    let exponents = [1.0, 10.0, 100.0, 1000.0];
    let exact: Vec<Vec<[f64; 3]>> = exponents
        .iter()
        .map(|&e| dirs.iter().map(|&d| sky.lobe(d, e)).collect())
        .collect();
    println!("| layout | face n | texels | e | RMSE | max | build ms |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for layout in [EnvLayout::Cube, EnvLayout::DualParaboloid] {
        for n in [16u32, 32, 64, 128] {
            for (k, &e) in exponents.iter().enumerate() {
                let t0 = Instant::now();
                let tex = EnvSpec {
                    sky: sky.clone(),
                    layout,
                    size: n,
                    exponent: Some(e),
                    filter: Filter::Bilinear,
                }
                .build()
                .expect("valid spec");
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                let (mut sq, mut max, mut count) = (0.0f64, 0.0f64, 0usize);
                for (d, want) in dirs.iter().zip(&exact[k]) {
                    let got = sample_direction(&tex, *d);
                    for c in 0..3 {
                        let err = (got[c] as f64 - want[c]).abs();
                        sq += err * err;
                        max = max.max(err);
                        count += 1;
                    }
                }
                let name = match layout {
                    EnvLayout::Cube => "cube",
                    _ => "dual-paraboloid",
                };
                println!(
                    "| {name} | {n} | {} | {e} | {:.2e} | {:.2e} | {ms:.0} |",
                    tex.width() * tex.height(),
                    (sq / count as f64).sqrt(),
                    max
                );
            }
        }
    }
}
