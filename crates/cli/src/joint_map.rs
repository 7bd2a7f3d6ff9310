//! `manifold joint-map`: the joint map of a BVH file as TOML, to check or finish and pass to
//! `--skeleton`.

use std::path::PathBuf;

use anyhow::Context;
use manifold_motion::{automap, bvh, retarget};

#[derive(clap::Args)]
pub struct Args {
    /// A BVH file of the skeleton to map.
    input: PathBuf,
    /// Write the map here instead of printing it.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let (motion, warnings) = bvh::read_noting(&args.input, bvh::Limits::default())?;
    crate::warn(&warnings);
    let source = automap::comment_safe(&args.input.display().to_string());
    let text = match retarget::detect(&motion) {
        Some(map) => format!("# {source}: detected as the built-in `{}` map\n{}", map.name, map.to_toml()),
        None => match automap::find(&motion) {
            Ok(found) => {
                let described: String = found.describe().lines().map(|l| format!("#{l}\n")).collect();
                format!(
                    "# {source}: mapped from its joint names and hierarchy, as --skeleton auto maps it:\n\
                     {described}{}",
                    found.map.to_toml()
                )
            }
            Err(unmapped) => unmapped.template(&source),
        },
    };
    match &args.out {
        Some(path) => std::fs::write(path, &text).with_context(|| format!("writing {}", path.display()))?,
        None => print!("{text}"),
    }
    Ok(())
}
