//! The rasteriser's tests: coverage, interpolation, depth, and every compiled copy of
//! the band loop against the portable one.

use glam::Vec4;

use super::setup::{setup, setup_columns, ClipVertex};
use super::*;
use crate::batch::FragmentBatch;

struct Ones;
impl ShadeEngine for Ones {
    fn shade(&self, b: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
        for (i, o) in out.iter_mut().enumerate() {
            *o = b.coord(0, i);
        }
        Ok(())
    }
}

fn material<'a>(
    engine: &'a dyn ShadeEngine,
    needs: &'a Needs,
    layout: &'a Layout,
) -> RasterMaterial<'a> {
    RasterMaterial {
        engine,
        needs,
        layout,
        textures: 0,
        lod_textures: vec![],
    }
}

/// Screen-space triangles given in pixels (w = 1), varyings (1, 0, 0, 1).
fn mesh_px(width: u32, height: u32, pts: &[[f32; 2]], tris: Vec<[u32; 3]>) -> ClipMesh {
    ClipMesh {
        clip: pts
            .iter()
            .map(|p| {
                Vec4::new(
                    p[0] / width as f32 * 2.0 - 1.0,
                    p[1] / height as f32 * 2.0 - 1.0,
                    0.0,
                    1.0,
                )
            })
            .collect(),
        varyings: pts.iter().flat_map(|_| [1.0, 0.0, 0.0, 1.0]).collect(),
        triangles: tris,
    }
}

fn needs0() -> (Needs, Layout) {
    let needs = Needs {
        coord_sets: vec![0],
        ..Needs::default()
    };
    let layout = needs.layout();
    (needs, layout)
}

/// Count how many of the given meshes cover each pixel (one draw each, no depth win:
/// each mesh drawn alone into its own framebuffer).
fn coverage(width: u32, height: u32, meshes: &[ClipMesh]) -> Vec<u32> {
    let (needs, layout) = needs0();
    let mut count = vec![0u32; (width * height) as usize];
    for m in meshes {
        let draws = [Draw {
            mesh: m,
            material: 0,
        }];
        let (fb, _) = draw(
            width,
            height,
            [0.0; 4],
            false,
            &draws,
            &[material(&Ones, &needs, &layout)],
        )
        .unwrap();
        for (c, p) in count.iter_mut().zip(&fb.rgba8) {
            *c += (p[0] == 255) as u32;
        }
    }
    count
}

#[test]
fn shared_edges_are_watertight() {
    // A fan of triangles around a centre placed exactly on pixel centres and edges.
    let (w, h) = (16, 16);
    let centre = [8.5, 8.0];
    let ring: Vec<[f32; 2]> = (0..12)
        .map(|k| {
            let a = k as f32 / 12.0 * std::f32::consts::TAU;
            [8.0 + 9.0 * a.cos(), 8.0 + 9.0 * a.sin()]
        })
        .collect();
    let mut meshes = Vec::new();
    for k in 0..12 {
        let tri = [centre, ring[k], ring[(k + 1) % 12]];
        // Alternate the winding: the fill rule must not depend on it.
        let t = if k % 2 == 0 { [0, 1, 2] } else { [0, 2, 1] };
        meshes.push(mesh_px(w, h, &tri, vec![t]));
    }
    let count = coverage(w, h, &meshes);
    assert!(count.iter().all(|&c| c <= 1), "{count:?}");
    // Every pixel inside the inscribed circle of the 12-gon (radius 8.69) exactly once.
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f32 + 0.5 - 8.0, y as f32 + 0.5 - 8.0);
            if dx.hypot(dy) < 8.6 {
                assert_eq!(count[(y * w + x) as usize], 1, "pixel ({x}, {y})");
            }
        }
    }
    // Two triangles splitting a square along its diagonal through pixel centres.
    let sq = [[2.5, 2.5], [10.5, 2.5], [10.5, 10.5], [2.5, 10.5]];
    let a = mesh_px(w, h, &sq, vec![[0, 1, 2]]);
    let b = mesh_px(w, h, &sq, vec![[0, 2, 3]]);
    let count = coverage(w, h, &[a, b]);
    assert!(count.iter().all(|&c| c <= 1));
    // Top-left rule on the square's boundary through pixel centres: the left edge
    // (x = 2.5) and the top edge (y = 10.5) are in, the right and bottom are out.
    let covered: u32 = count.iter().sum();
    assert_eq!(covered, 8 * 8);
    assert_eq!(count[(10 * w + 2) as usize], 1);
    assert_eq!(count[(2 * w + 2) as usize], 0);
    assert_eq!(count[(10 * w + 10) as usize], 0);
}

#[test]
fn perspective_correct_interpolation_matches_hand_computation() {
    // Vertices with w = 1, 2, 4 and attribute 0, 1, 2 at pixel centres of a 4x4 target.
    // Pixel (1, 1): screen barycentrics l = (0.5, 0.25, 0.25) by construction below.
    let (width, height) = (4u32, 4u32);
    let screen = [[0.5f32, 0.5], [4.5, 0.5], [0.5, 4.5]];
    let ws = [1.0f32, 2.0, 4.0];
    let clip: Vec<Vec4> = screen
        .iter()
        .zip(ws)
        .map(|(p, w)| {
            Vec4::new(
                (p[0] / width as f32 * 2.0 - 1.0) * w,
                (p[1] / height as f32 * 2.0 - 1.0) * w,
                0.0,
                w,
            )
        })
        .collect();
    let mesh = ClipMesh {
        clip,
        varyings: vec![0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0],
        triangles: vec![[0, 1, 2]],
    };
    let (needs, layout) = needs0();
    struct Capture;
    impl ShadeEngine for Capture {
        fn shade(&self, b: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
            for (i, o) in out.iter_mut().enumerate() {
                *o = [b.coord(0, i)[0] / 2.0, 0.0, 0.0, 1.0];
            }
            Ok(())
        }
    }
    let (fb, _) = draw(
        width,
        height,
        [0.0; 4],
        true,
        &[Draw {
            mesh: &mesh,
            material: 0,
        }],
        &[material(&Capture, &needs, &layout)],
    )
    .unwrap();
    // Pixel (1, 1), centre (1.5, 1.5): l = (1/2, 1/4, 1/4), so
    // a = (1/4 * 1/2 + 1/4 * 2/4) / (1/2 + 1/4 / 2 + 1/4 / 4) = 0.25 / 0.6875 = 4/11.
    let f = fb.rgba32f.as_ref().unwrap();
    let got = f[4 + 1][0] * 2.0;
    assert!((got - 4.0 / 11.0).abs() < 1e-6, "{got}");
    // Pixel (0, 1), centre (0.5, 1.5) on the (left, so included) edge: l = (3/4, 0, 1/4),
    // a = (1/4 * 2/4) / (3/4 + 1/4 / 4) = 2/13. Screen-linear would give 1/2.
    let got = f[4][0] * 2.0;
    assert!((got - 2.0 / 13.0).abs() < 1e-6, "{got}");
}

#[test]
fn row_spans_are_the_pixels_the_edge_test_accepts() {
    // Pseudo-random triangles (snapped coordinates, both windings, edges through
    // pixel centres): the span of every row is exactly the per-pixel fill-rule test.
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = |m: i64| {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 33) as i64).rem_euclid(m)
    };
    let mut tested = 0;
    for _ in 0..400 {
        let grid = if next(2) == 0 { HALF } else { 1 };
        let p = |next: &mut dyn FnMut(i64) -> i64| ClipVertex {
            pos: Vec4::new(
                (next(24 * ONE / grid) * grid) as f32 / (ONE as f32 * 8.0) - 1.5,
                (next(24 * ONE / grid) * grid) as f32 / (ONE as f32 * 8.0) - 1.5,
                0.0,
                1.0,
            ),
            vary: vec![],
        };
        let vs = [p(&mut next), p(&mut next), p(&mut next)];
        let Some(t) = setup([&vs[0], &vs[1], &vs[2]], 16, 16, 0) else {
            continue;
        };
        let step = t.edge_steps();
        let (x0, x1) = (t.bbox[0], t.bbox[2]);
        for y in t.bbox[1]..=t.bbox[3] {
            let span = t.row_span(t.edges(x0, y), step, x1 - x0);
            for x in x0..=x1 {
                let e = t.edges(x, y);
                let inside = (0..3).all(|i| e[i] + t.bias[i] > 0);
                let j = x - x0;
                let in_span = span.is_some_and(|(a, b)| a <= j && j <= b);
                assert_eq!(inside, in_span, "pixel ({x}, {y}) of {:?}", t.v);
                tested += 1;
            }
        }
    }
    assert!(tested > 1000);
}

#[test]
fn degenerate_and_non_finite_triangles_draw_nothing() {
    let (w, h) = (8, 8);
    let line = mesh_px(w, h, &[[1.0, 1.0], [5.0, 5.0], [3.0, 3.0]], vec![[0, 1, 2]]);
    let mut nan = mesh_px(w, h, &[[1.0, 1.0], [5.0, 1.0], [3.0, 6.0]], vec![[0, 1, 2]]);
    nan.clip[1].x = f32::NAN;
    let mut behind = mesh_px(w, h, &[[1.0, 1.0], [5.0, 1.0], [3.0, 6.0]], vec![[0, 1, 2]]);
    for c in &mut behind.clip {
        *c = -*c; // w < 0: entirely behind the eye
    }
    let count = coverage(w, h, &[line, nan, behind]);
    assert!(count.iter().all(|&c| c == 0));
}

#[test]
fn progress_reports_add_up_to_the_tiles() {
    use std::sync::atomic::{AtomicU64, Ordering};
    let (w, h) = (100, 70);
    let m = mesh_px(
        w,
        h,
        &[[1.0, 1.0], [90.0, 5.0], [30.0, 60.0]],
        vec![[0, 1, 2]],
    );
    let (needs, layout) = needs0();
    let done = AtomicU64::new(0);
    let draws = [Draw {
        mesh: &m,
        material: 0,
    }];
    let mats = [material(&Ones, &needs, &layout)];
    let (fb, _) = draw_observed(w, h, [0.0; 4], false, &draws, &mats, &|k| {
        done.fetch_add(k, Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(done.into_inner(), tile_count(w, h));
    assert_eq!(tile_count(w, h), 4 * 3);
    let (plain, _) = draw(w, h, [0.0; 4], false, &draws, &mats).unwrap();
    assert_eq!(fb.rgba8, plain.rgba8);
}

#[test]
fn depth_test_keeps_the_nearest() {
    let (w, h) = (4, 4);
    let full = [[-1.0f32, -1.0], [3.0, -1.0], [-1.0, 3.0]];
    let mk = |z: f32, v: f32| ClipMesh {
        clip: full.iter().map(|p| Vec4::new(p[0], p[1], z, 1.0)).collect(),
        varyings: vec![v, 0.0, 0.0, 1.0, v, 0.0, 0.0, 1.0, v, 0.0, 0.0, 1.0],
        triangles: vec![[0, 1, 2]],
    };
    let near = mk(-0.5, 0.25);
    let far = mk(0.5, 1.0);
    let (needs, layout) = needs0();
    let draws = [
        Draw {
            mesh: &near,
            material: 0,
        },
        Draw {
            mesh: &far,
            material: 0,
        },
    ];
    let (fb, stats) = draw(
        w,
        h,
        [0.0; 4],
        false,
        &draws,
        &[material(&Ones, &needs, &layout)],
    )
    .unwrap();
    assert!(fb.rgba8.iter().all(|p| p[0] == 64), "{:?}", fb.rgba8);
    assert_eq!(stats.fragments, 16);
}

/// Records every row it is given (window position, coordinates, light, LOD, as bits)
/// and shades it with a mix of them, so that any difference in any column shows.
struct Probe(std::sync::Mutex<Vec<Vec<u32>>>);

impl ShadeEngine for Probe {
    fn shade(&self, b: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
        let mut rows = self.0.lock().unwrap();
        for (i, o) in out.iter_mut().enumerate() {
            let (c, l) = (b.coord(0, i), b.light(0, i));
            let mut row = vec![b.y[i], b.x[i], b.depth[i].to_bits()];
            row.extend(c.iter().chain(&l).map(|v| v.to_bits()));
            row.push(b.texture_lod(0, i).to_bits());
            rows.push(row);
            *o = [c[0] + l[0], c[1] * l[1], c[3], b.texture_lod(0, i) * 0.1];
        }
        Ok(())
    }
}

/// Overlapping triangles at different depths on a size with partial tiles: perspective
/// ones (w from 1 to 3) and screen-aligned ones, two materials (one reading a coordinate
/// set and a light with a mipmapped texture's LOD, one reading the set only), varyings
/// varying per vertex.
fn probe_scene() -> (u32, u32, Vec<ClipMesh>) {
    let (w, h) = (77u32, 45u32);
    let mut seed = 0x853c_49e6_748f_ea9bu64;
    let mut next = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut meshes = Vec::new();
    for k in 0..8 {
        let (mut clip, mut varyings) = (Vec::new(), Vec::new());
        for _ in 0..3 {
            let cw = if k % 2 == 0 { 1.0 + 2.0 * next() } else { 1.0 };
            let p = Vec4::new(
                next() * 2.6 - 1.3,
                next() * 2.6 - 1.3,
                next() * 1.8 - 0.9,
                1.0,
            );
            clip.push(Vec4::new(p.x * cw, p.y * cw, p.z * cw, cw));
            varyings.extend((0..8).map(|_| next() * 4.0 - 1.0));
        }
        meshes.push(ClipMesh {
            clip,
            varyings,
            triangles: vec![[0, 1, 2]],
        });
    }
    (w, h, meshes)
}

#[test]
fn every_band_copy_gives_the_portable_bits() {
    let (w, h, meshes) = probe_scene();
    let lit = Needs {
        coord_sets: vec![0],
        lights: vec![0],
        lod: vec![(texshade_vm::TexId(0), 0)],
        ..Needs::default()
    };
    let plain = Needs {
        coord_sets: vec![0, 1],
        ..Needs::default()
    };
    let (lit_layout, plain_layout) = (lit.layout(), plain.layout());
    let run = |isa: Isa| {
        let (a, b) = (Probe(Default::default()), Probe(Default::default()));
        let mats = [
            RasterMaterial {
                textures: 1,
                lod_textures: vec![(0, 0, 64, 32)],
                ..material(&a, &lit, &lit_layout)
            },
            material(&b, &plain, &plain_layout),
        ];
        let draws: Vec<Draw> = meshes
            .iter()
            .enumerate()
            .map(|(k, mesh)| Draw {
                mesh,
                material: k % 2,
            })
            .collect();
        let surface = Surface {
            width: w,
            height: h,
            clear: [0.25; 4],
            keep_f32: true,
        };
        let mut fb = Framebuffer::default();
        let drawing = Drawing {
            draws: &draws,
            materials: &mats,
            per_thread: &[],
        };
        let stats = draw_isa(isa, &mut fb, &surface, &drawing, &|_| {}).unwrap();
        let mut rows = [a, b].map(|p| p.0.into_inner().unwrap());
        rows.iter_mut().for_each(|r| r.sort());
        (fb, stats, rows)
    };
    let (fb, stats, rows) = run(Isa::Portable);
    assert!(stats.fragments > 1000, "{stats:?}");
    assert!(rows.iter().all(|r| r.len() > 300));
    for isa in [Isa::Avx2, Isa::Avx512] {
        if !isa.available() {
            continue;
        }
        let (fb2, stats2, rows2) = run(isa);
        assert_eq!(stats2, stats, "{isa:?}");
        assert_eq!(rows2, rows, "{isa:?}");
        assert_eq!(fb2.rgba8, fb.rgba8, "{isa:?}");
        let bits = |f: &Framebuffer| -> Vec<[u32; 4]> {
            let f = f.rgba32f.as_ref().unwrap();
            f.iter().map(|c| c.map(f32::to_bits)).collect()
        };
        assert_eq!(bits(&fb2), bits(&fb), "{isa:?}");
    }
}

#[test]
fn cut_spans_interpolate_as_whole_ones() {
    let (_, _, meshes) = probe_scene();
    let needs = Needs {
        coord_sets: vec![0],
        lights: vec![0],
        lod: vec![(texshade_vm::TexId(0), 0)],
        ..Needs::default()
    };
    let layout = needs.layout();
    let mat = RasterMaterial {
        textures: 1,
        lod_textures: vec![(0, 0, 64, 32)],
        ..material(&Ones, &needs, &layout)
    };
    let mut tested = 0;
    for m in &meshes {
        let vertex = |i: usize| ClipVertex {
            pos: m.clip[i],
            vary: m.varyings[i * 8..(i + 1) * 8].to_vec(),
        };
        let vs = [vertex(0), vertex(1), vertex(2)];
        let cols = span::columns(&mat);
        let offs: Vec<usize> = cols.iter().map(span::Column::offset).collect();
        let Some(t) = setup_columns([&vs[0], &vs[1], &vs[2]], 77, 45, &offs) else {
            continue;
        };
        let (x, y) = (t.bbox[0], (t.bbox[1] + t.bbox[3]) / 2);
        let n = 29;
        let span = |j0, n| span::Span { x, y, j0, n };
        let mut whole = span::Fill::new(&mat, &cols, 64);
        whole.push_span(&t, &mat, true, span(0, n));
        let mut cut = span::Fill::new(&mat, &cols, 64);
        for (j0, k) in [(0, 5), (5, 1), (6, 16), (22, 7)] {
            cut.push_span(&t, &mat, true, span(j0, k));
            // A look at the batch between spans does not change it.
            assert_eq!(cut.batch().len, (j0 + k) as usize);
        }
        let whole = whole.batch().clone();
        assert_eq!(format!("{whole:?}"), format!("{:?}", cut.batch()));
        assert_eq!(whole.len, n as usize);
        // Every column the material reads is there, one row per pixel; with the planes
        // of every component (`setup`), each column is the plane of its offset.
        let all = setup([&vs[0], &vs[1], &vs[2]], 77, 45, 0).unwrap();
        assert_eq!(all.planes.len(), 8);
        let coords = whole.coords[0].as_ref().unwrap();
        let lights = whole.lights[0].as_ref().unwrap();
        for (col, &off) in coords.iter().chain(lights.iter()).zip(&offs) {
            assert_eq!(col.len(), n as usize);
            let p = all.planes[off];
            let (b, s) = p.at(all.origin, x, y);
            if all.affine {
                assert_eq!(col[3].to_bits(), (b + s * 3.0).to_bits(), "offset {off}");
            }
        }
        cut.clear();
        assert_eq!(cut.len(), 0);
        assert!(cut.batch().coords[0].as_ref().unwrap()[0].is_empty());
        tested += 1;
    }
    assert!(tested >= 4);
}

#[test]
fn uniform_components_are_the_per_pixel_values() {
    // Constant varyings (signed zeros, ordinary values, a huge one) on affine triangles:
    // where setup knows the value, it is the bits of the plane at every pixel.
    let vary = [0.0f32, -0.0, 1.5, -3.25, 1e30, 0.1, -0.0, 7.0];
    let (_, _, meshes) = probe_scene();
    let mut known = 0;
    for m in meshes.iter().filter(|m| m.clip.iter().all(|c| c.w == 1.0)) {
        let vertex = |i: usize| ClipVertex {
            pos: m.clip[i],
            vary: vary.to_vec(),
        };
        let vs = [vertex(0), vertex(1), vertex(2)];
        let Some(t) = setup([&vs[0], &vs[1], &vs[2]], 77, 45, 0) else {
            continue;
        };
        assert!(t.affine);
        for (p, u) in t.planes.iter().zip(&t.uniform) {
            let Some(u) = u else { continue };
            known += 1;
            for y in t.bbox[1]..=t.bbox[3] {
                for x in t.bbox[0]..=t.bbox[2] {
                    assert_eq!(p.at(t.origin, x, y).0.to_bits(), u.to_bits());
                }
            }
        }
        // The zeros are left to the spans.
        assert!(t.uniform[0].is_none() && t.uniform[1].is_none());
    }
    assert!(known >= 10, "{known}");
}

#[test]
fn a_kept_framebuffer_gives_the_fresh_images() {
    // One framebuffer drawn into again and again: sizes growing and shrinking (partial
    // tiles, one pixel), empty scenes, other clear colours, the f32 copy asked for and
    // not; each frame must equal a fresh draw, whatever the previous frame left.
    let (_, _, meshes) = probe_scene();
    let plain = Needs {
        coord_sets: vec![0, 1],
        ..Needs::default()
    };
    let layout = plain.layout();
    let frames: [(u32, u32, usize, [f32; 4], bool); 8] = [
        (77, 45, 8, [0.25, 0.5, 0.75, 1.0], true),
        (77, 45, 3, [0.0; 4], false),
        (33, 70, 8, [1.0, 0.0, 0.0, 0.5], true),
        (1, 1, 8, [0.5; 4], true),
        (100, 64, 0, [0.1, 0.2, 0.3, 0.4], false),
        (100, 64, 5, [0.0; 4], true),
        (64, 32, 8, [0.9; 4], false),
        (77, 45, 8, [0.25, 0.5, 0.75, 1.0], true),
    ];
    let mut kept = Framebuffer::default();
    for (w, h, k, clear, keep_f32) in frames {
        let engine = Probe(Default::default());
        let mats = [material(&engine, &plain, &layout)];
        let draws: Vec<Draw> = meshes[..k]
            .iter()
            .map(|mesh| Draw { mesh, material: 0 })
            .collect();
        let (fresh, fresh_stats) = draw(w, h, clear, keep_f32, &draws, &mats).unwrap();
        let surface = Surface {
            width: w,
            height: h,
            clear,
            keep_f32,
        };
        let stats = draw_into(&mut kept, &surface, &draws, &mats, &[], &|_| {}).unwrap();
        assert_eq!(stats, fresh_stats, "{w}x{h}");
        assert_eq!((kept.width, kept.height), (w, h));
        assert_eq!(kept.rgba8, fresh.rgba8, "{w}x{h}, {k} triangles");
        let bits = |f: &Framebuffer| {
            f.rgba32f
                .as_ref()
                .map(|f| f.iter().map(|c| c.map(f32::to_bits)).collect::<Vec<_>>())
        };
        assert_eq!(bits(&kept), bits(&fresh), "{w}x{h}, {k} triangles");
        assert_eq!(fresh.rgba32f.is_some(), keep_f32);
        // The clear colour where nothing is drawn, and some shaded pixels otherwise.
        let c8 = clear.map(crate::framebuffer::quantise);
        if k == 0 {
            assert!(kept.rgba8.iter().all(|&p| p == c8));
        } else if w > 1 {
            assert!(kept.rgba8.iter().any(|&p| p != c8), "{w}x{h}");
        }
    }
}

/// Shades as [`Ones`] and records the rayon thread of every call.
struct Tagged(std::sync::Mutex<std::collections::BTreeSet<Option<usize>>>);

impl ShadeEngine for Tagged {
    fn shade(&self, b: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
        self.0.lock().unwrap().insert(rayon::current_thread_index());
        Ones.shade(b, out)
    }
}

#[test]
fn each_thread_shades_with_its_own_engine() {
    let (w, h, meshes) = probe_scene();
    let needs = Needs {
        coord_sets: vec![0, 1],
        ..Needs::default()
    };
    let layout = needs.layout();
    let draws: Vec<Draw> = meshes
        .iter()
        .map(|mesh| Draw { mesh, material: 0 })
        .collect();
    let (shared, unused) = (Tagged(Default::default()), Tagged(Default::default()));
    let mats = [material(&shared, &needs, &layout)];
    let mats_copied = [material(&unused, &needs, &layout)];
    let surface = Surface {
        width: w * 4,
        height: h * 4,
        clear: [0.5; 4],
        keep_f32: true,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let copies = [Tagged(Default::default()), Tagged(Default::default())];
    let per_thread: Vec<Vec<&dyn ShadeEngine>> = copies.iter().map(|c| vec![c as _]).collect();
    let (mut alone, mut split) = (Framebuffer::default(), Framebuffer::default());
    let (a, b) = pool.install(|| {
        let a = draw_into(&mut alone, &surface, &draws, &mats, &[], &|_| {}).unwrap();
        let b = draw_into(
            &mut split,
            &surface,
            &draws,
            &mats_copied,
            &per_thread,
            &|_| {},
        )
        .unwrap();
        (a, b)
    });
    assert_eq!(a, b);
    assert!(alone == split, "the copies gave other pixels");
    assert!(a.fragments > 1000, "{a:?}");
    // The shared engine served every call of the first draw and none of the second; each
    // copy only its own thread.
    assert!(!shared.0.into_inner().unwrap().is_empty());
    assert!(unused.0.into_inner().unwrap().is_empty());
    let mut used = 0;
    for (k, c) in copies.into_iter().enumerate() {
        let t = c.0.into_inner().unwrap();
        assert!(t.iter().all(|&i| i == Some(k)), "copy {k} ran on {t:?}");
        used += t.len();
    }
    assert!(used > 0);
}
