//! Using a trained or imported model: `import-holden`, `reconstruct` and `eval`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use manifold_core::Gpu;
use manifold_model::holden;
use manifold_model::manifold::{Corruption, Manifold};
use manifold_motion::clip::{self, Clip, MODEL_FPS, Target};
use manifold_motion::features::{self, Placement};
use manifold_motion::layout::CHANNELS;
use manifold_motion::metrics::{self, Errors};
use manifold_motion::retarget::SkeletonChoice;
use manifold_motion::{bvh, canonical, dataset};

#[derive(clap::Args)]
pub struct ImportArgs {
    /// The released network_core.npz or network_footstepper.npz.
    network: PathBuf,
    /// Its normalisation: preprocess_core.npz for the CAE; preprocess_footstepper.npz and
    /// preprocess_core.npz (the footstepper reads root motion normalised as the CAE does) for Γ.
    #[arg(required = true, num_args = 1..=2)]
    preprocess: Vec<PathBuf>,
    /// The checkpoint to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn import_holden(args: &ImportArgs) -> anyhow::Result<()> {
    let arrays =
        manifold_model::npz::read(&args.network).map_err(|e| anyhow::anyhow!("{}: {}", e.path.display(), e.problem))?;
    let has = |path: &Path, key: &str| manifold_model::npz::read(path).is_ok_and(|a| a.contains_key(key));
    let (checkpoint, what) = if arrays.contains_key("L001_W") {
        let find = |key: &str, file: &str| {
            args.preprocess.iter().find(|p| has(p, key)).with_context(|| {
                format!("the footstepper needs {file} (the file with `{key}`) among the normalisation files")
            })
        };
        let (own, core) = (find("Wmean", "preprocess_footstepper.npz")?, find("Xmean", "preprocess_core.npz")?);
        (holden::import_footstepper(&args.network, own, core)?, "the released foot-contact network Γ")
    } else {
        if args.preprocess.len() != 1 {
            bail!("the CAE takes one normalisation file, preprocess_core.npz");
        }
        (holden::import_core(&args.network, &args.preprocess[0])?, "the released 2016 CAE")
    };
    checkpoint.write(&args.out)?;
    let count: usize = checkpoint.params.iter().map(|p| p.data.len()).sum();
    println!("wrote {}: {what}, {count} parameters, kernels reversed in time, original quirks", args.out.display());
    Ok(())
}

/// What `reconstruct` and `eval` share: the model, the corruption and the input's joint map.
#[derive(clap::Args)]
struct Using {
    /// A checkpoint (from `train` or `import-holden`).
    #[arg(long)]
    model: PathBuf,
    /// Corrupt the input first: dropout:RATE, missing-joint:JOINT or stepped:FRAMES.
    #[arg(long)]
    corrupt: Option<String>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Joint map of the input: auto, cmu, bandai or a TOML file.
    #[arg(long, default_value = "auto")]
    skeleton: String,
}

impl Using {
    /// The flags read first, so that a mistyped one is refused before the GPU and the model open.
    fn open(&self) -> anyhow::Result<(Gpu, Manifold, Option<Corruption>, SkeletonChoice)> {
        let (corruption, choice) = (self.corruption()?, SkeletonChoice::parse(&self.skeleton)?);
        let gpu = Gpu::new()?;
        let model = crate::load_model(&gpu, &self.model)?;
        Ok((gpu, model, corruption, choice))
    }

    fn corruption(&self) -> anyhow::Result<Option<Corruption>> {
        self.corrupt.as_deref().map(Corruption::parse).transpose().map_err(anyhow::Error::msg)
    }
}

#[derive(clap::Args)]
pub struct ReconstructArgs {
    #[command(flatten)]
    using: Using,
    #[arg(long)]
    input: PathBuf,
    /// The projected clip, on the input's own skeleton. With --corrupt the corrupted clip is written
    /// beside it as NAME.corrupted.bvh.
    #[arg(long)]
    output: PathBuf,
    /// Also write a filmstrip: input, (corrupted,) reconstruction.
    #[arg(long)]
    preview: Option<PathBuf>,
}

pub fn reconstruct(args: &ReconstructArgs) -> anyhow::Result<()> {
    let (gpu, model, corruption, choice) = args.using.open()?;
    let clip = crate::load_clip(&args.input, &choice, MODEL_FPS)?;
    let features = model.features(&clip);
    let cm = clip.binding.cm_per_unit();
    let input = match corruption {
        Some(c) => model.corrupt(&features.data, c, args.using.seed),
        None => features.data.clone(),
    };
    let output = model.reconstruct(&gpu, &input)?;
    let target = Target::following(&clip.source, &clip.binding, MODEL_FPS);
    let write = |data: &[f32], path: &Path| -> anyhow::Result<()> {
        let motion = clip::to_motion(data, features.frame_time, features.placement, &target)?;
        bvh::write(&motion, path).with_context(|| format!("writing {}", path.display()))
    };
    write(&output, &args.output)?;
    let e = metrics::errors(&features.data, &output);
    println!(
        "wrote {}: mean joint error {:.2} cm (root-local), {:.2} cm (world)",
        args.output.display(),
        e.mpjpe * cm,
        e.mpjpe_world * cm
    );
    let mut clips = vec![("input", features.data.clone())];
    if corruption.is_some() {
        let path = args.output.with_extension("corrupted.bvh");
        write(&input, &path)?;
        let c = metrics::errors(&features.data, &input);
        println!("wrote {}: mean joint error {:.2} cm (root-local)", path.display(), c.mpjpe * cm);
        clips.push(("corrupted", input));
    }
    clips.push(("reconstruction", output));
    if let Some(path) = &args.preview {
        let views: Vec<_> = clips
            .iter()
            .map(|(name, data)| {
                manifold_view::ViewClip::from_features(name, data, features.frame_time, features.placement)
            })
            .collect();
        manifold_view::png::write(&views, manifold_view::png::Filmstrip::default(), path)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    using: Using,
    /// BVH files or folders.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// With --corrupt: also fix each corrupted clip as `manifold fix` does, told which values the
    /// corruption lost (interpolation over them, the projection, then the constraint pass with the
    /// kept values), and measure it beside the projection alone and a plain baseline: linear
    /// interpolation over the lost values.
    #[arg(long, requires = "corrupt")]
    fix: bool,
    /// The constraint pass's iterations for --fix.
    #[arg(long, default_value_t = 50)]
    iterations: usize,
    /// With --corrupt: draw the corruption N times, the k-th from --seed + k (as a run with that
    /// seed draws it), and report the projection's gain over each draw, their range and their mean,
    /// over every clip and (--json, under each file) for each clip.
    /// At 50 % dropout the gain moves from one draw to the next by a few hundredths over the 40
    /// cmu-daz clips, and by tenths over two clips. Only dropout is drawn: a missing joint or a
    /// stepped clip loses the same values from every seed, and is refused with N > 1.
    #[arg(long, default_value_t = 1, requires = "corrupt", value_parser = clap::value_parser!(u64).range(1..=100))]
    masks: u64,
    /// Also report the clips whose file name contains TEXT (repeatable) as a group of their own,
    /// and the clips in no group as one more: the performers `prepare --hold-out` kept out of a
    /// fine-tune beside the clips it trained on, say, or one subject's takes beside the rest. A
    /// clip may be in several groups. Each group's figures are weighted by frames, as the totals
    /// are (--json: under "groups", the rest with a null name); a TEXT no input's name contains is
    /// refused.
    #[arg(long, value_name = "TEXT")]
    group: Vec<String>,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// The figures of the clips among `rows` (`eval`'s per-file JSON) that `member` takes, weighted
/// by each clip's frames, as the totals are: root-local, world and bone error, and with a
/// corruption the denoising gain.
fn group_json(
    rows: &[serde_json::Value],
    name: serde_json::Value,
    member: impl Fn(&Path) -> bool,
) -> serde_json::Value {
    let members: Vec<&serde_json::Value> =
        rows.iter().filter(|row| member(Path::new(row["path"].as_str().unwrap_or_default()))).collect();
    let frames: u64 = members.iter().map(|row| row["frames"].as_u64().unwrap_or(0)).sum();
    let mean = |key: &str| -> serde_json::Value {
        let sum: Option<f64> = members.iter().map(|row| Some(row[key].as_f64()? * row["frames"].as_f64()?)).sum();
        match sum {
            Some(sum) if frames > 0 => (sum / frames as f64).into(),
            _ => serde_json::Value::Null,
        }
    };
    let mut json = serde_json::json!({
        "name": name,
        "clips": members.len(),
        "frames": frames,
        "mpjpe_cm": mean("mpjpe_cm"),
        "mpjpe_world_cm": mean("mpjpe_world_cm"),
        "bone_length_error_cm": mean("bone_length_error_cm"),
        "root_velocity_error_cm_per_frame": mean("root_velocity_error_cm_per_frame"),
    });
    if let (Some(input), Some(projected)) =
        (mean("corrupted_input_mpjpe_cm").as_f64(), mean("corrupted_mpjpe_cm").as_f64())
    {
        json["corrupted_input_mpjpe_cm"] = input.into();
        json["corrupted_mpjpe_cm"] = projected.into();
        json["denoising_gain"] = (input / projected.max(1e-12)).into();
    }
    json
}

/// The mean distance of one joint between two clips, root-local.
fn joint_error(reference: &[f32], test: &[f32], joint: usize) -> f64 {
    let frames = (reference.len() / CHANNELS).min(test.len() / CHANNELS);
    let range = manifold_motion::layout::joint(joint);
    let sum: f64 = (0..frames)
        .map(|t| {
            let (a, b) = (&reference[t * CHANNELS..][range.clone()], &test[t * CHANNELS..][range.clone()]);
            a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>().sqrt()
        })
        .sum();
    sum / frames.max(1) as f64
}

#[derive(Default, Clone)]
struct Sum {
    frames: f64,
    errors: Errors,
    input_skate: f64,
    /// The missing joint's own error, cm, frame-weighted.
    joint: f64,
    /// The published skating ratio (GMD), input and output, frame-weighted.
    ratio_input: f64,
    ratio: f64,
    /// Each clip's |root drift| and |turning drift|, frame-weighted: unlike the mean drift in
    /// `errors`, a clip that drifts left does not cancel one that drifts right.
    drift: f64,
    yaw_drift: f64,
}

impl Sum {
    fn add(&mut self, e: Errors, input_skate: f64, frames: usize, cm: f64) {
        let (w, e) = (frames as f64, reported(e, cm));
        self.frames += w;
        self.errors.mpjpe += e.mpjpe * w;
        self.errors.mpjpe_world += e.mpjpe_world * w;
        self.errors.foot_skate += e.foot_skate * w;
        self.errors.bone_length += e.bone_length * w;
        self.errors.root_velocity += e.root_velocity * w;
        self.errors.yaw_velocity += e.yaw_velocity * w;
        self.errors.root_drift[0] += e.root_drift[0] * w;
        self.errors.root_drift[1] += e.root_drift[1] * w;
        self.errors.yaw_drift += e.yaw_drift * w;
        self.drift += e.root_drift_length() * w;
        self.yaw_drift += e.yaw_drift.abs() * w;
        self.input_skate += input_skate * cm * w;
    }

    fn mean(&self) -> (Errors, f64) {
        let n = self.frames.max(1.0);
        let e = self.errors;
        (
            Errors {
                mpjpe: e.mpjpe / n,
                mpjpe_world: e.mpjpe_world / n,
                foot_skate: e.foot_skate / n,
                bone_length: e.bone_length / n,
                root_velocity: e.root_velocity / n,
                yaw_velocity: e.yaw_velocity / n,
                root_drift: e.root_drift.map(|d| d / n),
                yaw_drift: e.yaw_drift / n,
            },
            self.input_skate / n,
        )
    }
}

/// Errors in the units `eval` reports: centimetres (`cm` per canonical unit) and degrees.
fn reported(e: Errors, cm: f64) -> Errors {
    Errors {
        mpjpe: e.mpjpe * cm,
        mpjpe_world: e.mpjpe_world * cm,
        foot_skate: e.foot_skate * cm,
        bone_length: e.bone_length * cm,
        root_velocity: e.root_velocity * cm,
        yaw_velocity: e.yaw_velocity.to_degrees(),
        root_drift: e.root_drift.map(|d| d * cm),
        yaw_drift: e.yaw_drift.to_degrees(),
    }
}

/// The `count` clips of highest root-local error, as `name 12.3 cm, …`.
fn worst_clips(rows: &[serde_json::Value], count: usize) -> String {
    let error = |row: &serde_json::Value| row["mpjpe_cm"].as_f64().unwrap_or(f64::NAN);
    let mut order: Vec<&serde_json::Value> = rows.iter().collect();
    order.sort_by(|a, b| error(b).total_cmp(&error(a)));
    let name = |row: &serde_json::Value| {
        let path = Path::new(row["path"].as_str().unwrap_or_default());
        path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
    };
    order.iter().take(count).map(|row| format!("{} {:.2} cm", name(row), error(row))).collect::<Vec<_>>().join(", ")
}

/// The `count` joints of highest root-local error, each with its fixed offset, as
/// `LeftFoot 9.5 cm (offset 5.0), …`.
fn worst_joints(e: &metrics::JointErrors, count: usize) -> String {
    let mut order: Vec<usize> = (0..e.mpjpe.len()).collect();
    order.sort_by(|&a, &b| e.mpjpe[b].total_cmp(&e.mpjpe[a]));
    let row =
        |k: usize| format!("{} {:.2} cm (offset {:.2})", canonical::NAMES[k + 1], e.mpjpe[k], e.offset[k].length());
    order.iter().take(count).map(|&k| row(k)).collect::<Vec<_>>().join(", ")
}

/// The corrupted input's and the projection's root-local error over every clip, for each of
/// `eval --masks` draws of the corruption: the denoising gain of each draw is their ratio.
struct Draws {
    /// The first draw's seed; the k-th is `seed + k`, and clip `i` of it `seed + k + i`.
    seed: u64,
    /// Frame-weighted sums of cm, one per draw, over `frames`.
    corrupted: Vec<f64>,
    projected: Vec<f64>,
    frames: f64,
}

impl Draws {
    fn new(seed: u64, count: u64) -> Draws {
        let zeros = vec![0.0; count as usize];
        Draws { seed, corrupted: zeros.clone(), projected: zeros, frames: 0.0 }
    }

    /// Draws `k` = 1, 2, … of the clip `clip` of the run (`features`, at `cm` per unit), the
    /// draw 0 being the one `eval` reports in full; returns the clip's own gain at each.
    fn add_more(
        &mut self,
        gpu: &Gpu,
        model: &Manifold,
        features: &[f32],
        corruption: Corruption,
        clip: usize,
        cm: f64,
    ) -> anyhow::Result<Vec<f64>> {
        let n = features.len() / CHANNELS;
        let mut gains = Vec::with_capacity(self.corrupted.len().saturating_sub(1));
        for k in 1..self.corrupted.len() {
            let seed = self.seed.wrapping_add(k as u64).wrapping_add(clip as u64);
            let bad = model.corrupt(features, corruption, seed);
            let back = model.reconstruct(gpu, &bad)?;
            gains.push(self.add(k, metrics::errors(features, &bad), metrics::errors(features, &back), n, cm));
        }
        Ok(gains)
    }

    /// Adds a clip of `n` frames to draw `k`, and returns the clip's own gain there.
    fn add(&mut self, k: usize, corrupted: Errors, projected: Errors, n: usize, cm: f64) -> f64 {
        let (corrupted, projected) = (reported(corrupted, cm).mpjpe, reported(projected, cm).mpjpe);
        self.corrupted[k] += corrupted * n as f64;
        self.projected[k] += projected * n as f64;
        if k == 0 {
            self.frames += n as f64;
        }
        corrupted / projected.max(1e-12)
    }

    fn gains(&self) -> Vec<f64> {
        self.corrupted.iter().zip(&self.projected).map(|(c, p)| c / p.max(1e-12)).collect()
    }

    fn json(&self) -> serde_json::Value {
        let gains = self.gains();
        let n = self.frames.max(1.0);
        let draws: Vec<_> = (0..gains.len())
            .map(|k| {
                serde_json::json!({
                    "seed": self.seed.wrapping_add(k as u64),
                    "gain": gains[k],
                    "corrupted_input_mpjpe_cm": self.corrupted[k] / n,
                    "corrupted_mpjpe_cm": self.projected[k] / n,
                })
            })
            .collect();
        let mut json = spread(&gains);
        json["draws"] = draws.into();
        json
    }
}

/// The mean and range of denoising gains over draws of the corruption.
fn spread(gains: &[f64]) -> serde_json::Value {
    serde_json::json!({
        "gain_mean": gains.iter().sum::<f64>() / gains.len().max(1) as f64,
        "gain_min": gains.iter().copied().fold(f64::INFINITY, f64::min),
        "gain_max": gains.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    })
}

/// The ways a corrupted clip is measured, in the order `eval` reports them.
const METHODS: [&str; 4] = ["corrupted", "baseline", "projected", "fixed"];

pub fn eval(args: &EvalArgs) -> anyhow::Result<()> {
    if args.using.corruption()?.is_some_and(|c| args.masks > 1 && !c.is_random()) {
        anyhow::bail!(
            "--masks {} draws the corruption from {} seeds, but `{}` loses the same values from every seed, \
             so each draw would be the first; use --masks with dropout:RATE, or leave it out",
            args.masks,
            args.masks,
            args.using.corrupt.as_deref().unwrap_or_default()
        );
    }
    let files = dataset::collect_inputs(&args.inputs)?;
    // A group no input is in is a mistyped name, found before the model is read.
    for text in &args.group {
        let group = std::slice::from_ref(text);
        if text.is_empty() || !files.iter().any(|f| dataset::held_out_by_name(f, group)) {
            bail!(
                "--group {text:?}: no input's file name contains it ({} files given); give part of a file name, as \
                 `--group 08_` takes 08_01.bvh, 08_02.bvh, …",
                files.len()
            );
        }
    }
    let (gpu, model, corruption, choice) = args.using.open()?;
    let fixing = if args.fix {
        let decoder = manifold_editor::Decoder::of(&gpu, &model.model)?.fold();
        Some((decoder, manifold_editor::EditGraph::max_frames(&gpu, model.model.config.hidden)))
    } else {
        None
    };
    let (mut clean, mut corrupted, mut projected) = (Sum::default(), Sum::default(), Sum::default());
    let mut methods: Vec<Sum> = vec![Sum::default(); METHODS.len()];
    let mut draws = Draws::new(args.using.seed, args.masks);
    let mut frames = 0usize;
    let mut clips = 0usize;
    // Every joint's displacement in every frame, in cm, to split the error by joint.
    let mut displacements = Vec::new();
    // Each bone's length error in cm, times the frames it was measured on.
    let mut bone_sums = vec![0.0f64; metrics::BONES.len()];
    // Each clip's own figures, for finding the clips a model fails on.
    let mut rows = Vec::new();
    for (i, path) in files.iter().enumerate() {
        let clip = match Clip::load(path, &choice, MODEL_FPS) {
            Ok(clip) => {
                crate::warn(&clip.warnings);
                clip
            }
            Err(e) => {
                eprintln!("skipped {}: {e}", path.display());
                continue;
            }
        };
        let f = model.features(&clip);
        let cm = clip.binding.cm_per_unit();
        let n = f.frames();
        let input_skate = metrics::foot_skate(&f.data, &f.data);
        let output = model.reconstruct(&gpu, &f.data)?;
        let (own, bones) = metrics::errors_by_bone(&f.data, &output);
        displacements.extend(metrics::joint_displacements(&f.data, &output).into_iter().map(|d| d * cm as f32));
        for (sum, e) in bone_sums.iter_mut().zip(bones) {
            *sum += e * cm * n as f64;
        }
        clean.add(own, input_skate, n, cm);
        let own = reported(own, cm);
        let mut row = serde_json::json!({
            "path": path.display().to_string(),
            "frames": n,
            "mpjpe_cm": own.mpjpe,
            "mpjpe_world_cm": own.mpjpe_world,
            "bone_length_error_cm": own.bone_length,
            "root_velocity_error_cm_per_frame": own.root_velocity,
            "yaw_velocity_error_deg_per_frame": own.yaw_velocity,
            "root_drift_cm_per_frame": own.root_drift_length(),
            "root_drift_xz_cm_per_frame": own.root_drift,
            "yaw_drift_deg_per_frame": own.yaw_drift.abs(),
        });
        let ratio = |data: &[f32]| {
            metrics::skating_ratio(&features::to_world(data, Placement::default(), false), MODEL_FPS, cm)
        };
        clean.ratio_input += ratio(&f.data) * n as f64;
        clean.ratio += ratio(&output) * n as f64;
        if let Some(c) = corruption {
            let (bad, mask) = model.corrupt_with_mask(&f.data, c, args.using.seed.wrapping_add(i as u64));
            let back = model.reconstruct(&gpu, &bad)?;
            let (noisy, denoised) = (metrics::errors(&f.data, &bad), metrics::errors(&f.data, &back));
            corrupted.add(noisy, input_skate, n, cm);
            projected.add(denoised, input_skate, n, cm);
            let first = draws.add(0, noisy, denoised, n, cm);
            let more = draws.add_more(&gpu, &model, &f.data, c, i, cm)?;
            if args.masks > 1 {
                // The clip's own gain at each draw, the k-th as a run with --seed + k gives it.
                let gains: Vec<f64> = std::iter::once(first).chain(more).collect();
                let mut own = spread(&gains);
                own["gains"] = gains.into();
                row["denoising_over_masks"] = own;
            }
            row["corrupted_input_mpjpe_cm"] = reported(noisy, cm).mpjpe.into();
            row["corrupted_mpjpe_cm"] = reported(denoised, cm).mpjpe.into();
            // The plain baseline knows what the fix knows. Lost values: interpolated over (the kept
            // frames for held ones, the mean pose for a missing joint). Dropout noise, whose kept
            // values are rescaled too: a centred 7-frame moving average.
            let (plain, lost) = match c {
                Corruption::Dropout(_) => (manifold_editor::fill::smooth(&bad, 3), crate::edit::Lost::Noise),
                _ => (manifold_editor::fill::interpolate(&bad, &mask), crate::edit::Lost::Values(&mask)),
            };
            let mut outputs = vec![Some(bad.clone()), Some(plain), Some(back), None];
            if let Some((decoder, max)) = &fixing {
                let fixed = crate::edit::fix_features(&gpu, &model, decoder, &bad, lost, args.iterations, *max)?;
                outputs[3] = Some(fixed.edited);
            }
            for (sum, out) in methods.iter_mut().zip(&outputs) {
                if let Some(out) = out {
                    sum.add(metrics::errors(&f.data, out), input_skate, n, cm);
                    if let Corruption::MissingJoint(j) = c {
                        sum.joint += joint_error(&f.data, out, j) * cm * n as f64;
                    }
                }
            }
        }
        rows.push(row);
        frames += n;
        clips += 1;
    }
    if clips == 0 {
        bail!("none of the {} files could be evaluated", files.len());
    }
    let (e, skate_in) = clean.mean();
    let (drift, turn) = (clean.drift / clean.frames.max(1.0), clean.yaw_drift / clean.frames.max(1.0));
    let mut json = serde_json::json!({
        "clips": clips,
        "frames": frames,
        "mpjpe_cm": e.mpjpe,
        "mpjpe_world_cm": e.mpjpe_world,
        "foot_skate_cm_per_frame": e.foot_skate,
        "foot_skate_input_cm_per_frame": skate_in,
        "bone_length_error_cm": e.bone_length,
        "root_velocity_error_cm_per_frame": e.root_velocity,
        "yaw_velocity_error_deg_per_frame": e.yaw_velocity,
        "root_drift_cm_per_frame": drift,
        "root_drift_xz_cm_per_frame": e.root_drift,
        "yaw_drift_deg_per_frame": turn,
        "skating_ratio": clean.ratio / frames.max(1) as f64,
        "skating_ratio_input": clean.ratio_input / frames.max(1) as f64,
    });
    let by_joint = metrics::joint_errors(&displacements);
    json["fixed_offset_cm"] = by_joint.mean_offset().into();
    json["mpjpe_less_fixed_offsets_cm"] = by_joint.mean_less_offset().into();
    json["joints"] = (0..by_joint.mpjpe.len())
        .map(|k| {
            let o = by_joint.offset[k];
            serde_json::json!({
                "joint": canonical::NAMES[k + 1],
                "mpjpe_cm": by_joint.mpjpe[k],
                "fixed_offset_cm": [o.x, o.y, o.z],
                "mpjpe_less_fixed_offset_cm": by_joint.less_offset[k],
                // The bone that ends at this joint (none ends at the hips).
                "bone_length_error_cm": k.checked_sub(metrics::BONES.start - 1).map(|b| bone_sums[b] / frames.max(1) as f64),
            })
        })
        .collect::<Vec<_>>()
        .into();
    if corruption.is_some() {
        let (c, _) = corrupted.mean();
        let (p, _) = projected.mean();
        let extra = serde_json::json!({
            "corruption": args.using.corrupt,
            "corrupted_input_mpjpe_cm": c.mpjpe,
            "corrupted_mpjpe_cm": p.mpjpe,
            "corrupted_mpjpe_world_cm": p.mpjpe_world,
            "corrupted_foot_skate_cm_per_frame": p.foot_skate,
            "corrupted_bone_length_error_cm": p.bone_length,
        });
        if let (Some(a), Some(b)) = (json.as_object_mut(), extra.as_object()) {
            a.extend(b.clone());
        }
        let table: serde_json::Map<String, serde_json::Value> = METHODS
            .iter()
            .zip(&methods)
            .filter(|(_, sum)| sum.frames > 0.0)
            .map(|(name, sum)| {
                let (e, _) = sum.mean();
                let mut row = serde_json::json!({
                    "mpjpe_cm": e.mpjpe, "mpjpe_world_cm": e.mpjpe_world,
                    "foot_skate_cm_per_frame": e.foot_skate, "bone_length_error_cm": e.bone_length,
                });
                if matches!(corruption, Some(Corruption::MissingJoint(_))) {
                    row["joint_error_cm"] = (sum.joint / sum.frames).into();
                }
                (name.to_string(), row)
            })
            .collect();
        json["methods"] = table.into();
        if args.masks > 1 {
            json["denoising_over_masks"] = draws.json();
        }
    }
    if !args.group.is_empty() {
        let mut groups: Vec<serde_json::Value> = args
            .group
            .iter()
            .map(|text| {
                group_json(&rows, text.as_str().into(), |f| dataset::held_out_by_name(f, std::slice::from_ref(text)))
            })
            .collect();
        let rest = group_json(&rows, serde_json::Value::Null, |f| !dataset::held_out_by_name(f, &args.group));
        if rest["clips"].as_u64() != Some(0) {
            groups.push(rest);
        }
        json["groups"] = groups.into();
    }
    json["files"] = rows.into();
    if args.json {
        println!("{json}");
    } else {
        println!("{clips} clips, {frames} frames at 60 fps");
        println!("  reconstruction  {:.2} cm root-local, {:.2} cm world", e.mpjpe, e.mpjpe_world);
        println!(
            "  root motion     {:.3} cm/frame off in velocity, {:.3}°/frame in turning",
            e.root_velocity, e.yaw_velocity
        );
        println!(
            "  root drift      {drift:.3} cm/frame steady in a clip (on average {:+.3} sideways, {:+.3} forward), \
             {turn:.3}°/frame in turning: what grows the world error",
            e.root_drift[0], e.root_drift[1]
        );
        println!("  foot skating    {:.3} cm/frame on contact frames (input {:.3})", e.foot_skate, skate_in);
        let mut bones: Vec<(usize, f64)> = bone_sums.iter().map(|s| s / frames.max(1) as f64).enumerate().collect();
        bones.sort_by(|a, b| b.1.total_cmp(&a.1));
        let worst: Vec<String> = bones
            .iter()
            .take(3)
            .map(|&(b, cm)| format!("{} {cm:.2}", canonical::NAMES[metrics::BONES.start + b]))
            .collect();
        println!(
            "  bone lengths    {:.2} cm off; worst the bones that end at {} (--json: `bone_length_error_cm` by joint)",
            e.bone_length,
            worst.join(", ")
        );
        println!("  by joint        worst {} (--json lists every joint)", worst_joints(&by_joint, 3));
        println!(
            "  fixed offsets   {:.2} cm a joint on average, the same in every frame; without them the error is {:.2} cm",
            by_joint.mean_offset(),
            by_joint.mean_less_offset()
        );
        let (r, ri) = (clean.ratio / frames.max(1) as f64, clean.ratio_input / frames.max(1) as f64);
        println!("  skating ratio   {r:.3} (input {ri:.3}; Guided Motion Diffusion's measure on the toes)");
        if let Some(rows) = json["files"].as_array()
            && rows.len() > 1
        {
            let worst = worst_clips(rows, 3);
            println!("  worst clips     {worst} (--json lists every clip under \"files\")");
        }
        for group in json["groups"].as_array().into_iter().flatten() {
            let name = group["name"].as_str().map_or_else(|| "the rest".to_string(), |text| format!("group {text:?}"));
            let v = |key: &str| group[key].as_f64().map_or_else(|| "–".to_string(), |v| format!("{v:.2}"));
            let gain = group["denoising_gain"].as_f64().map_or_else(String::new, |g| format!(", {g:.2}× denoising"));
            println!(
                "  {name:<15} {} clips, {} frames: {} cm root-local, {} cm world, {} cm bones{gain}",
                group["clips"],
                group["frames"],
                v("mpjpe_cm"),
                v("mpjpe_world_cm"),
                v("bone_length_error_cm")
            );
        }
        if corruption.is_some() {
            let (c, _) = corrupted.mean();
            let (p, _) = projected.mean();
            println!(
                "  corrupted       {:.2} cm; projected back {:.2} cm ({:.1}× better)",
                c.mpjpe,
                p.mpjpe,
                c.mpjpe / p.mpjpe.max(1e-9)
            );
            if args.masks > 1 {
                let over = &json["denoising_over_masks"];
                let g = |key: &str| over[key].as_f64().unwrap_or(f64::NAN);
                println!(
                    "  {:<16}{:.3}–{:.3}× better, {:.3}× on average (--seed {} to {})",
                    format!("over {} masks", args.masks),
                    g("gain_min"),
                    g("gain_max"),
                    g("gain_mean"),
                    args.using.seed,
                    args.using.seed.wrapping_add(args.masks - 1)
                );
            }
            println!(
                "  {:<12} {:>10} {:>10} {:>12} {:>10} {:>10}",
                "", "local cm", "world cm", "skate cm/f", "bones cm", "joint cm"
            );
            for name in METHODS {
                let row = &json["methods"][name];
                if row.is_null() {
                    continue;
                }
                let v = |key: &str| row[key].as_f64().map_or("".into(), |v| format!("{v:.3}"));
                println!(
                    "  {name:<12} {:>10} {:>10} {:>12} {:>10} {:>10}",
                    v("mpjpe_cm"),
                    v("mpjpe_world_cm"),
                    v("foot_skate_cm_per_frame"),
                    v("bone_length_error_cm"),
                    v("joint_error_cm")
                );
            }
        }
    }
    Ok(())
}
