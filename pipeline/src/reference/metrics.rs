//! Error metrics of an image against the reference, and the false-colour error map.
//!
//! Everything is in the linear `[0, 1]` output space of the framebuffer, over the red,
//! green and blue channels (alpha is not compared: the BRDF shaders leave it at whatever
//! the shift state makes of the textures' alpha of 1, which carries no meaning), and over
//! the **measured** pixels only: those whose reference ray hits a surface with an exact
//! model ([`super::MaterialReference::Exact`]). Background and unmeasured materials are
//! counted separately so a caller can say what was left out.
//!
//! * `rmse = sqrt(mean (image - ref)^2)`, per channel and over all three;
//! * `max` the largest absolute difference;
//! * `psnr = 20 log10(1 / rmse)` dB (peak 1). Identical images have `rmse = 0` and an
//!   infinite PSNR, reported as `f64::INFINITY` (and as `null` with `psnr_infinite = true`
//!   by the CLI's JSON); no metric is ever NaN (a NaN pixel, which the pipeline never
//!   produces, counts as an error of 1).

use super::ReferenceImage;

/// Errors over the measured pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    pub pixels: usize,
    /// Covered pixels left out because their material has no exact model.
    pub unmeasured: usize,
    pub rmse: [f64; 3],
    pub max: [f64; 3],
    pub rmse_all: f64,
    pub max_all: f64,
    pub psnr: f64,
}

/// `20 log10(1 / rmse)`, infinite at 0.
pub fn psnr(rmse: f64) -> f64 {
    if rmse > 0.0 {
        -20.0 * rmse.log10()
    } else {
        f64::INFINITY
    }
}

fn diff(a: f64, b: f64) -> f64 {
    let d = (a - b).abs();
    if d.is_nan() {
        1.0
    } else {
        d
    }
}

/// Both images have a pixel for each of the reference's, or an error saying otherwise.
fn same_size(reference: &ReferenceImage, image: &[[f32; 4]]) -> Result<(), String> {
    let n = reference.width as usize * reference.height as usize;
    if image.len() != n {
        return Err(format!(
            "the image has {} pixels, the reference {}x{}",
            image.len(),
            reference.width,
            reference.height
        ));
    }
    Ok(())
}

/// Compare `image` (row 0 = bottom, as the framebuffer; linear `[0, 1]`) with `reference`.
pub fn compare(reference: &ReferenceImage, image: &[[f32; 4]]) -> Result<Metrics, String> {
    same_size(reference, image)?;
    let mut sum = [0.0f64; 3];
    let mut max = [0.0f64; 3];
    let mut pixels = 0;
    let mut unmeasured = 0;
    for ((px, cover), want) in image.iter().zip(&reference.coverage).zip(&reference.rgba) {
        match cover {
            super::Coverage::Measured => {}
            super::Coverage::Unmeasured => {
                unmeasured += 1;
                continue;
            }
            super::Coverage::Background => continue,
        }
        pixels += 1;
        for c in 0..3 {
            let d = diff(px[c] as f64, want[c]);
            sum[c] += d * d;
            max[c] = max[c].max(d);
        }
    }
    let count = pixels.max(1) as f64;
    let rmse = sum.map(|s| (s / count).sqrt());
    let rmse_all = ((sum[0] + sum[1] + sum[2]) / (3.0 * count)).sqrt();
    Ok(Metrics {
        pixels,
        unmeasured,
        rmse,
        max,
        rmse_all,
        max_all: max[0].max(max[1]).max(max[2]),
        psnr: psnr(rmse_all),
    })
}

/// The false-colour ramp at `x` in `[0, 1]`: black, blue, cyan, green, yellow, red.
pub fn ramp(x: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 6] = [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 1.0, 1.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
    ];
    let x = if x.is_nan() { 1.0 } else { x.clamp(0.0, 1.0) };
    let f = x * (STOPS.len() - 1) as f64;
    let i = (f.floor() as usize).min(STOPS.len() - 2);
    let t = f - i as f64;
    let c = |k: usize| ((STOPS[i][k] * (1.0 - t) + STOPS[i + 1][k] * t) * 255.0).round() as u8;
    [c(0), c(1), c(2)]
}

/// Grey of uncovered (background) pixels and magenta of unmeasured ones in the map.
pub const BACKGROUND: [u8; 4] = [48, 48, 48, 255];
pub const UNMEASURED: [u8; 4] = [160, 0, 160, 255];

/// The error map: per measured pixel the largest absolute channel error, `full_scale`
/// (and above) at the red end of [`ramp`], 0 black. Row 0 = bottom, like the framebuffer.
pub fn error_map(
    reference: &ReferenceImage,
    image: &[[f32; 4]],
    full_scale: f64,
) -> Result<Vec<[u8; 4]>, String> {
    same_size(reference, image)?;
    if !(full_scale > 0.0 && full_scale.is_finite()) {
        return Err(format!("the error map scale {full_scale} must be positive"));
    }
    Ok((0..image.len())
        .map(|i| match reference.coverage[i] {
            super::Coverage::Background => BACKGROUND,
            super::Coverage::Unmeasured => UNMEASURED,
            super::Coverage::Measured => {
                let e = (0..3)
                    .map(|c| diff(image[i][c] as f64, reference.rgba[i][c]))
                    .fold(0.0, f64::max);
                let [r, g, b] = ramp(e / full_scale);
                [r, g, b, 255]
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::super::{Coverage, ReferenceImage};
    use super::*;

    fn reference(values: Vec<[f64; 4]>, coverage: Vec<Coverage>) -> ReferenceImage {
        ReferenceImage {
            width: values.len() as u32,
            height: 1,
            rgba: values,
            coverage,
            points: vec![],
            unmeasured: vec![],
        }
    }

    #[test]
    fn identical_images_have_zero_error_and_infinite_psnr() {
        let r = reference(
            vec![[0.25, 0.5, 1.0, 1.0], [0.0; 4]],
            vec![Coverage::Measured, Coverage::Background],
        );
        let img = [[0.25, 0.5, 1.0, 1.0], [0.7; 4]];
        let m = compare(&r, &img).unwrap();
        assert_eq!(m.pixels, 1);
        assert_eq!(m.rmse_all, 0.0);
        assert_eq!(m.max_all, 0.0);
        assert!(m.psnr.is_infinite() && m.psnr > 0.0);
    }

    #[test]
    fn known_differences_give_known_metrics() {
        let r = reference(
            vec![[0.0; 4], [0.0; 4], [0.5; 4]],
            vec![Coverage::Measured, Coverage::Measured, Coverage::Unmeasured],
        );
        let img = [[0.1, 0.0, 0.0, 0.0], [0.1, 0.0, 0.0, 9.0], [f32::NAN; 4]];
        let m = compare(&r, &img).unwrap();
        assert_eq!((m.pixels, m.unmeasured), (2, 1));
        assert!((m.rmse[0] - 0.1).abs() < 1e-7 && m.rmse[1] == 0.0);
        assert!((m.max_all - 0.1).abs() < 1e-7);
        assert!((m.rmse_all - (0.01f64 / 3.0).sqrt()).abs() < 1e-7);
        assert!((m.psnr - psnr(m.rmse_all)).abs() < 1e-12 && m.psnr.is_finite());
        // A NaN pixel counts as an error of 1, never NaN.
        let r = reference(vec![[0.0; 4]], vec![Coverage::Measured]);
        let m = compare(&r, &[[f32::NAN; 4]]).unwrap();
        assert_eq!(m.max_all, 1.0);
        assert!(compare(&r, &[]).is_err());
    }

    #[test]
    fn error_map_colours_follow_the_scale() {
        let r = reference(
            vec![[0.0; 4], [0.0; 4], [0.0; 4], [0.0; 4]],
            vec![
                Coverage::Measured,
                Coverage::Measured,
                Coverage::Background,
                Coverage::Unmeasured,
            ],
        );
        let img = [[0.0; 4], [0.2, 0.0, 0.0, 0.0], [0.0; 4], [0.0; 4]];
        let map = error_map(&r, &img, 0.1).unwrap();
        assert_eq!(map[0], [0, 0, 0, 255]);
        assert_eq!(map[1], [255, 0, 0, 255]);
        assert_eq!(map[2], BACKGROUND);
        assert_eq!(map[3], UNMEASURED);
        assert!(error_map(&r, &img, 0.0).is_err());
        assert_eq!(ramp(f64::NAN), [255, 0, 0]);
    }
}
