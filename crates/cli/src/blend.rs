//! `manifold blend`: two clips mixed, or one turning into the other, in the manifold's hidden space,
//! measured beside the naive blend of their features.

use std::path::PathBuf;

use anyhow::{Context, bail};
use manifold_core::Gpu;
use manifold_editor::blend::{self, Plan};
use manifold_editor::{Decoder, EditGraph};
use manifold_model::manifold::Manifold;
use manifold_motion::canonical::JOINTS;
use manifold_motion::clip::{self, Clip, MODEL_FPS, Target};
use manifold_motion::features::{self, Features, Placement};
use manifold_motion::resample::resample;
use manifold_motion::retarget::SkeletonChoice;
use manifold_motion::{bvh, metrics};

#[derive(clap::Args)]
pub struct Args {
    /// The first clip (the result is on its skeleton; what the features leave open, such as its
    /// fingers, goes from A's into B's by B's weight where the two are one rig or two whose rests
    /// stand alike; otherwise it follows A until B comes in, and the head, toes, bare hands and
    /// twists then turn as A's and B's do, by B's weight).
    a: PathBuf,
    /// The second clip.
    b: PathBuf,
    /// A 2016 CAE checkpoint (from `train cae` or `import-holden`).
    #[arg(long)]
    model: PathBuf,
    /// Mix the two: (1 − t)·A + t·B, over the shorter clip's length.
    #[arg(long, conflicts_with = "transition_at")]
    t: Option<f32>,
    /// Go from A into B: B starts at this frame of A (60 fps; rounded down to even).
    #[arg(long)]
    transition_at: Option<usize>,
    /// The transition's length in frames (60 fps).
    #[arg(long, default_value_t = 30)]
    over: usize,
    #[arg(long)]
    out: PathBuf,
    /// Iterations of the constraint pass after the hidden-space mix.
    #[arg(long, default_value_t = 50)]
    iterations: usize,
    /// Also write the naive blend (the features mixed) here, to compare.
    #[arg(long)]
    naive_out: Option<PathBuf>,
    /// Joint map of the inputs: auto, cmu, bandai or a TOML file.
    #[arg(long, default_value = "auto")]
    skeleton: String,
    /// A filmstrip PNG: naive blend, hidden-space blend.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let gpu = Gpu::new()?;
    let manifold = crate::load_model(&gpu, &args.model)?;
    let decoder = Decoder::of(&gpu, &manifold.model)?.fold();
    let skeleton = SkeletonChoice::parse(&args.skeleton)?;
    let clip_a = crate::load_clip(&args.a, &skeleton, MODEL_FPS)?;
    let clip_b = crate::load_clip(&args.b, &skeleton, MODEL_FPS)?;
    let (a, b) = (manifold.features(&clip_a), manifold.features(&clip_b));
    let plan = match (args.t, args.transition_at) {
        (Some(t), None) => Plan::mix(a.frames(), b.frames(), t)?,
        (None, Some(at)) => Plan::transition(a.frames(), b.frames(), at, args.over)?,
        _ => bail!("give --t T to mix the clips, or --transition-at FRAME [--over N] to go from A into B"),
    };
    let max = EditGraph::max_frames(&gpu, manifold.model.config.hidden);
    if plan.frames() > max {
        bail!("the blend has {} frames; one pass holds {max} on this device: use shorter clips", plan.frames());
    }
    let clock = std::time::Instant::now();
    let blended = Blended {
        hidden: blend::hidden(&gpu, &manifold, &decoder, &a.data, &b.data, &plan, args.iterations)?,
        seconds: clock.elapsed().as_secs_f64(),
        naive: blend::naive(&a.data, &b.data, &plan),
    };

    let write = writer(&clip_a, &clip_b, &a, &plan);
    write(&blended.hidden, &args.out)?;
    if let Some(path) = &args.naive_out {
        write(&blended.naive, path)?;
    }
    if let Some(p) = &args.preview {
        let clips = [("naive", blended.naive.as_slice()), ("hidden space", blended.hidden.as_slice())];
        manifold_view::png::write_features(p, &clips, a.frame_time, a.placement)?;
    }
    let json = report(&gpu, &manifold, args, (&a, &b), clip_a.binding.cm_per_unit(), &plan, &blended)?;
    if args.json {
        println!("{json}");
    } else {
        print(&json);
    }
    Ok(())
}

/// The blend in hidden space, how long it took, and the naive blend of the features.
struct Blended {
    hidden: Vec<f32>,
    seconds: f64,
    naive: Vec<f32>,
}

/// What writes a blend's features as BVH on A's skeleton.
///
/// What no canonical joint settles (fingers, a prop, the head's turn, a forearm's twist): where A
/// and B are one rig, or two whose rests stand alike (B's turned from its rest onto A's), IK starts
/// each frame from their rotations mixed by B's weight. Otherwise it follows A for as long as the
/// result is A's alone, and holds from where B comes in; the joints below which nothing is placed
/// (the head, the toes, a bare hand) and the twists one point leaves open then turn on as A's do,
/// and as B's, by B's weight.
fn writer<'a>(
    clip_a: &'a Clip,
    clip_b: &'a Clip,
    a: &'a Features,
    plan: &'a Plan,
) -> impl Fn(&[f32], &PathBuf) -> anyhow::Result<()> + 'a {
    let last = plan.frames().saturating_sub(1);
    let b_weight = move |f: usize| plan.weights[f.min(last)];
    let sources = (&clip_a.source, &clip_b.source);
    let bindings = (&clip_a.binding, &clip_b.binding);
    let mixed = Target::mixing(sources, bindings, MODEL_FPS, plan.frames(), |f| plan.sources(f), b_weight);
    let mixes = mixed.is_some();
    let target =
        mixed.unwrap_or_else(|| Target::following_for(&clip_a.source, &clip_a.binding, MODEL_FPS, plan.a_alone()));
    let (source_a, source_b) = (resample(&clip_a.source, MODEL_FPS), resample(&clip_b.source, MODEL_FPS));
    move |data: &[f32], path: &PathBuf| -> anyhow::Result<()> {
        let mut motion = clip::to_motion(data, a.frame_time, a.placement, &target)?;
        if !mixes {
            // A's from its last frame followed, B's from its first frame in the result.
            let (from, binding) = (plan.a_alone().saturating_sub(1), &target.binding);
            let a_frame = |f: usize| plan.sources(f.min(last)).0;
            let b_frame = |f: usize| plan.sources(f.min(last)).1;
            clip::carry_open_turns_by(&mut motion, binding, &source_a, &clip_a.binding, from, a_frame, |_| 1.0);
            clip::carry_open_turns_by(&mut motion, binding, &source_b, &clip_b.binding, plan.offset, b_frame, b_weight);
        }
        bvh::write(&motion, path).with_context(|| format!("writing {}", path.display()))
    }
}

/// Both blends measured over the frames B is mixed in (and three either side), beside the inputs'
/// own jerk and A's distance from the manifold, in centimetres of A's skeleton.
fn report(
    gpu: &Gpu,
    manifold: &Manifold,
    args: &Args,
    (a, b): (&Features, &Features),
    cm: f64,
    plan: &Plan,
    blended: &Blended,
) -> anyhow::Result<serde_json::Value> {
    let mixed = plan.mixed();
    let window = mixed.start.saturating_sub(3)..mixed.end + 3;
    let world = |data: &[f32]| features::to_world(data, Placement::default(), false);
    let measure = |data: &[f32]| -> anyhow::Result<serde_json::Value> {
        let projection = manifold.reconstruct(gpu, data)?;
        Ok(serde_json::json!({
            "foot_skate_cm": metrics::foot_skate(&blended.hidden, data) * cm,
            "bone_length_jitter_cm": metrics::errors(data, data).bone_length * cm,
            "jerk_cm_per_frame3": blend::jerk(&world(data), JOINTS, window.clone()) * cm,
            "distance_from_manifold_cm": metrics::errors(data, &projection).mpjpe * cm,
        }))
    };
    let own = |data: &[f32]| blend::jerk(&world(data), JOINTS, 0..usize::MAX) * cm;
    let projected_a = manifold.reconstruct(gpu, &a.data)?;
    Ok(serde_json::json!({
        "out": args.out.display().to_string(),
        "frames": plan.frames(),
        "mixed_frames": [mixed.start, mixed.end],
        "iterations": args.iterations,
        "seconds": blended.seconds,
        "hidden": measure(&blended.hidden)?,
        "naive": measure(&blended.naive)?,
        "jerk_a_cm_per_frame3": own(&a.data),
        "jerk_b_cm_per_frame3": own(&b.data),
        "jerk_projection_a_cm_per_frame3": own(&projected_a),
        "distance_from_manifold_a_cm": metrics::errors(&a.data, &projected_a).mpjpe * cm,
    }))
}

/// The report as text, from its JSON.
fn print(json: &serde_json::Value) {
    let n = |k: &str| json[k].as_f64().unwrap_or(f64::NAN);
    println!(
        "wrote {}: {} frames, B mixed in over frames {}..{}, {} iterations in {:.2} s",
        json["out"].as_str().unwrap_or(""),
        json["frames"],
        json["mixed_frames"][0],
        json["mixed_frames"][1],
        json["iterations"],
        n("seconds")
    );
    println!("  {:<14} {:>12} {:>12} {:>14} {:>16}", "", "skate cm/f", "bones cm", "jerk cm/f³", "off manifold cm");
    for key in ["naive", "hidden"] {
        let v = |k: &str| json[key][k].as_f64().unwrap_or(f64::NAN);
        println!(
            "  {key:<14} {:>12.3} {:>12.3} {:>14.4} {:>16.2}",
            v("foot_skate_cm"),
            v("bone_length_jitter_cm"),
            v("jerk_cm_per_frame3"),
            v("distance_from_manifold_cm")
        );
    }
    println!(
        "  the inputs' own jerk: A {:.4}, B {:.4}, A's projection {:.4} cm/f³; A's own distance from the manifold {:.2} cm",
        n("jerk_a_cm_per_frame3"),
        n("jerk_b_cm_per_frame3"),
        n("jerk_projection_a_cm_per_frame3"),
        n("distance_from_manifold_a_cm")
    );
}
