//! `manifold fix`: a broken capture (noisy, a joint missing, held frames) projected onto the
//! manifold and mended by the constraint pass.

use std::path::PathBuf;

use anyhow::Context;
use manifold_core::Gpu;
use manifold_editor::decoder::Folded;
use manifold_editor::{Decoder, EditGraph, cost, fill};
use manifold_model::manifold::Manifold;
use manifold_motion::clip::{self, Clip, MODEL_FPS, Target};
use manifold_motion::features::Features;
use manifold_motion::layout::{self, CHANNELS};
use manifold_motion::retarget::SkeletonChoice;
use manifold_motion::{bvh, canonical, metrics};

use super::{Edited, Known, Request, edit_features};

#[derive(clap::Args)]
pub struct FixArgs {
    /// A broken capture: noisy, a joint missing, or held frames (a low frame rate).
    input: PathBuf,
    /// A 2016 CAE checkpoint (from `train cae` or `import-holden`).
    #[arg(long)]
    model: PathBuf,
    /// The fixed clip, on the input's own skeleton.
    #[arg(long)]
    out: PathBuf,
    /// Iterations of the constraint pass after the projection.
    #[arg(long, default_value_t = 50)]
    iterations: usize,
    /// A joint the capture lost (a canonical joint name, e.g. LeftHand): filled in from the rest of
    /// the body. Repeat for several.
    #[arg(long)]
    missing_joint: Vec<String>,
    /// The capture holds frames (a low frame rate): frames equal to the one before are filled in.
    #[arg(long)]
    held: bool,
    /// The capture is noisy throughout: its contacts and trajectory are taken from its projection.
    #[arg(long, conflicts_with_all = ["held", "missing_joint"])]
    noisy: bool,
    /// Joint map of the input: auto, cmu, bandai or a TOML file.
    #[arg(long, default_value = "auto")]
    skeleton: String,
    /// A filmstrip PNG: input, projection, fixed.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// What a broken capture lost, as far as its user knows.
#[derive(Clone, Copy)]
pub enum Lost<'a> {
    /// Nothing known: every value is taken as measured.
    Nothing,
    /// The values whose mask (frame-major) is 0: a missing joint, held frames.
    Values(&'a [f32]),
    /// Noise everywhere (dropout): no value, contact or trajectory is trusted as it is.
    Noise,
}

/// A broken capture fixed (P15 Fig. 1): projected onto the manifold, then `iterations` of the
/// constraint pass (foot sliding, bone lengths as the frames that know both ends of a bone measure
/// it, else as the projection has it, the trajectory), the result's root motion the input's, as the
/// original's demos copy it back.
/// - lost values are first interpolated over (that is what the contacts and trajectory come from),
///   the kept values are a term of the constraint pass, and they come back exactly in the result;
/// - for noise, the contacts are the projection's and the trajectory the input's smoothed over 7
///   frames (the projection's drifts once integrated).
pub fn fix_features(
    gpu: &Gpu,
    model: &Manifold,
    decoder: &Folded,
    data: &[f32],
    lost: Lost<'_>,
    iterations: usize,
    max: usize,
) -> anyhow::Result<Edited> {
    // What is encoded: the input, with lost values interpolated over.
    let source = match lost {
        Lost::Values(mask) => fill::interpolate(data, mask),
        Lost::Nothing | Lost::Noise => data.to_vec(),
    };
    let projection = model.reconstruct(gpu, &source)?;
    // Where the contacts and the trajectory come from.
    let labels = match lost {
        Lost::Nothing | Lost::Values(_) => source.clone(),
        Lost::Noise => {
            let (mut labels, smooth) = (projection.clone(), fill::smooth(data, 3));
            for (t, frame) in labels.chunks_mut(CHANNELS).enumerate() {
                frame[layout::ROOT_MOTION].copy_from_slice(&smooth[t * CHANNELS..][layout::ROOT_MOTION]);
            }
            labels
        }
    };
    // Each bone as the frames that know both its ends measure it; the projection's where none do.
    let projected = cost::measured_lengths(&projection);
    let measured = match lost {
        Lost::Values(mask) => cost::known_lengths(data, Some(mask)),
        Lost::Nothing => cost::known_lengths(data, None),
        Lost::Noise => vec![None; projected.len()],
    };
    let lengths: Vec<f32> = measured.iter().zip(&projected).map(|(m, p)| m.unwrap_or(*p)).collect();
    let known = match lost {
        Lost::Values(mask) => Some(Known { values: data, mask }),
        _ => None,
    };
    let request =
        Request { data: &source, labels: Some(&labels), known, pins: &[], lengths: &lengths, iterations, max };
    let mut fixed = edit_features(gpu, model, decoder, &request)?;
    for (t, frame) in fixed.edited.chunks_mut(CHANNELS).enumerate() {
        frame[layout::ROOT_MOTION].copy_from_slice(&labels[t * CHANNELS..][layout::ROOT_MOTION]);
        if let Lost::Values(mask) = lost {
            for c in 0..CHANNELS {
                if mask[t * CHANNELS + c] > 0.5 {
                    frame[c] = data[t * CHANNELS + c];
                }
            }
        }
    }
    Ok(fixed)
}

pub fn fix(args: &FixArgs) -> anyhow::Result<()> {
    let gpu = Gpu::new()?;
    let model = crate::load_model(&gpu, &args.model)?;
    let decoder = Decoder::of(&gpu, &model.model)?.fold();
    let clip = crate::load_clip(&args.input, &SkeletonChoice::parse(&args.skeleton)?, MODEL_FPS)?;
    let f = model.features(&clip);
    let max = EditGraph::max_frames(&gpu, model.model.config.hidden);
    let missing: Vec<usize> = args
        .missing_joint
        .iter()
        .map(|name| canonical::joint_named(name).map_err(|e| anyhow::anyhow!("--missing-joint: {e}")))
        .collect::<anyhow::Result<_>>()?;
    let mask = (args.held || !missing.is_empty()).then(|| {
        let held = if args.held { fill::held_frames(&f.data) } else { vec![1.0; f.data.len()] };
        fill::without_joints(held, &missing)
    });
    let lost = match (&mask, args.noisy) {
        (Some(mask), _) => Lost::Values(mask),
        (None, true) => Lost::Noise,
        (None, false) => Lost::Nothing,
    };
    let fixed = fix_features(&gpu, &model, &decoder, &f.data, lost, args.iterations, max)?;
    let target = Target::following(&clip.source, &clip.binding, MODEL_FPS);
    let motion = clip::to_motion(&fixed.edited, f.frame_time, f.placement, &target)?;
    bvh::write(&motion, &args.out).with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(p) = &args.preview {
        let clips = [("input", f.data.as_slice()), ("projected", &fixed.projected), ("fixed", &fixed.edited)];
        manifold_view::png::write_features(p, &clips, f.frame_time, f.placement)?;
    }
    let json = fix_report(args, &clip, &f, &fixed);
    if args.json {
        println!("{json}");
    } else {
        print_fix(args, &json, &fixed);
    }
    Ok(())
}

/// The fix's JSON: foot skate and bone-length jitter of the input, its projection and the fix, in
/// centimetres, and how far the fix moved the input.
fn fix_report(args: &FixArgs, clip: &Clip, f: &Features, fixed: &Edited) -> serde_json::Value {
    let cm = clip.binding.cm_per_unit();
    let measure = |data: &[f32]| {
        let e = metrics::errors(data, data);
        serde_json::json!({
            "foot_skate_cm": metrics::foot_skate(&f.data, data) * cm,
            "bone_length_jitter_cm": e.bone_length * cm,
        })
    };
    serde_json::json!({
        "out": args.out.display().to_string(),
        "frames": f.frames(),
        "iterations": args.iterations,
        "seconds": fixed.seconds,
        "input": measure(&f.data),
        "projected": measure(&fixed.projected),
        "fixed": measure(&fixed.edited),
        "moved_from_input_cm": metrics::errors(&f.data, &fixed.edited).mpjpe * cm,
    })
}

/// The fix as text, from its JSON.
fn print_fix(args: &FixArgs, json: &serde_json::Value, fixed: &Edited) {
    println!(
        "wrote {}: {} frames, projection and {} iterations in {:.2} s",
        args.out.display(),
        json["frames"],
        args.iterations,
        fixed.seconds
    );
    for key in ["input", "projected", "fixed"] {
        println!(
            "  {key:<10} foot skate {:.3} cm per contact frame",
            json[key]["foot_skate_cm"].as_f64().unwrap_or(f64::NAN)
        );
    }
    println!(
        "  moved      {:.2} cm mean joint distance from the input",
        json["moved_from_input_cm"].as_f64().unwrap_or(f64::NAN)
    );
}
