//! `manifold joint-map`: the joint map of a BVH file as TOML, to edit and pass to `--skeleton`.

use std::path::PathBuf;

use anyhow::Context;
use manifold_motion::bvh;
use manifold_motion::canonical::NAMES;
use manifold_motion::retarget::{self, DERIVABLE, JointMap, Source};

#[derive(clap::Args)]
pub struct Args {
    /// A BVH file of the skeleton to map.
    input: PathBuf,
    /// Write the map here instead of printing it.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let motion = bvh::read(&args.input)?;
    let joints: Vec<&str> = motion.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
    let text = match retarget::detect(&motion.skeleton) {
        Some(map) => {
            format!("# {}: detected as the built-in `{}` map\n{}", args.input.display(), map.name, map.to_toml())
        }
        None => template(&args.input.display().to_string(), &joints, &motion.skeleton),
    };
    match &args.out {
        Some(path) => std::fs::write(path, &text).with_context(|| format!("writing {}", path.display()))?,
        None => print!("{text}"),
    }
    Ok(())
}

/// A map to fill in, with each canonical joint guessed from the built-in map that matches most of the
/// file's names, else a joint of the canonical name.
fn template(source: &str, joints: &[&str], skeleton: &manifold_motion::Skeleton) -> String {
    let present = |name: &str| skeleton.find(name).is_some();
    let closest = JointMap::builtin()
        .into_iter()
        .max_by_key(|m| m.sources.iter().filter(|s| matches!(s, Source::Joint(n) if present(n))).count());
    let mut out = format!(
        "# Joint map for {source}: check the guesses, fill in the empty ones, set unit_cm (centimetres\n\
         # per BVH unit), and pass this file as --skeleton. The file's joints: {}\nunit_cm = 1.0\n\n[joints]\n",
        joints.join(", ")
    );
    for (j, name) in NAMES.iter().enumerate().skip(1) {
        let from_map = closest.as_ref().and_then(|m| match &m.sources[j - 1] {
            Source::Joint(n) if present(n) => Some(n.as_str()),
            _ => None,
        });
        let same_name = joints.iter().find(|s| s.eq_ignore_ascii_case(name)).copied();
        let guess = from_map.or(same_name).unwrap_or("");
        if DERIVABLE.contains(&j) && guess.is_empty() {
            out.push_str(&format!("# {name} = \"\"   # optional: derived from the hand when left out\n"));
        } else {
            out.push_str(&format!("{name} = {guess:?}\n"));
        }
    }
    out
}
