//! The progress bars of `texshade render` (tiles done) and `texshade factor` (SVDs done),
//! on standard error.
//!
//! Shown only when standard error is a terminal, `--quiet` is not given and the render is
//! long enough to watch ([`LONG_RENDER_PIXELS`] or more pixels); otherwise hidden, so it
//! never reaches captured output (tests, pipes, CI logs). `texshade bench` has none: it
//! stays out of the timed path.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Renders below this many pixels finish too fast for a bar to say anything.
pub const LONG_RENDER_PIXELS: u64 = 1 << 20;

/// A bar over `tiles` tiles, hidden unless `show` and standard error is a terminal.
pub fn tile_bar(tiles: u64, pixels: u64, quiet: bool) -> ProgressBar {
    let show = !quiet && pixels >= LONG_RENDER_PIXELS && std::io::stderr().is_terminal();
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(tiles), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("rendering [{bar:40}] {pos}/{len} tiles, {elapsed}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// `factor` resolutions from which a fit takes long enough to watch (R = 24: seconds).
pub const LONG_FIT_RESOLUTION: usize = 24;

/// A bar over a fit's `svds` SVDs, hidden unless the fit is long (`resolution`), not
/// `quiet`, and standard error is a terminal.
pub fn fit_bar(svds: u64, resolution: usize, quiet: bool) -> ProgressBar {
    let show = !quiet && resolution >= LONG_FIT_RESOLUTION && std::io::stderr().is_terminal();
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(svds), ProgressDrawTarget::stderr());
    if let Ok(style) = ProgressStyle::with_template(
        "factoring [{bar:40}] {pos}/{len} SVDs, {elapsed} (about {eta} left)",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}
