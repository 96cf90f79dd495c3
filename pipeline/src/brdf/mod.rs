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
//!   and 8 (a blend of two BRDFs by a board's alpha) for any number of terms.
//!
//! # Where the separable fit breaks down
//!
//! Measured by `tests/brdf.rs` (`R = 12`): the error of every model concentrates at
//! grazing light. The last `theta_I` bins (beyond about 70 degrees) hold the largest
//! absolute errors: there the cap on `f_R`, the `1/cos` growth of the models and the
//! horizon cut (the zero-filled region of the `(h, d)` grid with `w_O` or `w_I` below the
//! horizon) make the table a sharp-edged function that few separable terms follow. For
//! rendering, `E_L` carries `cos theta_I`, which hides much of that error.

pub mod encode;
pub mod factor;
pub mod model;
pub mod param;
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
    let table = Table::tabulate(brdf, opts)?;
    let factors = Factors::new(&table, opts.terms)?;
    let reports = factors.reports(&table);
    let encoded = Encoded::new(&factors);
    Ok(Fit {
        table,
        factors,
        reports,
        encoded,
    })
}
