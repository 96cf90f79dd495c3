//! Separable BRDF approximations end to end: models, fit errors, encoding, shaders run
//! by the vm against the reconstruction, and the error at grazing angles.

use std::sync::OnceLock;

use glam::DVec3;
use texshade_compiler::front::parse;
use texshade_pipeline::brdf::encode::{decode_byte, Encoded};
use texshade_pipeline::brdf::factor::{error_by_theta, FitOptions};
use texshade_pipeline::brdf::shader::{generate, texture_name, Factored, Form};
use texshade_pipeline::brdf::{fit, Brdf, Fit};
use texshade_pipeline::texture::{Filter, Format, Texture, Wrap};
use texshade_vm::{run, ConstantInputs, Limits, Program};

fn models() -> [Brdf; 3] {
    [
        Brdf::default_ward(),
        Brdf::default_cook_torrance(),
        Brdf::default_brushed(),
    ]
}

fn small(terms: usize) -> FitOptions {
    FitOptions {
        resolution: 12,
        terms,
        cap: 4.0,
        // Fewer imputation rounds than the default keeps the debug-build SVDs quick.
        impute: 4,
        ..FitOptions::default()
    }
}

fn fit_small(brdf: &Brdf, terms: usize) -> Fit {
    fit(brdf, &small(terms)).expect("the small fit runs")
}

/// The three models at R = 12, N = 5, fitted once for all the tests of this binary.
fn fitted() -> &'static [Fit] {
    static FITS: OnceLock<Vec<Fit>> = OnceLock::new();
    FITS.get_or_init(|| models().iter().map(|b| fit_small(b, 5)).collect())
}

fn dir(theta: f64, phi: f64) -> DVec3 {
    DVec3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    )
}

#[test]
fn report_fit_errors() {
    for (brdf, f) in models().iter().zip(fitted()) {
        for r in &f.reports {
            eprintln!(
                "{} N={} relative={:.4} rmse={:.4} relative_all={:.4}",
                brdf.name(),
                r.terms,
                r.relative,
                r.rmse,
                r.relative_all
            );
        }
        for bin in error_by_theta(&f.table, &f.factors, 1, 6) {
            eprintln!("  N=1 {:?}", bin);
        }
        for bin in error_by_theta(&f.table, &f.factors, 5, 6) {
            eprintln!("  N=5 {:?}", bin);
        }
    }
}

#[test]
fn never_nan_and_zero_outside_the_domain() {
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        // xorshift: a fixed, reproducible sweep of directions.
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let special = [
        DVec3::ZERO,
        DVec3::X,
        DVec3::new(0.0, 0.0, 1e-300),
        DVec3::new(1.0, 0.0, 1e-9),
        DVec3::new(f64::NAN, 0.0, 1.0),
        DVec3::new(0.0, f64::INFINITY, 1.0),
        dir(89.999f64.to_radians(), 0.3),
        dir(90f64.to_radians(), 1.0),
    ];
    for brdf in models() {
        for a in special {
            for b in special {
                let f = brdf.eval(a, b);
                assert!(f.is_finite() && f >= 0.0, "{} {a} {b}: {f}", brdf.name());
            }
        }
        for _ in 0..2000 {
            let wo = dir(next() * std::f64::consts::PI, next() * 6.3);
            let wi = dir(next() * std::f64::consts::PI, next() * 6.3);
            let f = brdf.eval(wo, wi);
            assert!(f.is_finite() && f >= 0.0, "{} {wo} {wi}: {f}", brdf.name());
            if wo.z <= 0.0 || wi.z <= 0.0 {
                assert_eq!(f, 0.0, "below the horizon");
            }
            // w_I = -w_O has no half vector: one of the two is below the horizon.
            assert_eq!(brdf.eval(wo, -wo), 0.0);
            // Grazing but above: large, yet finite.
            let g = brdf.eval(dir(std::f64::consts::FRAC_PI_2 - 1e-7, next() * 6.3), wi);
            assert!(g.is_finite() && g >= 0.0);
        }
    }
}

#[test]
fn fit_error_falls_as_terms_are_added() {
    for (brdf, f) in models().iter().zip(fitted()) {
        assert_eq!(f.reports.len(), 5);
        for w in f.reports.windows(2) {
            assert!(
                w[1].relative < w[0].relative,
                "{}: {:?} then {:?}",
                brdf.name(),
                w[0],
                w[1]
            );
            assert!(w[1].relative_all <= w[0].relative_all + 1e-12);
            assert!(w[1].rmse < w[0].rmse);
        }
        assert!(
            f.reports[4].relative < 0.15,
            "{}: {:?}",
            brdf.name(),
            f.reports[4]
        );
    }
}

/// Constant inputs for one fragment whose `(s, t)` lands on texel `row` and `(u, v)` on
/// texel `col` of every factor texture of `brdfs`.
fn inputs_at(
    program: &Program,
    brdfs: &[(&str, &Encoded)],
    row: usize,
    col: usize,
    light: [f32; 4],
    surface: &[(&str, [f32; 4])],
) -> ConstantInputs {
    let mut textures = vec![[0.0; 4]; program.textures.len()];
    for (prefix, enc) in brdfs {
        for (i, t) in enc.terms.iter().enumerate() {
            let g = decode_byte(t.g[row], t.signed);
            let h = decode_byte(t.h[col], t.signed);
            for (name, v) in [
                (texture_name(prefix, 'g', i), g),
                (texture_name(prefix, 'h', i), h),
            ] {
                if let Some(id) = program.find_texture(&name) {
                    textures[id.0 as usize] = [v, v, v, 1.0];
                }
            }
        }
    }
    for (name, v) in surface {
        if let Some(id) = program.find_texture(name) {
            textures[id.0 as usize] = *v;
        }
    }
    ConstantInputs {
        textures,
        lights: vec![light],
        ..Default::default()
    }
}

fn parses_back(text: &str) {
    let (parsed, _) = parse(text, &Limits::default()).expect("generated text parses");
    assert_eq!(parsed.to_string(), text, "the text form is stable");
}

const LIGHT: [f32; 4] = [0.125, 0.3, 0.7, 1.0];

/// Checks the vm's colour against `E * value` (quantised, f32-level agreement) and against
/// `E * exact` within `E * bound`; clamping to [0, 1] as the fragment does.
fn check_colour(rgba: [f32; 4], value: f64, exact: f64, bound: f64) {
    for c in 0..3 {
        let e = LIGHT[c] as f64;
        let want = (e * value).clamp(0.0, 1.0);
        let got = rgba[c] as f64;
        assert!(
            (got - want).abs() <= 1e-5 * want.max(1.0),
            "{got} vs {want}"
        );
        let ideal = (e * exact).clamp(0.0, 1.0);
        assert!(
            (got - ideal).abs() <= e * bound + 1e-5,
            "{got} vs exact {ideal}"
        );
    }
}

#[test]
fn separable_and_diffuse_shaders_reproduce_the_reconstruction() {
    for f in fitted() {
        let side = f.table.side();
        for terms in 1..=5 {
            let brdf_tex = Factored {
                prefix: "m",
                encoded: &f.encoded,
                terms,
            };
            let plain = generate("brdf", &Form::Separable(brdf_tex)).expect("plain shader");
            let diffuse = generate(
                "brdf_diffuse",
                &Form::Diffuse {
                    brdf: brdf_tex,
                    texture: "diffuse",
                    exponent: -2,
                },
            )
            .expect("diffuse shader");
            parses_back(&plain.text);
            parses_back(&diffuse.text);
            let mut enc = f.encoded.clone();
            enc.terms.truncate(terms);
            let bound = enc.quantisation_bound() + 1e-5;
            for row in (0..side).step_by(5) {
                for col in (0..side).step_by(7) {
                    let value = f.encoded.reconstruct(terms, row, col);
                    let exact = f.factors.reconstruct(terms, row, col);
                    let d = [0.6, 0.6, 0.6, 1.0];
                    let inputs = inputs_at(
                        &plain.program,
                        &[("m", &enc)],
                        row,
                        col,
                        LIGHT,
                        &[("diffuse", d)],
                    );
                    let rgba = run(&plain.program, &inputs).expect("runs").0;
                    check_colour(rgba, value, exact, bound);
                    let inputs = inputs_at(
                        &diffuse.program,
                        &[("m", &enc)],
                        row,
                        col,
                        LIGHT,
                        &[("diffuse", d)],
                    );
                    let rgba = run(&diffuse.program, &inputs).expect("runs").0;
                    let dv = 0.25 * 0.6f32 as f64;
                    check_colour(rgba, value + dv, exact + dv, bound);
                }
            }
        }
    }
}

#[test]
fn blend_of_two_brdfs_reproduces_the_lerp() {
    let (a, b) = (&fitted()[0], &fitted()[2]);
    let form = Form::Blend {
        a: Factored {
            prefix: "ivory",
            encoded: &a.encoded,
            terms: 3,
        },
        b: Factored {
            prefix: "slate",
            encoded: &b.encoded,
            terms: 2,
        },
        board: "board",
    };
    let shader = generate("chess", &form).expect("blend shader");
    parses_back(&shader.text);
    let bound = a.encoded.quantisation_bound() + b.encoded.quantisation_bound() + 1e-5;
    let side = a.table.side();
    for alpha in [0.0f32, 0.25, 1.0] {
        for row in (0..side).step_by(11) {
            for col in (0..side).step_by(13) {
                let inputs = inputs_at(
                    &shader.program,
                    &[("ivory", &a.encoded), ("slate", &b.encoded)],
                    row,
                    col,
                    LIGHT,
                    &[("board", [0.0, 0.0, 0.0, alpha])],
                );
                let rgba = run(&shader.program, &inputs).expect("runs").0;
                let t = alpha as f64;
                let lerp = |x: f64, y: f64| x * (1.0 - t) + y * t;
                let value = lerp(
                    a.encoded.reconstruct(3, row, col),
                    b.encoded.reconstruct(2, row, col),
                );
                let exact = lerp(
                    a.factors.reconstruct(3, row, col),
                    b.factors.reconstruct(2, row, col),
                );
                check_colour(rgba, value, exact, bound);
            }
        }
    }
}

#[test]
fn factor_pngs_load_as_the_pipeline_samples_them() {
    let f = &fitted()[1];
    let r = f.encoded.resolution;
    for term in &f.encoded.terms {
        let format = if term.signed {
            Format::Signed
        } else {
            Format::Unsigned
        };
        let bytes = texshade_pipeline::brdf::encode::png(r, &term.g).expect("png");
        let tex = Texture::decode_png(&bytes, format, Filter::Nearest, Wrap::Clamp).expect("loads");
        for j in 0..r {
            for i in 0..r {
                let s = (i as f32 + 0.5) / r as f32;
                let t = (j as f32 + 0.5) / r as f32;
                let got = tex.sample([s, t, 0.0, 1.0], 0.0);
                let want = decode_byte(term.g[j * r + i], term.signed);
                assert_eq!(got[0], want);
                assert_eq!(got[3], 1.0);
            }
        }
    }
}

#[test]
fn the_fit_breaks_down_at_grazing_light() {
    for (brdf, f) in models().iter().zip(fitted()) {
        for terms in [1, 5] {
            let bins = error_by_theta(&f.table, &f.factors, terms, 6);
            let last = bins[bins.len() - 1];
            assert!(last.samples > 0);
            for b in &bins[..bins.len() - 1] {
                assert!(
                    b.rmse < last.rmse,
                    "{} N={terms}: {b:?} vs grazing {last:?}",
                    brdf.name()
                );
            }
        }
    }
}

#[test]
fn bad_options_are_errors() {
    let brdf = Brdf::default_ward();
    for opts in [
        FitOptions {
            resolution: 1,
            ..small(2)
        },
        FitOptions {
            resolution: 1000,
            ..small(2)
        },
        small(0),
        FitOptions {
            cap: f64::NAN,
            ..small(2)
        },
        FitOptions {
            resolution: 2,
            terms: 5,
            ..FitOptions::default()
        },
    ] {
        assert!(fit(&brdf, &opts).is_err(), "{opts:?}");
    }
    let f = &fitted()[0];
    let too_many = Factored {
        prefix: "m",
        encoded: &f.encoded,
        terms: 6,
    };
    assert!(generate("s", &Form::Separable(too_many)).is_err());
    let bad_prefix = Factored {
        prefix: "1x",
        encoded: &f.encoded,
        terms: 1,
    };
    assert!(generate("s", &Form::Separable(bad_prefix)).is_err());
}

/// `fit_observed` reports each of its SVDs once, in order, and fits what `fit` fits.
#[test]
fn a_fit_reports_its_svds_in_order() {
    use std::cell::RefCell;
    let brdf = texshade_pipeline::brdf::Brdf::by_name("ward").unwrap();
    let opts = texshade_pipeline::brdf::FitOptions {
        resolution: 8,
        terms: 2,
        impute: 3,
        ..Default::default()
    };
    let seen = RefCell::new(Vec::new());
    let observed =
        texshade_pipeline::brdf::fit_observed(&brdf, &opts, &|k| seen.borrow_mut().push(k))
            .unwrap();
    assert_eq!(*seen.borrow(), [1, 2, 3, 4]);
    let plain = texshade_pipeline::brdf::fit(&brdf, &opts).unwrap();
    assert_eq!(observed.encoded.terms.len(), plain.encoded.terms.len());
    assert_eq!(observed.reports.len(), plain.reports.len());
    for (a, b) in observed.reports.iter().zip(&plain.reports) {
        assert_eq!(a.relative.to_bits(), b.relative.to_bits());
    }
}
