//! `manifold edit`: a clip projected onto the manifold and edited in its hidden space (spec §1.10):
//! its own contacts kept still, its bone lengths, its trajectory, and joints pinned where a
//! constraints file says. `manifold fix` ([`fix()`]) mends a broken capture the same way.

mod chunked;
mod fix;
mod pins;

use std::path::PathBuf;

use anyhow::Context;
use manifold_core::Gpu;
use manifold_core::ops::pin::Pin;
use manifold_editor::{Decoder, EditGraph, cost};
use manifold_motion::clip::{self, Clip, MODEL_FPS, Target};
use manifold_motion::constraints;
use manifold_motion::features::Features;
use manifold_motion::retarget::SkeletonChoice;
use manifold_motion::{bvh, metrics};

pub use chunked::{Edited, Known, Request, edit_features};
pub use fix::{FixArgs, Lost, fix, fix_features};
use pins::{Resolved, pin_distances, resolve};

#[derive(clap::Args)]
pub struct Args {
    input: PathBuf,
    /// A 2016 CAE checkpoint (from `train cae` or `import-holden`).
    #[arg(long)]
    model: PathBuf,
    /// The edited clip, on the input's own skeleton.
    #[arg(long)]
    out: PathBuf,
    /// Pins: a TOML file of `[[pin]]` tables (see the README).
    #[arg(long)]
    constraints: Option<PathBuf>,
    #[arg(long, default_value_t = 250)]
    iterations: usize,
    /// Frames edited in one pass; a longer clip is edited in chunks overlapping by 120 frames and
    /// blended. Default: as many as the device's largest buffer holds.
    #[arg(long)]
    chunk_frames: Option<usize>,
    /// Joint map of the input: auto, cmu, bandai or a TOML file.
    #[arg(long, default_value = "auto")]
    skeleton: String,
    /// A filmstrip PNG: input, projection, edit.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let gpu = Gpu::new()?;
    let model = crate::load_model(&gpu, &args.model)?;
    let decoder = Decoder::of(&gpu, &model.model)?.fold();
    let clip = crate::load_clip(&args.input, &SkeletonChoice::parse(&args.skeleton)?, MODEL_FPS)?;
    let f = model.features(&clip);
    let pins = match &args.constraints {
        Some(p) => resolve(&constraints::read(p)?, &clip, &f, p)?,
        None => Vec::new(),
    };
    let max = args.chunk_frames.unwrap_or_else(|| EditGraph::max_frames(&gpu, model.model.config.hidden));
    let lengths = cost::measured_lengths(&f.data);
    let raw: Vec<Pin> = pins.iter().map(|r| r.pin).collect();
    let request = Request {
        data: &f.data,
        labels: None,
        known: None,
        pins: &raw,
        lengths: &lengths,
        iterations: args.iterations,
        max,
    };
    let edited = edit_features(&gpu, &model, &decoder, &request)?;

    let target = Target::following(&clip.source, &clip.binding, MODEL_FPS);
    let motion = clip::to_motion(&edited.edited, f.frame_time, f.placement, &target)?;
    bvh::write(&motion, &args.out).with_context(|| format!("writing {}", args.out.display()))?;
    let json = report(args, &clip, &f, &pins, &edited);
    if let Some(p) = &args.preview {
        let clips = [("input", f.data.as_slice()), ("projected", &edited.projected), ("edited", &edited.edited)];
        manifold_view::png::write_features(p, &clips, f.frame_time, f.placement)?;
    }
    if args.json {
        println!("{json}");
    } else {
        print(args, &json, &edited, &pins);
    }
    Ok(())
}

/// The edit's JSON: the terms before and after, foot skate and how far the edit moved the clip, in
/// centimetres, and each pin's distance from its target in the input's units.
fn report(args: &Args, clip: &Clip, f: &Features, pins: &[Resolved], edited: &Edited) -> serde_json::Value {
    let Edited { projected, edited, names, before, after, seconds, chunks } = edited;
    let cm = clip.binding.cm_per_unit();
    let distances = pin_distances(pins, edited, clip.binding.scale);
    let before_distances = pin_distances(pins, projected, clip.binding.scale);
    serde_json::json!({
        "out": args.out.display().to_string(),
        "frames": f.frames(),
        "iterations": args.iterations,
        "edit_seconds": seconds,
        "chunks": chunks,
        "terms": names.iter().zip(before.iter().zip(after))
            .map(|(n, (b, a))| (n.to_string(), serde_json::json!({"before": b, "after": a})))
            .collect::<serde_json::Map<_, _>>(),
        "foot_skate_input_cm": metrics::foot_skate(&f.data, &f.data) * cm,
        "foot_skate_projected_cm": metrics::foot_skate(&f.data, projected) * cm,
        "foot_skate_cm": metrics::foot_skate(&f.data, edited) * cm,
        "mpjpe_from_projection_cm": metrics::errors(projected, edited).mpjpe * cm,
        "mpjpe_from_input_cm": metrics::errors(&f.data, edited).mpjpe * cm,
        "pins": pins.iter().zip(distances.iter().zip(&before_distances)).map(|(r, ((mean, max), (was, _)))| serde_json::json!({
            "joint": r.spec.joint, "frames": r.spec.frames, "space": r.spec.space,
            "distance_before": was, "distance_mean": mean, "distance_max": max, "unit_cm": clip.binding.map.unit_cm,
        })).collect::<Vec<_>>(),
    })
}

/// The edit as text: its JSON, the terms in the order the editor ran them.
fn print(args: &Args, json: &serde_json::Value, edited: &Edited, pins: &[Resolved]) {
    let number = |value: &serde_json::Value| value.as_f64().unwrap_or(f64::NAN);
    println!(
        "wrote {}: {} frames at 60 fps, {} iterations in {:.2} s",
        args.out.display(),
        json["frames"],
        args.iterations,
        edited.seconds
    );
    for (n, (b, a)) in edited.names.iter().zip(edited.before.iter().zip(&edited.after)) {
        println!("  {n:<13} {b:.5} → {a:.5}");
    }
    println!(
        "  foot skate    input {:.3}, projected {:.3}, edited {:.3} cm per contact frame",
        number(&json["foot_skate_input_cm"]),
        number(&json["foot_skate_projected_cm"]),
        number(&json["foot_skate_cm"])
    );
    println!(
        "  moved         {:.2} cm mean joint distance from the unedited projection",
        number(&json["mpjpe_from_projection_cm"])
    );
    for (r, pin) in pins.iter().zip(json["pins"].as_array().into_iter().flatten()) {
        let (mean, max) = (number(&pin["distance_mean"]), number(&pin["distance_max"]));
        println!("  pin {:<9} {mean:.3} mean, {max:.3} max from its target (file units)", r.spec.joint);
    }
}
