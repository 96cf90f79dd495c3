//! Tabulation and the truncated SVD of equation 6.
//!
//! [`Table::tabulate`] samples `f_R` at the texel centres of an `R x R x R x R` grid of
//! `(s, t, u, v)` (texel `i` of a side has its centre at `(i + 0.5) / R`, as the sampler
//! reads it) and arranges it as the `R² x R²` matrix `M[(s,t), (u,v)]`; row `(s, t)` is
//! index `t * R + s`, the PNG pixel order of a factor texture (first row `t = 0`).
//!
//! What is tabulated is `f_R` itself, capped at [`FitOptions::cap`]: the cosine factor is
//! **not** folded in, because `lighting L` is already the irradiance
//! `E_L = I / a(r) [n·w_I]+` (equation 3) and the shader multiplies by it (equation 4).
//! The cap keeps the grazing `1/cos` growth of Ward and Cook-Torrance from setting the
//! scale of the whole fit (and so the 8-bit precision everywhere else); values above it are
//! saturated anyway once multiplied by `E_L <= 1` and clamped to the fragment's `[0, 1]`.
//!
//! A sample is **valid** when both `(s, t)` and `(u, v)` fall inside their parabolic disks
//! and both recovered directions are above the horizon. Every other entry starts as 0 (the
//! domain rule; see [`Fill`]). No fragment ever reads an invalid entry, so
//! [`Factors::imputed`] treats them as missing data: it refills them with the current
//! rank-`N` reconstruction and refactors, a few rounds ([`FitOptions::impute`]). Fit errors
//! are reported over valid samples only; the report for `n < N` terms uses the first `n`
//! terms of the rank-`N` fit (what a shader with fewer terms would sample).
//!
//! [`Factors::new`] takes the SVD `M = U S V^T` (nalgebra), keeps `N` terms and splits each
//! singular value symmetrically: `g_i = sqrt(s_i) U_i`, `h_i = sqrt(s_i) V_i`. Term 0 of a
//! nonnegative matrix has nonnegative singular vectors (Perron-Frobenius); its sign is
//! chosen so, and rounding-level negatives are clamped to 0 by the encoder. Later terms are
//! signed; each is oriented so that its largest-magnitude `g` entry is positive.

use glam::DVec3;
use nalgebra::DMatrix;

use super::model::Brdf;
use super::param;

/// Tabulation and fit settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// Texels per side of each factor texture (the grid is `R^4`).
    pub resolution: usize,
    /// Number of terms `N` kept.
    pub terms: usize,
    /// Largest tabulated `f_R` (1/sr).
    pub cap: f64,
    pub fill: Fill,
    /// Rounds of missing-data imputation ([`Factors::imputed`]); 0 is the plain SVD.
    pub impute: usize,
}

impl Default for FitOptions {
    fn default() -> FitOptions {
        FitOptions {
            resolution: 16,
            terms: 4,
            cap: 4.0,
            fill: Fill::Zero,
            impute: 10,
        }
    }
}

/// What the table's entries of `(h, d)` pairs with a direction below the horizon hold
/// before imputation. No fragment reads them (the surface is not seen, or `E_L = 0`), so
/// they are free. Zero makes a sharp, non-separable edge at the horizon, which
/// [`Factors::imputed`] then smooths away. The mirror extension (`z -> |z|` for both
/// directions) is continuous across the horizon, but measured worse (R = 12, N = 5,
/// plain SVD: relative error 0.23 / 0.32 / 0.53 for Ward / Cook-Torrance / brushed
/// against 0.06 / 0.07 / 0.12 with zeros): it is large where the models reach the cap, and
/// the fit spends itself there.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Fill {
    #[default]
    Zero,
    Mirror,
}

fn mirror(w: DVec3) -> DVec3 {
    DVec3::new(w.x, w.y, w.z.abs())
}

/// Limits on the options: the SVD is `O(R^6)`, so `R` stays modest.
pub const MAX_RESOLUTION: usize = 48;
pub const MIN_RESOLUTION: usize = 2;
pub const MAX_TERMS: usize = 16;
pub const MAX_IMPUTE: usize = 100;

/// Options out of range, or an SVD that did not converge.
#[derive(Clone, Debug, PartialEq)]
pub enum FitError {
    BadOptions(String),
    NoConvergence,
}

impl std::fmt::Display for FitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FitError::BadOptions(m) => f.write_str(m),
            FitError::NoConvergence => f.write_str("the SVD did not converge"),
        }
    }
}

impl std::error::Error for FitError {}

impl FitOptions {
    pub fn validate(&self) -> Result<(), FitError> {
        if !(MIN_RESOLUTION..=MAX_RESOLUTION).contains(&self.resolution) {
            return Err(FitError::BadOptions(format!(
                "resolution {} is outside {MIN_RESOLUTION}..={MAX_RESOLUTION}",
                self.resolution
            )));
        }
        if !(1..=MAX_TERMS).contains(&self.terms) {
            return Err(FitError::BadOptions(format!(
                "terms {} is outside 1..={MAX_TERMS}",
                self.terms
            )));
        }
        if self.terms > self.resolution * self.resolution {
            return Err(FitError::BadOptions(format!(
                "terms {} exceeds the rank bound R^2 = {}",
                self.terms,
                self.resolution * self.resolution
            )));
        }
        if self.impute > MAX_IMPUTE {
            return Err(FitError::BadOptions(format!(
                "impute {} is above {MAX_IMPUTE} rounds",
                self.impute
            )));
        }
        if !(self.cap > 0.0 && self.cap <= 256.0) {
            return Err(FitError::BadOptions(format!(
                "cap {} is outside (0, 256] (the shift state reaches 2^8)",
                self.cap
            )));
        }
        Ok(())
    }
}

/// The centre of texel `i` of `r`.
fn centre(i: usize, r: usize) -> f64 {
    (i as f64 + 0.5) / r as f64
}

/// `f_R` on the grid, as the `R² x R²` matrix of equation 6.
#[derive(Clone, Debug)]
pub struct Table {
    pub resolution: usize,
    /// Row-major, `R²` rows (`(s, t)`) by `R²` columns (`(u, v)`).
    pub values: Vec<f64>,
    pub valid: Vec<bool>,
}

impl Table {
    pub fn tabulate(brdf: &Brdf, opts: &FitOptions) -> Result<Table, FitError> {
        opts.validate()?;
        let r = opts.resolution;
        let n = r * r;
        let mut values = vec![0.0; n * n];
        let mut valid = vec![false; n * n];
        for row in 0..n {
            for col in 0..n {
                let Some((wo, wi)) = Table::in_disks(r, row, col) else {
                    continue;
                };
                let above = wo.z > 0.0 && wi.z > 0.0;
                let f = match (above, opts.fill) {
                    (true, _) => brdf.eval(wo, wi),
                    (false, Fill::Zero) => 0.0,
                    (false, Fill::Mirror) => brdf.eval(mirror(wo), mirror(wi)),
                };
                values[row * n + col] = f.min(opts.cap);
                valid[row * n + col] = above;
            }
        }
        Ok(Table {
            resolution: r,
            values,
            valid,
        })
    }

    fn directions_at(r: usize, row: usize, col: usize) -> Option<(DVec3, DVec3)> {
        let (wo, wi) = Table::in_disks(r, row, col)?;
        (wo.z > 0.0 && wi.z > 0.0).then_some((wo, wi))
    }

    fn in_disks(r: usize, row: usize, col: usize) -> Option<(DVec3, DVec3)> {
        let c = [
            centre(row % r, r),
            centre(row / r, r),
            centre(col % r, r),
            centre(col / r, r),
        ];
        param::unproject(c)
    }

    /// `(w_O, w_I)` of a valid sample.
    pub fn directions(&self, row: usize, col: usize) -> Option<(DVec3, DVec3)> {
        Table::directions_at(self.resolution, row, col)
    }

    pub fn side(&self) -> usize {
        self.resolution * self.resolution
    }

    pub fn get(&self, row: usize, col: usize) -> f64 {
        self.values[row * self.side() + col]
    }
}

/// The kept terms `g_i(s, t) h_i(u, v)`, each a vector of `R²` texels.
#[derive(Clone, Debug)]
pub struct Factors {
    pub resolution: usize,
    pub singular_values: Vec<f64>,
    pub g: Vec<Vec<f64>>,
    pub h: Vec<Vec<f64>>,
}

/// Fit quality with the first `terms` terms, over valid samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitReport {
    pub terms: usize,
    /// `||M - M_N|| / ||M||` (Frobenius) over valid samples.
    pub relative: f64,
    pub rmse: f64,
    /// The same over the whole factored matrix (valid and imputed entries):
    /// `sqrt(sum_{i >= N} s_i²) / ||M||` (Eckart-Young).
    pub relative_all: f64,
}

impl Factors {
    pub fn new(table: &Table, terms: usize) -> Result<Factors, FitError> {
        Factors::of_matrix(table, &table.values, terms)
    }

    /// The SVD fit with the invalid entries treated as missing: `iterations` rounds of
    /// filling them with the current rank-`terms` reconstruction and refactoring
    /// (expectation-maximisation for a low-rank fit with missing data). Each round can only
    /// lower the error over the valid samples at `terms` terms.
    pub fn imputed(table: &Table, terms: usize, iterations: usize) -> Result<Factors, FitError> {
        Factors::imputed_observed(table, terms, iterations, &|_| {})
    }

    /// [`Factors::imputed`], calling `done(k)` after the `k`-th of its `iterations + 1`
    /// SVDs (the first is the plain fit), for a progress display.
    pub fn imputed_observed(
        table: &Table,
        terms: usize,
        iterations: usize,
        done: &dyn Fn(usize),
    ) -> Result<Factors, FitError> {
        let mut factors = Factors::new(table, terms)?;
        done(1);
        let n = table.side();
        let mut values = table.values.clone();
        for round in 0..iterations {
            for row in 0..n {
                for col in 0..n {
                    if !table.valid[row * n + col] {
                        values[row * n + col] = factors.reconstruct(terms, row, col);
                    }
                }
            }
            factors = Factors::of_matrix(table, &values, terms)?;
            done(round + 2);
        }
        Ok(factors)
    }

    fn of_matrix(table: &Table, values: &[f64], terms: usize) -> Result<Factors, FitError> {
        let n = table.side();
        if terms == 0 || terms > n {
            return Err(FitError::BadOptions(format!(
                "terms {terms} is outside 1..={n}"
            )));
        }
        let m = DMatrix::from_row_slice(n, n, values);
        let svd = m
            .try_svd(true, true, f64::EPSILON, 10_000)
            .ok_or(FitError::NoConvergence)?;
        let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
            return Err(FitError::NoConvergence);
        };
        let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
        order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
        let mut factors = Factors {
            resolution: table.resolution,
            singular_values: order.iter().map(|&i| svd.singular_values[i]).collect(),
            g: Vec::new(),
            h: Vec::new(),
        };
        for (k, &i) in order.iter().take(terms).enumerate() {
            let root = svd.singular_values[i].max(0.0).sqrt();
            let mut g: Vec<f64> = u.column(i).iter().map(|x| x * root).collect();
            let mut h: Vec<f64> = vt.row(i).iter().map(|x| x * root).collect();
            let flip = if k == 0 {
                g.iter().sum::<f64>() < 0.0
            } else {
                let big = g
                    .iter()
                    .copied()
                    .fold(0.0f64, |a, x| if x.abs() > a.abs() { x } else { a });
                big < 0.0
            };
            if flip {
                g.iter_mut().for_each(|x| *x = -*x);
                h.iter_mut().for_each(|x| *x = -*x);
            }
            factors.g.push(g);
            factors.h.push(h);
        }
        Ok(factors)
    }

    pub fn terms(&self) -> usize {
        self.g.len()
    }

    /// `sum_{i < terms} g_i[row] h_i[col]`.
    pub fn reconstruct(&self, terms: usize, row: usize, col: usize) -> f64 {
        self.g
            .iter()
            .zip(&self.h)
            .take(terms)
            .map(|(g, h)| g[row] * h[col])
            .sum()
    }

    /// Fit errors for `1..=terms()` terms.
    pub fn reports(&self, table: &Table) -> Vec<FitReport> {
        let n = table.side();
        let total2: f64 = self.singular_values.iter().map(|s| s * s).sum();
        let mut reports = Vec::new();
        for terms in 1..=self.terms() {
            let (mut err2, mut ref2, mut count) = (0.0, 0.0, 0usize);
            for row in 0..n {
                for col in 0..n {
                    if !table.valid[row * n + col] {
                        continue;
                    }
                    let f = table.get(row, col);
                    let e = f - self.reconstruct(terms, row, col);
                    err2 += e * e;
                    ref2 += f * f;
                    count += 1;
                }
            }
            let tail2: f64 = self.singular_values.iter().skip(terms).map(|s| s * s).sum();
            reports.push(FitReport {
                terms,
                relative: ratio(err2, ref2),
                rmse: ratio(err2, count as f64),
                relative_all: ratio(tail2, total2),
            });
        }
        reports
    }
}

/// `sqrt(a / b)`, 0 when `b` is 0.
fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        (a / b).sqrt()
    } else {
        0.0
    }
}

/// The reconstruction error of the valid samples whose `theta_I` lies in one bin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThetaBin {
    /// Degrees.
    pub theta_lo: f64,
    pub theta_hi: f64,
    pub samples: usize,
    pub rmse: f64,
    /// RMS of `f_R` in the bin, to judge `rmse` against.
    pub rms_value: f64,
}

/// Reconstruction error with `terms` terms in `bins` equal bins of `theta_I` over
/// `[0, 90)` degrees.
pub fn error_by_theta(
    table: &Table,
    factors: &Factors,
    terms: usize,
    bins: usize,
) -> Vec<ThetaBin> {
    let bins = bins.max(1);
    let width = 90.0 / bins as f64;
    let mut acc = vec![(0usize, 0.0f64, 0.0f64); bins];
    let n = table.side();
    for row in 0..n {
        for col in 0..n {
            let Some((_, wi)) = table.directions(row, col) else {
                continue;
            };
            let theta = wi.normalize().z.clamp(-1.0, 1.0).acos().to_degrees();
            let b = ((theta / width) as usize).min(bins - 1);
            let f = table.get(row, col);
            let e = f - factors.reconstruct(terms, row, col);
            acc[b].0 += 1;
            acc[b].1 += e * e;
            acc[b].2 += f * f;
        }
    }
    acc.iter()
        .enumerate()
        .map(|(i, &(count, e2, f2))| ThetaBin {
            theta_lo: i as f64 * width,
            theta_hi: (i + 1) as f64 * width,
            samples: count,
            rmse: ratio(e2, count as f64),
            rms_value: ratio(f2, count as f64),
        })
        .collect()
}
