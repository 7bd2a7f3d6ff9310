//! `manifold view`: clips as one self-contained HTML viewer, and optionally a PNG filmstrip.

use std::path::PathBuf;

use anyhow::{Context, bail};
use manifold_motion::retarget::SkeletonChoice;
use manifold_view::png::{self, Filmstrip};
use manifold_view::{html, scene};

#[derive(clap::Args)]
pub struct Args {
    /// BVH files, or datasets from `manifold prepare` (each selected window is a clip).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The HTML file to write.
    #[arg(long)]
    out: PathBuf,
    /// Also write a filmstrip PNG: evenly spaced frames, one row per clip.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Frames per clip in the filmstrip.
    #[arg(long, default_value_t = 8)]
    columns: usize,
    /// Joint map for BVH input: auto, cmu, bandai or a TOML file. Unknown skeletons are drawn as they are.
    #[arg(long, default_value = "auto")]
    skeleton: String,
    /// Windows of a dataset to show, as START..END.
    #[arg(long, default_value = "0..4")]
    windows: String,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let choice = SkeletonChoice::parse(&args.skeleton)?;
    let windows = parse_range(&args.windows)?;
    let mut clips = Vec::new();
    for input in &args.inputs {
        let mut warnings = Vec::new();
        clips.extend(scene::load(input, &choice, windows.clone(), &mut warnings)?);
        crate::warn(&warnings);
    }
    if !(1..=64).contains(&args.columns) {
        bail!("--columns {} must be between 1 and 64", args.columns);
    }
    let title = clips.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(" · ");
    let (page, every) = html::page(&clips, &title);
    manifold_motion::fsutil::write_atomic(&args.out, page.as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {} ({:.1} MB)", args.out.display(), page.len() as f64 / 1e6);
    for clip in &clips {
        println!("  {}: {} frames at {:.2} fps", clip.name, clip.frames(), 1.0 / clip.frame_time);
    }
    if every > 1 {
        println!(
            "  {} frames in all is past {}: every {every}th frame kept",
            clips.iter().map(|c| c.frames()).sum::<usize>(),
            html::MAX_FRAMES
        );
    }
    if let Some(path) = &args.png {
        let strip = Filmstrip { columns: args.columns, ..Filmstrip::default() };
        png::write(&clips, strip, path)?;
        println!("wrote {} ({} frames × {} clips)", path.display(), args.columns, clips.len());
    }
    Ok(())
}

fn parse_range(text: &str) -> anyhow::Result<std::ops::Range<usize>> {
    let parse = |s: &str| {
        s.trim().parse::<usize>().with_context(|| format!("--windows {text}: expected START..END, e.g. 0..4"))
    };
    match text.split_once("..") {
        Some((a, b)) => Ok(parse(a)?..parse(b)?),
        None => {
            let n = parse(text)?;
            Ok(n..n + 1)
        }
    }
}
