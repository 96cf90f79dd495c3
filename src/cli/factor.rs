//! `texshade factor --brdf ward|cook-torrance|brushed [--params K=V,...] [--resolution R]
//! [--terms N] [--cap C] [--out-dir DIR] [--json]`.
//!
//! Factors an analytic BRDF into `N` separable terms (section 3.1 of the paper) and writes,
//! into DIR (created if missing), for the prefix `P` = `ward`, `cook_torrance` or `brushed`:
//!
//! * `P_g{i}.png`, `P_h{i}.png`: the factor textures, `R x R`. Term 0 is unsigned
//!   (`value = byte / 255`); terms 1.. are signed (`value = byte / 127.5 - 1`: load them
//!   with format `signed`). The first PNG row is `t = 0`; `(s, t)` is coordinate set 0 and
//!   `(u, v)` set 1 (see `texshade_pipeline::brdf::param` for how to compute them).
//! * `P.tsh`: equation 6 times `lighting 0`; `P_diffuse.tsh`: equation 7, with a diffuse
//!   texture `diffuse` at set 2 storing `d(x) / 2^D` (`--diffuse-exponent D`, default 0).
//! * `P.json`: the parameters, scales, files and the fit error per number of terms.
//!
//! It prints the fit error for 1..N terms (or, with `--json`, the JSON). Everything is
//! computed before the first file is written, and each file is written whole (temporary
//! file + rename). Bad parameters are usage errors (exit status 2).
//!
//! The defaults of `--resolution`, `--terms`, `--impute` and `--diffuse-exponent` are a
//! scene `brdf` material's ([`material`]), so a model factors the same here as in a scene.

use std::path::Path;

use texshade_pipeline::brdf::factor::{Fill, FitError};
use texshade_pipeline::brdf::shader::{generate, texture_name, Factored, Form};
use texshade_pipeline::brdf::{encode, fit_observed, material, Brdf, FitOptions};

use super::output::{self, emit, Batch, Planned};
use super::{CmdResult, Failure};

/// The analytic model to factor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Model {
    /// Ward's anisotropic Gaussian (alpha_x, alpha_y, rho_s, rho_d).
    Ward,
    /// Cook-Torrance metal (roughness, f0, rho_d, distribution=beckmann|ggx).
    CookTorrance,
    /// Brushed metal, microcylinders along the tangent (exponent, rho_s, rho_d).
    Brushed,
}

#[derive(clap::Args, Debug)]
pub struct FactorArgs {
    /// The BRDF to factor.
    #[arg(long, value_enum)]
    pub brdf: Model,
    /// Model parameters as KEY=VALUE pairs separated by commas (e.g. alpha_x=0.1,rho_s=0.2).
    #[arg(long, default_value = "")]
    pub params: String,
    /// Texels per side of each factor texture. The table has R^4 samples and each
    /// imputation round is an SVD of an R^2 x R^2 matrix: R = 16 takes about 0.1 s, R = 32
    /// tens of seconds (54 s at 10 rounds), R = 48 minutes.
    #[arg(long, default_value_t = material::DEFAULT_RESOLUTION)]
    pub resolution: usize,
    /// Number of separable terms N.
    #[arg(long, default_value_t = material::DEFAULT_TERMS)]
    pub terms: usize,
    /// Largest tabulated f_R (1/sr); grazing values above it are saturated.
    #[arg(long, default_value_t = 4.0)]
    pub cap: f64,
    /// Start the table's below-horizon (h, d) entries from the mirror extension, not 0.
    #[arg(long)]
    pub mirror_fill: bool,
    /// Rounds of missing-data imputation of those entries (0: the plain SVD).
    #[arg(long, default_value_t = material::DEFAULT_IMPUTE)]
    pub impute: usize,
    /// The diffuse texture of equation 7 stores d(x) / 2^D.
    #[arg(long, default_value_t = material::DEFAULT_DIFFUSE_EXPONENT, allow_hyphen_values = true)]
    pub diffuse_exponent: i32,
    /// Directory for the textures, shaders and JSON.
    #[arg(long, default_value = ".")]
    pub out_dir: String,
    /// Print the JSON summary instead of the table.
    #[arg(long)]
    pub json: bool,
    /// No progress bar (shown only on a terminal, for resolutions of 24 or more).
    #[arg(short = 'q', long)]
    pub quiet: bool,
}

fn usage(e: impl std::fmt::Display) -> Failure {
    Failure::Usage(format!("error: {e}"))
}

pub fn run(args: &FactorArgs) -> CmdResult {
    let name = match args.brdf {
        Model::Ward => "ward",
        Model::CookTorrance => "cook-torrance",
        Model::Brushed => "brushed",
    };
    let mut brdf = Brdf::by_name(name).map_err(usage)?;
    brdf.set_all(&args.params)
        .map_err(|e| usage(format!("--params: {e}")))?;
    let opts = FitOptions {
        resolution: args.resolution,
        terms: args.terms,
        cap: args.cap,
        fill: if args.mirror_fill {
            Fill::Mirror
        } else {
            Fill::Zero
        },
        impute: args.impute,
    };
    opts.validate().map_err(usage)?;
    let prefix = name.replace('-', "_");
    // The outputs checked before the fit (which takes seconds at R = 32).
    let dir = Path::new(&args.out_dir);
    std::fs::create_dir_all(dir)
        .map_err(|e| Failure::Error(format!("error: cannot create `{}`: {e}", args.out_dir)))?;
    let mut planned: Vec<(String, Planned)> = Vec::new();
    for file in file_names(&prefix, args.terms) {
        let p = output::plan(&dir.join(&file).to_string_lossy())?;
        planned.push((file, p));
    }
    let bar = super::progress::fit_bar(opts.impute as u64 + 1, opts.resolution, args.quiet);
    let fitted = fit_observed(&brdf, &opts, &|k| bar.set_position(k as u64));
    bar.finish_and_clear();
    let fitted = fitted.map_err(|e| match e {
        FitError::BadOptions(m) => usage(m),
        FitError::NoConvergence => Failure::Error(format!("error: {e}")),
    })?;
    let factored = Factored {
        prefix: &prefix,
        encoded: &fitted.encoded,
        terms: args.terms,
    };
    let plain = generate(&prefix, &Form::Separable(factored))
        .map_err(|e| usage(format!("cannot build the shader: {e}")))?;
    let diffuse = generate(
        &format!("{prefix}_diffuse"),
        &Form::Diffuse {
            brdf: factored,
            texture: "diffuse",
            exponent: args.diffuse_exponent,
        },
    )
    .map_err(|e| usage(format!("cannot build the diffuse shader: {e}")))?;

    // Every file's bytes first, then the writes.
    let r = fitted.encoded.resolution;
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    let mut textures = Vec::new();
    for (i, term) in fitted.encoded.terms.iter().enumerate() {
        let (g, h) = (texture_name(&prefix, 'g', i), texture_name(&prefix, 'h', i));
        for (file, bytes) in [(&g, &term.g), (&h, &term.h)] {
            let png = encode::png(r, bytes).map_err(|e| Failure::Error(format!("error: {e}")))?;
            files.push((format!("{file}.png"), png));
        }
        textures.push(serde_json::json!({
            "term": i,
            "g": format!("{g}.png"),
            "h": format!("{h}.png"),
            "format": if term.signed { "signed" } else { "unsigned" },
            "exponent": term.exponent,
        }));
    }
    let fit_rows: Vec<_> = fitted
        .reports
        .iter()
        .map(|rep| {
            serde_json::json!({
                "terms": rep.terms,
                "relative": rep.relative,
                "rmse": rep.rmse,
                "relative_all": rep.relative_all,
                "relative_8bit": fitted.encoded.quantised_relative(&fitted.table, rep.terms),
            })
        })
        .collect();
    let summary = serde_json::json!({
        "brdf": name,
        "params": brdf.describe(),
        "resolution": r,
        "terms": args.terms,
        "cap": args.cap,
        "scale_exponent": plain.scale_exponent,
        "diffuse_exponent": args.diffuse_exponent,
        "quantisation_bound": fitted.encoded.quantisation_bound(),
        "byte_mapping": {"unsigned": "byte / 255", "signed": "byte / 127.5 - 1"},
        "coordinate_sets": {"st": 0, "uv": 1, "surface": 2},
        "textures": textures,
        "shader": format!("{prefix}.tsh"),
        "diffuse_shader": format!("{prefix}_diffuse.tsh"),
        "fit": fit_rows,
    });
    let json = serde_json::to_string_pretty(&summary)
        .map_err(|e| Failure::Error(format!("error: {e}")))?;
    files.push((format!("{prefix}.tsh"), plain.text.into_bytes()));
    files.push((format!("{prefix}_diffuse.tsh"), diffuse.text.into_bytes()));
    files.push((format!("{prefix}.json"), format!("{json}\n").into_bytes()));

    // All the files or none: every one written before any is renamed into place.
    let n_files = files.len();
    let mut batch = Batch::default();
    for (file, bytes) in files {
        let at = planned
            .iter()
            .position(|(f, _)| *f == file)
            .ok_or_else(|| {
                Failure::Error(format!("error: `{file}` was not among the planned outputs"))
            })?;
        batch.add(planned.swap_remove(at).1, bytes);
    }
    batch.commit()?;

    let report = if args.json {
        format!("{json}\n")
    } else {
        let mut t = format!(
            "{name} ({}): R={r}, cap={}, K={}\nterms  relative  rmse      relative_all  relative_8bit\n",
            brdf.describe(),
            args.cap,
            plain.scale_exponent
        );
        for rep in &fitted.reports {
            t += &format!(
                "{:<6} {:<9.5} {:<9.5} {:<13.5} {:.5}\n",
                rep.terms,
                rep.relative,
                rep.rmse,
                rep.relative_all,
                fitted.encoded.quantised_relative(&fitted.table, rep.terms)
            );
        }
        t + &format!("wrote {n_files} files to {}\n", args.out_dir)
    };
    // Through `emit`, so a closed standard output is an error, not a panic.
    emit(None, report.as_bytes())?;
    Ok(())
}

/// The files `factor` writes for `prefix` and `terms` terms, in the order it writes them.
fn file_names(prefix: &str, terms: usize) -> Vec<String> {
    let mut names: Vec<String> = (0..terms)
        .flat_map(|i| ['g', 'h'].map(|k| format!("{}.png", texture_name(prefix, k, i))))
        .collect();
    names.extend(["", "_diffuse"].map(|s| format!("{prefix}{s}.tsh")));
    names.push(format!("{prefix}.json"));
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(dir: &Path, brdf: Model, params: &str) -> FactorArgs {
        FactorArgs {
            brdf,
            params: params.to_string(),
            resolution: 8,
            terms: 3,
            cap: 4.0,
            mirror_fill: false,
            impute: 2,
            diffuse_exponent: -1,
            out_dir: dir.to_string_lossy().into_owned(),
            json: true,
            quiet: true,
        }
    }

    #[test]
    fn writes_textures_shaders_and_json() {
        let dir = tempfile::tempdir().unwrap();
        run(&args(dir.path(), Model::CookTorrance, "distribution=ggx")).unwrap();
        let json = std::fs::read_to_string(dir.path().join("cook_torrance.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert_eq!(v["fit"].as_array().unwrap().len(), 3);
        assert_eq!(v["textures"][1]["format"], "signed");
        for f in [
            "cook_torrance_g2.png",
            "cook_torrance_h0.png",
            "cook_torrance.tsh",
        ] {
            assert!(dir.path().join(f).is_file(), "{f}");
        }
        let text = std::fs::read_to_string(dir.path().join("cook_torrance_diffuse.tsh")).unwrap();
        let limits = texshade_vm::Limits::default();
        assert!(texshade_compiler::front::parse(&text, &limits).is_ok());
    }

    #[test]
    fn bad_parameters_are_usage_errors_and_write_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        for (model, params) in [
            (Model::Ward, "alpha_x=-1"),
            (Model::Ward, "alpha_x"),
            (Model::Brushed, "roughness=0.2"),
            (Model::CookTorrance, "distribution=phong"),
        ] {
            let e = run(&args(&out, model, params)).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{params}: {e}");
        }
        let mut a = args(&out, Model::Ward, "");
        a.resolution = 1000;
        assert_eq!(run(&a).unwrap_err().exit_code(), 2);
        a.resolution = 8;
        a.cap = f64::INFINITY;
        assert_eq!(run(&a).unwrap_err().exit_code(), 2);
        assert!(!out.exists());
    }
}
