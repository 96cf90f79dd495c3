//! Separable BRDF approximations (section 3.1 of the paper, equations 5 to 8, Figure 6).
//!
//! The data flows through the modules in this order:
//!
//! * [`model`]: analytic BRDFs in f64 (Ward, Cook-Torrance, brushed-metal microcylinders),
//!   `f_R(w_O, w_I)` in the tangent frame, never NaN, 0 outside the upper hemispheres.
//! * [`param`]: the reparameterisation `P(w_O, w_I) -> (s, t, u, v)` (equation 5): the
//!   half vector and the light direction in the half-vector frame, each parabolic-mapped
//!   into `[0, 1]^2`.
//! * [`factor`]: `f_R` tabulated on an `R^4` grid as an `R² x R²` matrix and factored by a
//!   truncated SVD into `sum_i g_i(s, t) h_i(u, v)` (equation 6), with fit errors.
//! * [`encode`]: the factors scaled by powers of two into `[0, 1]` (term 0) and `[-1, 1]`
//!   (the signed terms after it), quantised to 8 bits, written as PNG.
//! * [`shader`]: stack programs reconstructing equations 6, 7 (plus a diffuse texture)
//!   and 8 (a blend of two BRDFs by a board's alpha) for any number of terms, summed over
//!   one to four lights.
//! * [`material`]: `brdf = { ... }` materials in scenes: fitted at load, with generated
//!   textures, shader, half-angle coordinate sets and the exact reference model
//!   ([`reference`](mod@reference)).
//!
//! # Fit errors and where the separable fit breaks down
//!
//! Relative Frobenius error over valid samples, `R = 12`, defaults of [`model`], cap 4,
//! 4 imputation rounds (`tests/brdf.rs`, `report_fit_errors`):
//!
//! | N | Ward | Cook-Torrance | brushed |
//! | --- | --- | --- | --- |
//! | 1 | 0.466 | 0.344 | 0.549 |
//! | 2 | 0.165 | 0.243 | 0.387 |
//! | 3 | 0.103 | 0.147 | 0.253 |
//! | 4 | 0.056 | 0.091 | 0.154 |
//! | 5 | 0.029 | 0.036 | 0.071 |
//!
//! 8-bit quantisation adds little (the `relative_8bit` column of `texshade factor`
//! differs from the float fit in the third decimal).
//!
//! The error concentrates at grazing light, in every model and for every `N`: the bin
//! `theta_I` in [75, 90) degrees has the largest RMS error (tested). For Cook-Torrance with
//! one term it is 48% of the RMS value there against under 10% below 60 degrees; with five
//! terms 4.7% against 1 to 3%. There the `1/cos` growth of the models, the cap on `f_R`
//! and the horizon edge of the valid region make the table a sharp-edged function of
//! `(h, d)` that few separable terms follow, and half of the valid samples sit there (the
//! parabolic map of `d` is densest near its rim). For rendering, `E_L` carries
//! `cos theta_I`, which hides much of that error.

pub mod encode;
pub mod factor;
pub mod material;
pub mod model;
pub mod param;
pub mod reference;
pub mod shader;

pub use encode::Encoded;
pub use factor::{Factors, FitOptions, FitReport, Table};
pub use model::Brdf;

/// Everything `texshade factor` makes for one BRDF.
#[derive(Clone, Debug)]
pub struct Fit {
    pub table: Table,
    pub factors: Factors,
    pub reports: Vec<FitReport>,
    pub encoded: Encoded,
}

/// Tabulate, factor, report and encode `brdf` under `opts`.
pub fn fit(brdf: &Brdf, opts: &FitOptions) -> Result<Fit, factor::FitError> {
    fit_observed(brdf, opts, &|_| {})
}

/// [`fit`], calling `done(k)` after the `k`-th of its `opts.impute + 1` SVDs (the bulk of
/// its time: an SVD of an `R^2 x R^2` matrix each), for a progress display.
pub fn fit_observed(
    brdf: &Brdf,
    opts: &FitOptions,
    done: &dyn Fn(usize),
) -> Result<Fit, factor::FitError> {
    let table = Table::tabulate(brdf, opts)?;
    let factors = Factors::imputed_observed(&table, opts.terms, opts.impute, done)?;
    let reports = factors.reports(&table);
    let encoded = Encoded::new(&factors);
    Ok(Fit {
        table,
        factors,
        reports,
        encoded,
    })
}
