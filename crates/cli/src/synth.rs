//! `manifold synth`: full-body motion from a path on the ground (Holden 2016 §5–7; spec §1.9). The
//! path gives the root trajectory; Γ and F(ω, τ) the foot contacts; Υ and the CAE's decoder the
//! motion; the editor removes foot sliding, keeps the bone lengths and follows the trajectory; IK
//! puts it onto a skeleton.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use manifold_core::Gpu;
use manifold_editor::cost;
use manifold_editor::synthesis::{Models, Stages, synthesise};
use manifold_model::footstepper::Stepping;
use manifold_model::trainer::{SKATING_RATIO_KEY, SPEED_RANGE_KEY};
use manifold_model::{Checkpoint, Footstepper, Network, Regressor};
use manifold_motion::clip::{self, MODEL_FPS, Target};
use manifold_motion::features::{self, Placement, Quirks};
use manifold_motion::layout::CHANNELS;
use manifold_motion::path::{self, GroundPath, Preset};
use manifold_motion::retarget::{Proportions, SkeletonChoice};
use manifold_motion::{bvh, canonical, metrics};

#[derive(clap::Args)]
pub struct Args {
    /// The trajectory network Υ from `train regressor` (it carries its CAE).
    #[arg(long)]
    regressor: PathBuf,
    /// The foot-contact network Γ from `train footstepper` or `import-holden`.
    #[arg(long)]
    footstepper: PathBuf,
    /// A path file: JSON points in centimetres (see the README).
    #[arg(long, conflicts_with = "preset", required_unless_present = "preset")]
    path: Option<PathBuf>,
    /// A built-in path: straight, circle, figure8, zigzag or stop-go.
    #[arg(long)]
    preset: Option<String>,
    /// Walking speed in m/s where the path gives none.
    #[arg(long, default_value_t = 1.3)]
    speed: f64,
    /// Seconds of motion: a preset's length, or where a path file is cut short.
    #[arg(long)]
    seconds: Option<f64>,
    /// Step frequency factor α of F(ω, τ): 1.25 takes a quarter more steps.
    #[arg(long, default_value_t = 1.0)]
    stride: f64,
    /// Contact threshold shift β of F(ω, τ): 0.1–0.2 gives shorter contacts.
    #[arg(long, default_value_t = 0.0)]
    beta: f64,
    /// Editing iterations (foot sliding, bone lengths, trajectory).
    #[arg(long, default_value_t = 250)]
    iterations: usize,
    /// canonical, or a BVH file whose skeleton to put the motion on.
    #[arg(long, default_value = "canonical")]
    onto: String,
    /// The BVH to write.
    #[arg(long)]
    out: PathBuf,
    /// A filmstrip PNG of the result.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// A viewer page of the result.
    #[arg(long)]
    html: Option<PathBuf>,
    /// One JSON object of timings and measurements instead of text.
    #[arg(long)]
    json: bool,
}

fn speed_range(checkpoint: &Checkpoint, cm: f64) -> Option<(f64, f64)> {
    let text = checkpoint.meta.get(SPEED_RANGE_KEY)?;
    let (lo, hi) = text.split_once(',')?;
    let per_second = MODEL_FPS * cm / 100.0;
    Some((lo.trim().parse::<f64>().ok()? * per_second, hi.trim().parse::<f64>().ok()? * per_second))
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let (ground, seconds) = ground_path(args)?;
    let gpu = Gpu::new()?;
    let started = Instant::now();
    let models = load_models(&gpu, &args.regressor, &args.footstepper)?;
    let loading = started.elapsed().as_secs_f64();
    let trajectory = path::trajectory(&ground, args.speed, seconds, MODEL_FPS, models.cm);
    let moving: Vec<f32> = trajectory.speed.iter().copied().filter(|&s| s > 0.0).collect();
    let requested = moving.iter().map(|&s| f64::from(s)).sum::<f64>() / moving.len().max(1) as f64;
    let warnings = speed_warnings(models.speed_range, &moving);
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    let stepping = Stepping { alpha: args.stride, beta: args.beta };
    let out = synthesise(&gpu, &models, &trajectory, stepping, args.iterations)?;
    let (before, after) = (&out.before, &out.after);
    // World positions, IK, BVH.
    let clock = Instant::now();
    let (target_skeleton, turns) = onto(&args.onto, models.proportions)?;
    let placement = turns.place(trajectory.placement);
    let motion = clip::to_motion(after, 1.0 / MODEL_FPS, placement, &target_skeleton)?;
    bvh::write(&motion, &args.out).with_context(|| format!("writing {}", args.out.display()))?;
    let output = clock.elapsed().as_secs_f64();
    let frames = trajectory.frames;
    let Stages { footsteps, synthesis, constraints } = out.stages;
    let report = measure(before, after, &trajectory, models.cm, requested);
    let terms: serde_json::Map<String, serde_json::Value> = out
        .names
        .iter()
        .zip(out.terms_before.iter().zip(&out.terms_after))
        .map(|(n, (b, a))| (n.to_string(), serde_json::json!({ "before": b, "after": a })))
        .collect();
    let mut json = serde_json::json!({
        "out": args.out.display().to_string(),
        "frames": frames,
        "seconds": frames as f64 / MODEL_FPS,
        "iterations": args.iterations,
        "stage_seconds": {
            "load": loading, "footsteps": footsteps, "synthesis": synthesis,
            "constraints": constraints, "output": output
        },
        "terms": terms,
        "warnings": warnings,
        "skating_ratio_captures": models.captures_skating_ratio,
    });
    if let (Some(a), Some(b)) = (json.as_object_mut(), report.as_object()) {
        a.extend(b.clone());
    }
    pictures(args, before, after, trajectory.placement)?;
    if args.json {
        println!("{json}");
    } else {
        print(&json, args);
    }
    Ok(())
}

/// The ground path `--path` or `--preset` gives, and the seconds to cut it at (`--seconds`, for a
/// path from a file), each flag refused out of its range; a path that takes too long to walk is
/// refused before a frame is allocated, since a small file can describe a very long walk.
fn ground_path(args: &Args) -> anyhow::Result<(GroundPath, Option<f64>)> {
    if !(args.stride > 0.0 && args.stride <= 4.0 && args.beta.is_finite() && args.beta.abs() <= 1.0) {
        bail!("--stride must be in (0, 4] and --beta in [-1, 1]");
    }
    if !(args.speed > 0.0 && args.speed <= path::MAX_SPEED) {
        bail!("--speed {} m/s must be in (0, {}]", args.speed, path::MAX_SPEED);
    }
    if let Some(s) = args.seconds.filter(|s| !(s.is_finite() && *s > 0.0 && *s <= 3600.0)) {
        bail!("--seconds {s} must be in (0, {}]", path::MAX_SECONDS);
    }
    let ground = match (&args.path, &args.preset) {
        (Some(p), _) => GroundPath::read(p)?,
        (None, Some(name)) => {
            let preset = Preset::parse(name).with_context(|| {
                let names: Vec<_> = Preset::ALL.iter().map(|p| p.name()).collect();
                format!("--preset `{name}` is not one of {}", names.join(", "))
            })?;
            preset.path(args.speed, args.seconds.unwrap_or(10.0))
        }
        (None, None) => bail!("give --path or --preset"),
    };
    let seconds = if args.path.is_some() { args.seconds } else { None };
    let needs = ground.seconds_at_most(args.speed);
    if seconds.is_none() && needs > path::MAX_SECONDS {
        let source = args.path.as_ref().map_or("the preset".into(), |p| p.display().to_string());
        bail!(
            "{source}: walking it takes up to {needs:.0} s; at most {} s, or cut it short with --seconds",
            path::MAX_SECONDS
        );
    }
    Ok((ground, seconds))
}

/// A warning where the path's speeds (`moving`, m/s) leave the training data's `range` by more
/// than a tenth.
fn speed_warnings(range: Option<(f64, f64)>, moving: &[f32]) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Some((lo, hi)) = range
        && moving.iter().any(|&s| f64::from(s) < lo * 0.9 || f64::from(s) > hi * 1.1)
    {
        warnings.push(format!(
            "the path asks for {:.2}–{:.2} m/s; the training data covered {lo:.2}–{hi:.2} m/s (5th–95th percentile), so expect less natural motion outside it",
            moving.iter().copied().fold(f32::INFINITY, f32::min),
            moving.iter().copied().fold(0.0, f32::max)
        ));
    }
    warnings
}

/// `--preview`'s filmstrip (synthesised and edited) and `--html`'s viewer page (edited).
fn pictures(args: &Args, before: &[f32], after: &[f32], placement: Placement) -> anyhow::Result<()> {
    if let Some(p) = &args.preview {
        let clips = [
            manifold_view::ViewClip::from_features("synthesised", before, 1.0 / MODEL_FPS, placement),
            manifold_view::ViewClip::from_features("edited", after, 1.0 / MODEL_FPS, placement),
        ];
        manifold_view::png::write(&clips, manifold_view::png::Filmstrip::default(), p)?;
    }
    if let Some(p) = &args.html {
        let clips = [manifold_view::ViewClip::from_features("synthesised", after, 1.0 / MODEL_FPS, placement)];
        let (page, _) = manifold_view::html::page(&clips, "manifold synth");
        manifold_motion::fsutil::write_atomic(p, page.as_bytes())?;
    }
    Ok(())
}

/// The report as text, from its JSON.
fn print(json: &serde_json::Value, args: &Args) {
    let r = |key: &str| json[key].as_f64().unwrap_or(f64::NAN);
    let stage = |key: &str| json["stage_seconds"][key].as_f64().unwrap_or(f64::NAN);
    let frames = json["frames"].as_u64().unwrap_or(0);
    println!("wrote {}: {} frames ({:.1} s) at 60 fps", args.out.display(), frames, frames as f64 / MODEL_FPS);
    println!(
        "  stages      footsteps {:.2} s, synthesis {:.2} s, constraints {:.2} s ({} iterations), output {:.2} s",
        stage("footsteps"),
        stage("synthesis"),
        stage("constraints"),
        args.iterations,
        stage("output")
    );
    let captures = match json["skating_ratio_captures"].as_f64() {
        Some(c) => format!("{c:.3}"),
        None => "not recorded in this checkpoint".into(),
    };
    println!(
        "  foot skate  {:.3} → {:.3} cm per contact frame; skating ratio {:.3} (training captures {captures})",
        r("foot_skate_before_cm"),
        r("foot_skate_cm"),
        r("skating_ratio"),
    );
    println!("  bones       {:.2} % length error", r("bone_length_error_percent"));
    println!(
        "  path        root {:.1} cm from it on average, {:.1} cm at most",
        r("path_error_mean_cm"),
        r("path_error_max_cm")
    );
    println!(
        "  speed       requested {:.2} m/s, achieved {:.2} m/s",
        r("speed_requested_m_s"),
        r("speed_achieved_m_s")
    );
}

/// The networks of two checkpoints, each checked to be of its kind.
pub fn load_models(gpu: &Gpu, regressor_path: &Path, footstepper_path: &Path) -> anyhow::Result<Models> {
    let (regressor, checkpoint) = Regressor::read(gpu, regressor_path).context("--regressor")?;
    let (stepper, own) = Footstepper::read(gpu, footstepper_path).context("--footstepper")?;
    for (path, c) in [(regressor_path, &checkpoint), (footstepper_path, &own)] {
        if c.mean.len() != CHANNELS || c.std.len() != CHANNELS {
            bail!(
                "{}: its normalisation has {} / {} channels, not {CHANNELS}",
                path.display(),
                c.mean.len(),
                c.std.len()
            );
        }
    }
    let cm: f64 = match checkpoint.meta.get("cm_per_unit") {
        None => 5.644,
        Some(text) => match text.parse::<f64>() {
            Ok(cm) if cm.is_finite() && (0.01..=1000.0).contains(&cm) => cm,
            _ => bail!("{}: `cm_per_unit` is `{text}`, not a length in (0.01, 1000] cm", regressor_path.display()),
        },
    };
    let original = checkpoint.meta.get("quirks").is_some_and(|q| q == "original");
    let proportions =
        checkpoint.proportions().map_err(|problem| anyhow::anyhow!("{}: {problem}", regressor_path.display()))?;
    Ok(Models {
        regressor,
        stepper,
        stepper_mean: own.mean.clone(),
        stepper_std: own.std.clone(),
        mean: checkpoint.mean.clone(),
        std: checkpoint.std.clone(),
        cm,
        quirks: if original { Quirks::Original } else { Quirks::Corrected },
        proportions,
        speed_range: speed_range(&checkpoint, cm),
        captures_skating_ratio: checkpoint.meta.get(SKATING_RATIO_KEY).and_then(|v| v.parse().ok()),
    })
}

/// The skeleton the result goes onto, and the turns that give it that skeleton's feet and shoulders
/// when the networks' body (`proportions`) has them in the canonical shape ([`clip::rig_turns`]).
pub fn onto(onto: &str, proportions: Proportions) -> anyhow::Result<(Target, clip::Turns)> {
    Ok(match onto {
        "canonical" => (Target::canonical(), clip::Turns::default()),
        other => {
            let path = Path::new(other);
            let (motion, warnings) = bvh::read_noting(path, bvh::Limits::default())?;
            crate::warn(&warnings);
            let binding = SkeletonChoice::Auto.bind(&motion, path)?;
            (Target::of(&motion, &binding), clip::rig_turns(&motion, &binding, proportions))
        }
    })
}

/// Foot skating before and after, the skating ratio, bone lengths, distance from the path, speed.
fn measure(before: &[f32], after: &[f32], trajectory: &path::Trajectory, cm: f64, requested: f64) -> serde_json::Value {
    let world = features::to_world(after, trajectory.placement, false);
    let frames = after.len() / CHANNELS;
    let joints = canonical::JOINTS;
    let (mut sum, mut max) = (0.0f64, 0.0f32);
    for t in 0..frames {
        let d = path::distance_to(&trajectory.polyline, world[t * joints]);
        sum += f64::from(d);
        max = max.max(d);
    }
    let hips: f64 = (0..frames)
        .map(|t| f64::from(path::distance_to(&trajectory.polyline, world[t * joints + canonical::joint::HIPS])))
        .sum::<f64>()
        / frames.max(1) as f64;
    let moving: Vec<usize> = (0..frames.saturating_sub(1)).filter(|&t| trajectory.speed[t] > 0.0).collect();
    let travelled: f64 = moving
        .iter()
        .map(|&t| {
            let d = world[(t + 1) * joints] - world[t * joints];
            f64::from(glam::Vec3::new(d.x, 0.0, d.z).length())
        })
        .sum();
    let achieved = travelled * cm / 100.0 * MODEL_FPS / moving.len().max(1) as f64;
    let e = metrics::errors(after, after);
    let lengths = cost::measured_lengths(after);
    let mean_bone = lengths[2..].iter().map(|&l| f64::from(l)).sum::<f64>() / (lengths.len() - 2) as f64;
    let local = features::to_world(after, Placement::default(), false);
    serde_json::json!({
        "foot_skate_before_cm": metrics::foot_skate(before, before) * cm,
        "foot_skate_cm": metrics::foot_skate(after, after) * cm,
        "skating_ratio": metrics::skating_ratio(&local, MODEL_FPS, cm),
        "skating_ratio_before": metrics::skating_ratio(&features::to_world(before, Placement::default(), false), MODEL_FPS, cm),
        "bone_length_error_cm": e.bone_length * cm,
        "bone_length_error_percent": 100.0 * e.bone_length / mean_bone.max(1e-9),
        "path_error_mean_cm": sum / frames.max(1) as f64 * cm,
        "path_error_max_cm": f64::from(max) * cm,
        "hips_path_error_mean_cm": hips * cm,
        "speed_requested_m_s": requested,
        "speed_achieved_m_s": achieved,
        "cm_per_unit": cm,
    })
}
