//! `manifold edit`: a clip projected onto the manifold and edited in its hidden space (spec §1.10):
//! its own contacts kept still, its bone lengths, its trajectory, and joints pinned where a
//! constraints file says.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use glam::{Quat, Vec3};
use manifold_core::Gpu;
use manifold_core::ops::pin::{Pin, Space};
use manifold_editor::{Cost, Decoder, EDIT_ADAM, EditGraph, Statistics, Term, chunks, cost, fill};
use manifold_model::manifold::Manifold;
use manifold_motion::clip::{self, Clip, MODEL_FPS, Target};
use manifold_motion::constraints::{self, PinSpec};
use manifold_motion::features::{self, Features, Placement};
use manifold_motion::layout::{self, CHANNELS};
use manifold_motion::retarget::SkeletonChoice;
use manifold_motion::{bvh, canonical, metrics};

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

/// A pin as the input file states it, resolved onto the features.
struct Resolved {
    spec: PinSpec,
    joint: usize,
    pin: Pin,
}

/// Checks each pin against the clip and turns it into feature channels, frames and units.
fn resolve(specs: &[PinSpec], clip: &Clip, f: &Features, path: &Path) -> anyhow::Result<Vec<Resolved>> {
    let skeleton = &clip.source.skeleton;
    let mapped: Vec<(usize, &str)> = (1..canonical::JOINTS)
        .filter_map(|j| clip.binding.indices[j].map(|i| (j, skeleton.joints[i].name.as_str())))
        .collect();
    let source_frames = clip.source.translations.len() / skeleton.len().max(1);
    let ratio = MODEL_FPS * clip.source.frame_time;
    let last = f.frames() - 1;
    let scale = clip.binding.scale;
    let mut out = Vec::new();
    for (k, spec) in specs.iter().enumerate() {
        let what = format!("{}: pin {} (joint `{}`)", path.display(), k + 1, spec.joint);
        let Some(&(joint, _)) = mapped.iter().find(|(_, name)| *name == spec.joint) else {
            let names: Vec<&str> = mapped.iter().map(|(_, n)| *n).collect();
            let known = skeleton.joints.iter().any(|j| j.name == spec.joint);
            let why = if known {
                "is in the file but not one of the joints the manifold models"
            } else {
                "is not a joint of the input"
            };
            bail!("{what} {why}; the joints that can be pinned are {}", names.join(", "));
        };
        let [a, b] = spec.frames;
        if a > b || b >= source_frames {
            bail!("{what}: frames [{a}, {b}] are outside the input's 0..={}", source_frames.saturating_sub(1));
        }
        if !(spec.position.iter().all(|v| v.is_finite()) && spec.weight.is_finite() && spec.weight >= 0.0) {
            bail!("{what}: the position must be finite and the weight a number ≥ 0");
        }
        let frame = |s: usize| ((s as f64 * ratio).round() as usize).min(last);
        let p = Vec3::new(spec.position[0] as f32, spec.position[1] as f32, spec.position[2] as f32) * scale;
        let (space, target) = match spec.space.as_str() {
            "world" => {
                let placement = f.placement;
                let flat = Quat::from_rotation_y(-placement.heading) * (Vec3::new(p.x, 0.0, p.z) - placement.origin);
                (Space::World, [flat.x, p.y - placement.floor, flat.z])
            }
            "root" => (Space::Local { relative: Some(layout::joint(canonical::joint::HIPS).start) }, p.to_array()),
            other => bail!("{what}: space `{other}`; use \"world\" or \"root\""),
        };
        let channel = layout::joint(joint).start;
        let pin = Pin { channel, space, first: frame(a), last: frame(b), target, weight: spec.weight as f32 };
        out.push(Resolved { spec: spec.clone(), joint, pin });
    }
    Ok(out)
}

/// Each pin's mean and largest distance from its target, in the input file's units.
fn pin_distances(pins: &[Resolved], data: &[f32], scale: f32) -> Vec<(f64, f64)> {
    let world = features::to_world(data, Placement::default(), false);
    pins.iter()
        .map(|r| {
            let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0usize);
            for t in r.pin.first..=r.pin.last {
                let q = match r.pin.space {
                    Space::World => world[t * canonical::JOINTS + r.joint],
                    Space::Local { .. } => {
                        let at = |j: usize| Vec3::from_slice(&data[t * CHANNELS + layout::joint(j).start..][..3]);
                        at(r.joint) - at(canonical::joint::HIPS)
                    }
                };
                let d = f64::from((q - Vec3::from(r.pin.target)).length() / scale);
                sum += d;
                max = max.max(d);
                n += 1;
            }
            (sum / n.max(1) as f64, max)
        })
        .collect()
}

/// Frames two chunks of a long clip share.
const OVERLAP: usize = 120;

/// The root's world path (θ, tx, tz per frame) of features, as the editor's world pins see it.
fn root_path(data: &[f32]) -> Vec<(f32, Vec3)> {
    let world = features::to_world(data, Placement::default(), false);
    let mut heading = 0.0f32;
    (0..data.len() / CHANNELS)
        .map(|t| {
            let here = (heading, world[t * canonical::JOINTS]);
            heading -= data[t * CHANNELS + layout::ROOT_YAW];
            here
        })
        .collect()
}

/// A pin as a chunk starting at `range.start` sees it: its frames shifted, clipped to the chunk, and
/// a world target moved into the chunk's own world (which starts at the chunk's first frame).
fn within(pin: &Pin, range: &std::ops::Range<usize>, path: &[(f32, Vec3)]) -> Option<Pin> {
    let (first, last) = (pin.first.max(range.start), pin.last.min(range.end - 1));
    if first > last {
        return None;
    }
    let mut target = pin.target;
    if pin.space == Space::World {
        let (heading, origin) = path[range.start];
        let flat = Quat::from_rotation_y(-heading) * (Vec3::new(target[0], 0.0, target[2]) - origin);
        target = [flat.x, target[1], flat.z];
    }
    Some(Pin { first: first - range.start, last: last - range.start, target, ..*pin })
}

/// A clip edited in chunks: its projection, the edit, and each term's value before and after
/// (weighted by each chunk's share of the clip; the chunks that hold pins have one term more).
pub struct Edited {
    pub projected: Vec<f32>,
    pub edited: Vec<f32>,
    pub names: Vec<&'static str>,
    pub before: Vec<f32>,
    pub after: Vec<f32>,
    pub seconds: f64,
    pub chunks: usize,
}

/// What a fix keeps of a broken capture: its values and their mask (see [`manifold_editor::fill`]),
/// frame-major.
#[derive(Clone, Copy)]
pub struct Known<'a> {
    pub values: &'a [f32],
    pub mask: &'a [f32],
}

/// Projects `data` (frame-major features) onto the manifold and edits it for `iterations`: the
/// contacts of `labels` still (`data` itself unless given), bones at `lengths`, the trajectory of
/// `labels`, `pins`, and the `known` values; in chunks of at most `max` frames, blended where they
/// overlap. The contacts come back as those of `labels`.
#[allow(clippy::too_many_arguments)]
pub fn edit_features(
    gpu: &Gpu,
    model: &Manifold,
    decoder: &manifold_editor::decoder::Folded,
    data: &[f32],
    labels: Option<&[f32]>,
    known: Option<Known<'_>>,
    pins: &[Pin],
    lengths: &[f32],
    iterations: usize,
    max: usize,
) -> anyhow::Result<Edited> {
    let frames = data.len() / CHANNELS;
    let labels = labels.unwrap_or(data);
    let chunks = chunks::plan(frames, max, OVERLAP.min(max / 4))?;
    let path = root_path(labels);
    let (mut names, mut before, mut after): (Vec<&str>, Vec<f32>, Vec<f32>) = Default::default();
    let (mut projected, mut edited) = (Vec::new(), Vec::new());
    let clock = std::time::Instant::now();
    for range in &chunks {
        let (hidden, padded) = model.encode(gpu, &data[range.start * CHANNELS..range.end * CHANNELS])?;
        let part = &labels[range.start * CHANNELS..range.end * CHANNELS];
        let mut terms = vec![
            Term::FootSliding { contacts: cost::channels(part, layout::CONTACTS, padded) },
            Term::BoneLengths { lengths: lengths.to_vec() },
            Term::Trajectory { target: cost::channels(part, layout::ROOT_MOTION, padded) },
        ];
        let local: Vec<Pin> = pins.iter().filter_map(|pin| within(pin, range, &path)).collect();
        if !local.is_empty() {
            terms.push(Term::Pins(local));
        }
        if let Some(Known { values, mask }) = known {
            let (values, mask) = (
                &values[range.start * CHANNELS..range.end * CHANNELS],
                &mask[range.start * CHANNELS..range.end * CHANNELS],
            );
            terms.push(Term::Known {
                target: cost::channels(values, 0..CHANNELS, padded),
                weights: cost::channels(mask, 0..CHANNELS, padded),
            });
        }
        let (mean, std) = (&model.checkpoint.mean, &model.checkpoint.std);
        let cost = Cost::of(terms, model.quirks());
        let mut graph = EditGraph::new(gpu, decoder, Statistics { mean, std }, &hidden, padded, &cost, EDIT_ADAM)?;
        if graph.term_names().len() > names.len() {
            names = graph.term_names().to_vec();
            before.resize(names.len(), 0.0);
            after.resize(names.len(), 0.0);
        }
        let share = range.len() as f32 / frames as f32;
        graph.cost(gpu)?.iter().zip(&mut before).for_each(|(v, sum)| *sum += share * v);
        let mut motion = graph.motion(gpu)?;
        motion.truncate(range.len() * CHANNELS);
        projected.push(motion);
        graph.run(gpu, iterations, 0)?;
        graph.cost(gpu)?.iter().zip(&mut after).for_each(|(v, sum)| *sum += share * v);
        let mut motion = graph.motion(gpu)?;
        motion.truncate(range.len() * CHANNELS);
        edited.push(motion);
    }
    let seconds = clock.elapsed().as_secs_f64();
    let keep_labels = |mut out: Vec<f32>| {
        for t in 0..frames {
            out[t * CHANNELS..][layout::REFERENCE].fill(0.0);
            for c in layout::CONTACTS {
                out[t * CHANNELS + c] = labels[t * CHANNELS + c];
            }
        }
        out
    };
    Ok(Edited {
        projected: keep_labels(chunks::blend(frames, CHANNELS, &chunks, &projected)?),
        edited: keep_labels(chunks::blend(frames, CHANNELS, &chunks, &edited)?),
        names,
        before,
        after,
        seconds,
        chunks: chunks.len(),
    })
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let gpu = Gpu::new()?;
    let model = crate::load_model(&gpu, &args.model)?;
    let decoder = Decoder::of(&gpu, &model.model)?.fold();
    let clip = crate::load_clip(&args.input, &SkeletonChoice::parse(&args.skeleton)?, MODEL_FPS)?;
    let f = model.features(&clip);
    let frames = f.frames();
    let pins = match &args.constraints {
        Some(p) => resolve(&constraints::read(p)?, &clip, &f, p)?,
        None => Vec::new(),
    };
    let max = args.chunk_frames.unwrap_or_else(|| EditGraph::max_frames(&gpu, model.model.config.hidden));
    let lengths = cost::measured_lengths(&f.data);
    let raw: Vec<Pin> = pins.iter().map(|r| r.pin).collect();
    let Edited { projected, edited, names, before: before_terms, after: after_terms, seconds, chunks } =
        edit_features(&gpu, &model, &decoder, &f.data, None, None, &raw, &lengths, args.iterations, max)?;

    let target = Target::following(&clip.source, &clip.binding, MODEL_FPS);
    let motion = clip::to_motion(&edited, f.frame_time, f.placement, &target)?;
    bvh::write(&motion, &args.out).with_context(|| format!("writing {}", args.out.display()))?;

    let cm = clip.binding.cm_per_unit();
    let scale = clip.binding.scale;
    let moved = metrics::errors(&projected, &edited);
    let distances = pin_distances(&pins, &edited, scale);
    let before_distances = pin_distances(&pins, &projected, scale);
    let json = serde_json::json!({
        "out": args.out.display().to_string(),
        "frames": frames,
        "iterations": args.iterations,
        "edit_seconds": seconds,
        "chunks": chunks,
        "terms": names.iter().zip(before_terms.iter().zip(&after_terms))
            .map(|(n, (b, a))| (n.to_string(), serde_json::json!({"before": b, "after": a})))
            .collect::<serde_json::Map<_, _>>(),
        "foot_skate_input_cm": metrics::foot_skate(&f.data, &f.data) * cm,
        "foot_skate_projected_cm": metrics::foot_skate(&f.data, &projected) * cm,
        "foot_skate_cm": metrics::foot_skate(&f.data, &edited) * cm,
        "mpjpe_from_projection_cm": moved.mpjpe * cm,
        "mpjpe_from_input_cm": metrics::errors(&f.data, &edited).mpjpe * cm,
        "pins": pins.iter().zip(distances.iter().zip(&before_distances)).map(|(r, ((mean, max), (was, _)))| serde_json::json!({
            "joint": r.spec.joint, "frames": r.spec.frames, "space": r.spec.space,
            "distance_before": was, "distance_mean": mean, "distance_max": max, "unit_cm": clip.binding.map.unit_cm,
        })).collect::<Vec<_>>(),
    });
    if let Some(p) = &args.preview {
        let clips = [("input", f.data.as_slice()), ("projected", &projected), ("edited", &edited)];
        manifold_view::png::write_features(p, &clips, f.frame_time, f.placement)?;
    }
    if args.json {
        println!("{json}");
        return Ok(());
    }
    println!(
        "wrote {}: {frames} frames at 60 fps, {} iterations in {seconds:.2} s",
        args.out.display(),
        args.iterations
    );
    for (n, (b, a)) in names.iter().zip(before_terms.iter().zip(&after_terms)) {
        println!("  {n:<13} {b:.5} → {a:.5}");
    }
    let number = |key: &str| json[key].as_f64().unwrap_or(f64::NAN);
    println!(
        "  foot skate    input {:.3}, projected {:.3}, edited {:.3} cm per contact frame",
        number("foot_skate_input_cm"),
        number("foot_skate_projected_cm"),
        number("foot_skate_cm")
    );
    println!("  moved         {:.2} cm mean joint distance from the unedited projection", moved.mpjpe * cm);
    for (r, (mean, max)) in pins.iter().zip(&distances) {
        println!("  pin {:<9} {:.3} mean, {:.3} max from its target (file units)", r.spec.joint, mean, max);
    }
    Ok(())
}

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
    decoder: &manifold_editor::decoder::Folded,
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
    let mut fixed = edit_features(gpu, model, decoder, &source, Some(&labels), known, &[], &lengths, iterations, max)?;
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
    let cm = clip.binding.cm_per_unit();
    let measure = |data: &[f32]| {
        let e = metrics::errors(data, data);
        serde_json::json!({
            "foot_skate_cm": metrics::foot_skate(&f.data, data) * cm,
            "bone_length_jitter_cm": e.bone_length * cm,
        })
    };
    let json = serde_json::json!({
        "out": args.out.display().to_string(),
        "frames": f.frames(),
        "iterations": args.iterations,
        "seconds": fixed.seconds,
        "input": measure(&f.data),
        "projected": measure(&fixed.projected),
        "fixed": measure(&fixed.edited),
        "moved_from_input_cm": metrics::errors(&f.data, &fixed.edited).mpjpe * cm,
    });
    if args.json {
        println!("{json}");
        return Ok(());
    }
    println!(
        "wrote {}: {} frames, projection and {} iterations in {:.2} s",
        args.out.display(),
        f.frames(),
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
    Ok(())
}
