//! The `unorm8` sampler precision end to end: the scene field and its errors, `--sampler`
//! on render and bench, naive = vm bit for bit at either precision, and what it changes in
//! a render.

use std::path::{Path, PathBuf};
use std::process::Command;

use texshade_pipeline::texture::Precision;
use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn example(name: &str) -> Scene {
    Scene::load(&root().join("examples/scenes").join(name)).unwrap()
}

fn frame(scene: &Scene, engine: EngineKind, size: (u32, u32)) -> Vec<[f32; 4]> {
    let opts = RenderOptions {
        size: Some(size),
        keep_f32: true,
        engine,
    };
    render(scene, &opts).unwrap().framebuffer.rgba32f.unwrap()
}

fn bits(v: &[[f32; 4]]) -> Vec<[u32; 4]> {
    v.iter().map(|p| p.map(f32::to_bits)).collect()
}

/// The naive engine reads the same unorm8 lookups as the batched VM (one scalar lookup per
/// fragment against the vector kernels), so the oracle test holds at both precisions.
#[test]
fn naive_and_vm_agree_bit_for_bit_under_unorm8() {
    for name in ["peer-fig2.toml", "brdf-trio.toml"] {
        let mut scene = example(name);
        let exact = frame(&scene, EngineKind::Vm, (48, 40));
        scene.set_sampler(Precision::Unorm8);
        let naive = frame(&scene, EngineKind::Naive, (48, 40));
        let vm = frame(&scene, EngineKind::Vm, (48, 40));
        assert_eq!(bits(&naive), bits(&vm), "{name}");
        // The precision changes the picture, a little.
        let diffs: Vec<f32> = exact
            .iter()
            .zip(&vm)
            .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs()))
            .collect();
        let mean = diffs.iter().sum::<f32>() / diffs.len() as f32;
        assert!(
            diffs.iter().any(|&d| d > 0.0),
            "{name}: unorm8 changed nothing"
        );
        assert!(mean < 2.0 / 255.0, "{name}: mean difference {mean}");
    }
}

const SCENE: &str = "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n";

#[test]
fn the_scene_field_names_the_precision() {
    let dir = root().join("examples/scenes");
    let s = Scene::parse(SCENE, &dir, "s.toml").unwrap();
    assert_eq!(s.sampler, Precision::Exact);
    let s = Scene::parse(&format!("sampler = \"unorm8\"\n{SCENE}"), &dir, "s.toml").unwrap();
    assert_eq!(s.sampler, Precision::Unorm8);
    let e = Scene::parse(
        &format!("size = [8, 8]\nsampler = \"fast\"\n{SCENE}"),
        &dir,
        "s.toml",
    )
    .unwrap_err();
    let text = e.render();
    assert!(
        text.contains("sampler") && text.contains("`fast`") && text.contains("exact, unorm8"),
        "{text}"
    );
    assert!(
        text.contains("s.toml:2:"),
        "points at the field's line: {text}"
    );
    let e = Scene::parse(&format!("sampler = 8\n{SCENE}"), &dir, "s.toml").unwrap_err();
    assert!(e.to_string().contains("sampler"), "{e}");
}

fn cli(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_texshade"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn sampler_option_on_render_and_bench() {
    let dir = tempfile::tempdir().unwrap();
    let scene = root().join("examples/scenes/peer-fig2.toml");
    let scene = scene.to_str().unwrap();
    let png = |p: &str| dir.path().join(p).display().to_string();
    let o = cli(
        &[
            "render",
            scene,
            "--size",
            "24x24",
            "-o",
            &png("u.png"),
            "--sampler",
            "unorm8",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = cli(
        &[
            "render",
            scene,
            "--size",
            "24x24",
            "-o",
            &png("e.png"),
            "--sampler",
            "exact",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_ne!(
        std::fs::read(png("u.png")).unwrap(),
        std::fs::read(png("e.png")).unwrap()
    );
    let o = cli(
        &["render", scene, "-o", &png("x.png"), "--sampler", "unorm9"],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("exact, unorm8"));
    assert!(!dir.path().join("x.png").exists());
    let o = cli(
        &[
            "bench",
            scene,
            "--size",
            "16x16",
            "--frames",
            "1",
            "--engine",
            "lowp",
            "--sampler",
            "unorm8",
            "--json",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["sampler"], "unorm8");
    assert_eq!(j["engine"], "lowp");
}

mod lookups {
    //! Every lookup of the example scenes' renders checked against `exact`: an engine on
    //! the highp VM whose inputs sample each texture both ways (the batch and binding are
    //! public, so the inputs are written here against them).

    use std::ops::Range;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::Arc;

    use texshade_compiler::{compile, machine::Machine};
    use texshade_pipeline::batch::{Columns4, FragmentBatch};
    use texshade_pipeline::engine::{Binding, ShadeEngine, ShadeError};
    use texshade_pipeline::texture::Precision;
    use texshade_pipeline::{render_with, RenderOptions, Shading};
    use texshade_vm::exec::{BatchInputs, Coords, Lane, Lanes4, Vm, BATCH};

    use super::example;

    fn rows(cols: Option<&Columns4>, frags: Range<usize>, out: &mut Lanes4) {
        let n = frags.len().min(BATCH);
        for (k, lane) in out.iter_mut().enumerate() {
            match cols.and_then(|c| c[k].get(frags.start..frags.start + n)) {
                Some(src) => lane[..n].copy_from_slice(src),
                None => lane[..n].fill(0.0),
            }
        }
    }

    struct Both<'a> {
        batch: &'a FragmentBatch,
        exact: &'a Binding,
        fast: &'a Binding,
        worst: &'a AtomicU64,
        lookups: &'a AtomicU64,
    }

    impl Both<'_> {
        fn lod(&self, tex: u16, frags: &Range<usize>) -> Option<&[f32]> {
            let lod = self.batch.lod.get(tex as usize)?.as_ref()?;
            lod.get(frags.start..)
        }
    }

    impl BatchInputs for Both<'_> {
        fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
            rows(
                self.batch.coords.get(set as usize).and_then(Option::as_ref),
                frags,
                out,
            )
        }
        fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4) {
            let n = frags.len().min(BATCH);
            let lod = self.lod(tex, &frags);
            let t = &self.exact.textures[tex as usize];
            let Some(view) = self.fast.unorm8(tex as usize) else {
                return t.sample_lanes(coords, n, lod, out);
            };
            // The unorm8 values go on to the VM (so dependent lookups follow them).
            view.sample_lanes(coords, n, lod, out);
            let mut exact = [[0.0; BATCH]; 4];
            t.sample_lanes(coords, n, lod, &mut exact);
            let bound = view.bound();
            for (e, u) in exact.iter().zip(out.iter()) {
                for (e, u) in e[..n].iter().zip(&u[..n]) {
                    if !e.is_finite() {
                        continue;
                    }
                    let d = (e - u).abs();
                    assert!(d <= bound, "texture {tex}: {u} vs exact {e}, bound {bound}");
                    self.worst
                        .fetch_max((d / bound * 1e6) as u64, Ordering::Relaxed);
                }
            }
            self.lookups.fetch_add(n as u64, Ordering::Relaxed);
        }
        fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane) {
            let n = frags.len().min(BATCH);
            self.exact.textures[tex as usize].sample_depth_lanes(coords, n, out)
        }
        fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
            rows(
                self.batch
                    .lights
                    .get(light as usize)
                    .and_then(Option::as_ref),
                frags,
                out,
            )
        }
        fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
            rows(self.batch.color.as_ref(), frags, out)
        }
        fn param(&self, param: u16) -> [f32; 4] {
            self.exact
                .params
                .get(param as usize)
                .copied()
                .unwrap_or([0.0; 4])
        }
    }

    struct Checked {
        vm: Vm,
        exact: Binding,
        fast: Binding,
        worst: Arc<AtomicU64>,
        lookups: Arc<AtomicU64>,
    }

    impl ShadeEngine for Checked {
        fn shade(&self, batch: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
            let inputs = Both {
                batch,
                exact: &self.exact,
                fast: &self.fast,
                worst: &self.worst,
                lookups: &self.lookups,
            };
            Ok(self.vm.run(&inputs, 0..batch.len, &mut out[..batch.len])?)
        }
        fn reads_window(&self) -> bool {
            false
        }
    }

    /// Every texture lookup of the example scenes' renders that the `unorm8` precision
    /// changes is within the stated bound of the exact one. (Not fig6: its R = 16 fits
    /// take minutes in a debug build; its textures are the 8-bit factors of brdf-trio.)
    #[test]
    fn every_example_scene_samples_within_the_bound() {
        let mut checked = 0;
        for name in [
            "peer-fig2.toml",
            "brdf-trio.toml",
            "fig1.toml",
            "fig7.toml",
            "bump-env.toml",
            "shadows-pcf.toml",
            "obj.toml",
        ] {
            let scene = example(name);
            let worst = Arc::new(AtomicU64::new(0));
            let lookups = Arc::new(AtomicU64::new(0));
            let engines: Vec<Box<dyn ShadeEngine>> = scene
                .materials
                .iter()
                .map(|m| {
                    let mut fast = m.binding.clone();
                    fast.set_sampler(Precision::Unorm8);
                    let mut exact = m.binding.clone();
                    exact.set_sampler(Precision::Exact);
                    let c = compile(&exact.program, &Machine::default()).unwrap();
                    Box::new(Checked {
                        vm: Vm::new(&c.bytecode),
                        exact,
                        fast,
                        worst: worst.clone(),
                        lookups: lookups.clone(),
                    }) as Box<dyn ShadeEngine>
                })
                .collect();
            let opts = RenderOptions {
                size: Some((48, 40)),
                ..Default::default()
            };
            render_with(&scene, &Shading::PerFragment(engines), &opts).unwrap();
            if lookups.load(Ordering::Relaxed) > 0 {
                checked += 1;
                // Not vacuous: some lookup comes within sight of the bound.
                let w = worst.load(Ordering::Relaxed) as f64 / 1e6;
                assert!(w > 0.05, "{name}: worst {w} of the bound");
            }
        }
        // peer-fig2's PNGs and the 8-bit BRDF factors of brdf-trio and fig1.
        assert!(checked >= 3, "{checked}");
    }
}

/// Under unorm8 the lowp engine reads the filtered bytes as Q2.13 directly; its image
/// stays within its bound of the highp engine's at the same precision.
#[test]
fn lowp_reads_unorm8_within_its_bound_of_highp() {
    use texshade_pipeline::batched::LowpEngine;
    let mut scene = example("peer-fig2.toml");
    scene.set_sampler(Precision::Unorm8);
    let b = &scene.materials[0].binding;
    assert!((0..4).all(|t| b.unorm8(t).is_some()));
    let bound = LowpEngine::new(b.clone()).unwrap().bound().max_abs_error;
    let hi = frame(&scene, EngineKind::Vm, (64, 64));
    let lo = frame(&scene, EngineKind::Lowp, (64, 64));
    let worst = hi
        .iter()
        .zip(&lo)
        .flat_map(|(a, b)| (0..4).map(move |k| (a[k] - b[k]).abs()))
        .fold(0.0f32, f32::max);
    assert!(worst <= bound, "{worst} > {bound}");
    assert!(worst > 0.0);
}
