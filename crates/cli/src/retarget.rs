//! `manifold retarget`: a clip through the 73-channel features and back onto a skeleton.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use manifold_motion::clip::{self, Clip, Target};
use manifold_motion::features::{Features, Quirks};
use manifold_motion::resample::resample;
use manifold_motion::retarget::{Binding, Proportions, SkeletonChoice};
use manifold_motion::{Motion, bvh};
use manifold_view::ViewClip;
use manifold_view::png::{self, Filmstrip};

#[derive(clap::Args)]
pub struct Args {
    /// The BVH clip to retarget.
    input: PathBuf,
    /// Where to write the result.
    #[arg(long)]
    out: PathBuf,
    /// The skeleton to write onto: canonical (the original's 21 joints, CMU proportions), source (the
    /// input's own), or another BVH file whose skeleton to use (IK starts from the input's own
    /// frames where the file is of the input's rig or its rest stands as the input's, else from
    /// the file's first frame; the output says which).
    #[arg(long, default_value = "canonical")]
    onto: String,
    /// Output frame rate; the features are computed at this rate.
    #[arg(long, default_value_t = 60.0)]
    fps: f64,
    /// Joint map of the input (and of an --onto file): auto, cmu, bandai, or a TOML map file.
    #[arg(long, default_value = "auto")]
    skeleton: String,
    /// Also write a filmstrip PNG of the input (top) and the result (bottom).
    #[arg(long)]
    preview: Option<PathBuf>,
    /// The body the motion goes through: the input's own (`source`), every bone at the canonical
    /// length along its own direction (`canonical`, as `prepare` makes datasets), that with the
    /// pelvis in the canonical shape too (`canonical-pelvis`), or with the pelvis and the feet
    /// (`canonical-pelvis-feet`: the feet then take the shape of the skeleton written onto, the
    /// canonical one's, the input's, or that of the --onto file as its own frames stand), or with the
    /// shoulders too (`canonical-pelvis-feet-shoulders`: they hang from the chest as the skeleton
    /// written onto hangs them, in the same way). Written
    /// back onto a skeleton of other proportions, the IK fit per joint is printed.
    #[arg(long, value_enum, default_value_t = crate::prepare::ProportionsArg::Source)]
    proportions: crate::prepare::ProportionsArg,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    if !(args.fps > 0.0 && args.fps <= 1000.0) {
        bail!("--fps {} must be between 0 and 1000", args.fps);
    }
    let choice = SkeletonChoice::parse(&args.skeleton)?;
    let clip = crate::load_clip(&args.input, &choice, args.fps)?;
    let proportions: Proportions = args.proportions.into();
    let mut features = clip.features_in(Quirks::Corrected, proportions);
    let (target, unit_cm, onto) = target_of(args, &clip, &choice, proportions, &mut features)?;
    // The placement puts the result where the input stood and faced.
    let mut motion = clip::to_motion(&features.data, features.frame_time, features.placement, &target)?;
    if args.onto != "source" && !target.follows() {
        // What IK leaves open (the head's turn, the toes', a bare hand's, a forearm's twist) the
        // input's own frames say; onto a file of the input's own rig, or of a rest that stands as
        // the input's, IK started from them.
        clip::carry_open_turns(&mut motion, &target.binding, &resample(&clip.source, args.fps), &clip.binding);
    }
    bvh::write(&motion, &args.out).with_context(|| format!("writing {}", args.out.display()))?;

    println!(
        "{} → {}: {} joints ({}) → {} joints, {} frames at {} fps",
        args.input.display(),
        args.out.display(),
        clip.source.skeleton.len(),
        clip.binding.map.name,
        motion.skeleton.len(),
        motion.frames(),
        args.fps
    );
    println!(
        "  scale     ×{:.5} to the canonical leg length (1 canonical unit = {:.3} cm)",
        clip.binding.scale,
        clip.binding.cm_per_unit()
    );
    if let Some(onto) = onto {
        println!("  start     {}", onto.describe());
    }
    if let Some(path) = &args.preview {
        write_preview(args, path, &features, &target, &motion)?;
        println!("  preview   {}", path.display());
    }
    if proportions.is_canonical() && args.onto != "canonical" {
        print_ik_fit(&features, &target, &motion, unit_cm);
    } else if args.onto == "source" {
        print_round_trip(&clip, &features, &motion, args.fps, unit_cm);
    }
    Ok(())
}

/// The skeleton to write onto, the centimetres of its units, and where IK starts onto a file;
/// `features`' placement turned for it.
fn target_of(
    args: &Args,
    clip: &Clip,
    choice: &SkeletonChoice,
    proportions: Proportions,
    features: &mut Features,
) -> anyhow::Result<(Target, f64, Option<clip::Onto>)> {
    Ok(match args.onto.as_str() {
        "canonical" => {
            // In the canonical body the feet and shoulders stay in its shape, rather than being
            // turned back to the input's.
            features.placement = clip::Turns::default().place(features.placement);
            (Target::canonical(), clip.binding.cm_per_unit(), None)
        }
        "source" => (Target::following(&clip.source, &clip.binding, args.fps), clip.binding.map.unit_cm, None),
        other => {
            let path = Path::new(other);
            let (motion, warnings) = bvh::read_noting(path, bvh::Limits::default())?;
            crate::warn(&warnings);
            let binding = choice.bind(&motion, path)?;
            // Its feet and shoulders, not the input's: they go back by the turns its own clip takes.
            features.placement = clip::rig_turns(&motion, &binding, proportions).place(features.placement);
            let unit = binding.map.unit_cm;
            let (target, onto) = Target::onto(&motion, &binding, &clip.source, &clip.binding, args.fps);
            (target, unit, Some(onto))
        }
    })
}

/// A filmstrip of the input and the result, both through the features so that they share the
/// canonical units.
fn write_preview(
    args: &Args,
    path: &Path,
    features: &Features,
    target: &Target,
    motion: &Motion,
) -> anyhow::Result<()> {
    let name = |p: &Path| p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let input = ViewClip::from_features(&name(&args.input), &features.data, features.frame_time, features.placement);
    let choice = SkeletonChoice::Map(target.binding.map.clone());
    let again = Clip::from_motion(&args.out, motion.clone(), &choice, args.fps)?.features(Quirks::Corrected);
    let output = ViewClip::from_features(&name(&args.out), &again.data, again.frame_time, again.placement);
    png::write(&[input, output], Filmstrip::default(), path)?;
    Ok(())
}

/// How near IK came to the canonical body's joints, in all and joint by joint.
fn print_ik_fit(features: &Features, target: &Target, motion: &Motion, unit_cm: f64) {
    let fit = clip::ik_fit(&features.data, features.placement, target, motion);
    let cm: Vec<String> = manifold_motion::canonical::NAMES
        .iter()
        .zip(&fit)
        .filter_map(|(name, d)| d.map(|d| format!("{name} {:.2}", d * unit_cm)))
        .collect();
    let mapped: Vec<f64> = fit.iter().flatten().copied().collect();
    let mean = mapped.iter().sum::<f64>() / mapped.len().max(1) as f64 * unit_cm;
    println!("  IK fit    mean {mean:.2} cm between the canonical body's joints and the pose reached; per joint (cm):");
    println!("            {}", cm.join(", "));
}

/// The result back on the input's own skeleton against the input, joint by joint.
fn print_round_trip(clip: &Clip, features: &Features, motion: &Motion, fps: f64, unit_cm: f64) {
    let input = resample(&clip.source, fps);
    // The last frame is not in the features (they look one frame ahead); it is extrapolated.
    let carried = features.frames();
    let (mean, max) = joint_error(&input, motion, &clip.binding, 0..carried);
    let (last, _) = joint_error(&input, motion, &clip.binding, carried..carried + 1);
    println!(
        "  round trip joint error  mean {:.4} cm, max {:.4} cm over {carried} frames; last frame (extrapolated) {:.2} cm",
        mean * unit_cm,
        max * unit_cm,
        last * unit_cm
    );
}

/// Mean and max distance of the mapped joints over `frames` (those both motions have).
fn joint_error(a: &Motion, b: &Motion, binding: &Binding, frames: std::ops::Range<usize>) -> (f64, f64) {
    let (pa, pb) = (binding.mapped_points(a), binding.mapped_points(b));
    let n = manifold_motion::canonical::JOINTS;
    let end = frames.end.min(a.frames()).min(b.frames());
    let (mut sum, mut max, mut count) = (0.0f64, 0.0f64, 0usize);
    for f in frames.start..end {
        for (p, q) in pa[f * n..(f + 1) * n].iter().zip(&pb[f * n..(f + 1) * n]) {
            if let (Some(p), Some(q)) = (p, q) {
                let e = f64::from((*p - *q).length());
                sum += e;
                max = max.max(e);
                count += 1;
            }
        }
    }
    (sum / count.max(1) as f64, max)
}
