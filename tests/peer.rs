//! The peer comparison: examples/scenes/peer-fig2.toml rendered by texshade (vm engine)
//! against the same workload rendered by Mesa's llvmpipe
//! (shared/peers/llvmpipe_fig2.py), per channel: mean and 99th percentile of the absolute
//! difference, in 1/255 steps. Run by hand (it needs the peer's PNG):
//!
//! ```text
//! python3 /work/shared/peers/llvmpipe_fig2.py --size 512 --out /tmp/llvmpipe512.png
//! PEER_PNG=/tmp/llvmpipe512.png cargo test --release --test peer -- --ignored --nocapture
//! ```
//!
//! The size is the peer image's. Targets: mean <= 0.5/255 and p99 <= 3/255 per channel.

use std::path::PathBuf;

use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

/// Mean and 99th percentile of |a - b| per channel (in 1/255 steps), and the maximum.
fn stats(a: &[[u8; 4]], b: &[[u8; 4]]) -> [(f64, u8, u8); 4] {
    std::array::from_fn(|c| {
        let mut hist = [0u64; 256];
        for (p, q) in a.iter().zip(b) {
            hist[p[c].abs_diff(q[c]) as usize] += 1;
        }
        let n: u64 = hist.iter().sum();
        let mean = hist
            .iter()
            .enumerate()
            .map(|(d, &k)| d as f64 * k as f64)
            .sum::<f64>()
            / n.max(1) as f64;
        let (mut seen, mut p99) = (0u64, 0u8);
        for (d, &k) in hist.iter().enumerate() {
            seen += k;
            if seen * 100 >= n * 99 {
                p99 = d as u8;
                break;
            }
        }
        let max = hist.iter().rposition(|&k| k > 0).unwrap_or(0) as u8;
        (mean, p99, max)
    })
}

#[test]
fn stats_count_steps() {
    let a = vec![[0u8, 10, 20, 255]; 100];
    let mut b = a.clone();
    b[0] = [3, 10, 20, 255];
    let s = stats(&a, &b);
    assert!((s[0].0 - 0.03).abs() < 1e-12);
    assert_eq!((s[0].1, s[0].2), (0, 3));
    assert_eq!(s[1], (0.0, 0, 0));
}

#[test]
#[ignore = "needs the llvmpipe image: set PEER_PNG (see the module docs)"]
fn peer_fig2_matches_llvmpipe() {
    let Some(path) = std::env::var_os("PEER_PNG") else {
        panic!("set PEER_PNG to the PNG written by llvmpipe_fig2.py --out");
    };
    let peer = image::open(PathBuf::from(&path))
        .expect("reads the peer PNG")
        .into_rgba8();
    let (w, h) = peer.dimensions();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("examples/scenes/peer-fig2.toml")).unwrap();
    let opts = RenderOptions {
        size: Some((w, h)),
        keep_f32: false,
        engine: EngineKind::Vm,
    };
    let fb = render(&scene, &opts).expect("renders").framebuffer;
    // The framebuffer is bottom row first; the PNG top row first.
    let peer_rows: Vec<[u8; 4]> = (0..h)
        .rev()
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| peer.get_pixel(x, y).0)
        .collect();
    let s = stats(&fb.rgba8, &peer_rows);
    println!("peer fig2 {w}x{h}, texshade vm vs llvmpipe, |difference| in 1/255 steps:");
    let mut ok = true;
    for (c, (mean, p99, max)) in "RGBA".chars().zip(s) {
        println!("  {c}: mean {mean:.4}  p99 {p99}  max {max}");
        ok &= mean <= 0.5 && p99 <= 3;
    }
    assert!(ok, "targets: mean <= 0.5, p99 <= 3 per channel");
}
