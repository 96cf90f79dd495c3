//! `texshade render [SCENE] [-o FILE.png] [--size WxH]`. To be written with the pipeline.

use super::{CmdResult, Failure};

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Scene file (TOML); with none, the embedded default scene.
    pub scene: Option<String>,
    /// Output PNG file.
    #[arg(short = 'o', long = "output", default_value = "texshade.png")]
    pub output: String,
    /// Image size as WIDTHxHEIGHT.
    #[arg(long)]
    pub size: Option<String>,
}

pub fn run(args: &RenderArgs) -> CmdResult {
    let _ = args;
    Err(Failure::Error("error: render is not implemented yet".into()))
}
