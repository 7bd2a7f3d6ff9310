//! `eval`: a model's reconstruction measured on BVH clips, and with `--corrupt` its denoising,
//! clip by clip, in total, by joint and bone, and by groups of clips.

mod report;
mod sums;

use std::path::{Path, PathBuf};

use anyhow::bail;
use glam::Vec3;
use manifold_core::Gpu;
use manifold_editor::decoder::Folded;
use manifold_model::manifold::{Corruption, Manifold};
use manifold_motion::clip::{Clip, MODEL_FPS};
use manifold_motion::dataset;
use manifold_motion::features::{self, Placement};
use manifold_motion::layout::CHANNELS;
use manifold_motion::metrics;
use manifold_motion::retarget::SkeletonChoice;

use crate::edit::Lost;
use crate::use_model::Using;
use sums::{Draws, Sum, reported, spread};

#[derive(clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub(crate) using: Using,
    /// BVH files or folders.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// With --corrupt: also fix each corrupted clip as `manifold fix` does, told which values the
    /// corruption lost (interpolation over them, the projection, then the constraint pass with the
    /// kept values), and measure it beside the projection alone and a plain baseline: linear
    /// interpolation over the lost values.
    #[arg(long, requires = "corrupt")]
    pub(super) fix: bool,
    /// The constraint pass's iterations for --fix.
    #[arg(long, default_value_t = 50)]
    pub(super) iterations: usize,
    /// With --corrupt: draw the corruption N times, the k-th from --seed + k (as a run with that
    /// seed draws it), and report the projection's gain over each draw, their range and their mean,
    /// over every clip and (--json, under each file) for each clip.
    /// At 50 % dropout the gain moves from one draw to the next by a few hundredths over the 40
    /// cmu-daz clips, and by tenths over two clips. Only dropout is drawn: a missing joint or a
    /// stepped clip loses the same values from every seed, and is refused with N > 1.
    #[arg(long, default_value_t = 1, requires = "corrupt", value_parser = clap::value_parser!(u64).range(1..=100))]
    pub(super) masks: u64,
    /// Also report the clips whose file name contains TEXT (repeatable) as a group of their own,
    /// and the clips in no group as one more: the performers `prepare --hold-out` kept out of a
    /// fine-tune beside the clips it trained on, say, or one subject's takes beside the rest. A
    /// clip may be in several groups. Each group's figures are weighted by frames, as the totals
    /// are (--json: under "groups", the rest with a null name); a TEXT no input's name contains is
    /// refused.
    #[arg(long, value_name = "TEXT")]
    pub(super) group: Vec<String>,
    /// One JSON object instead of text.
    #[arg(long)]
    pub(super) json: bool,
}

/// The ways a corrupted clip is measured, in the order `eval` reports them.
const METHODS: [&str; 4] = ["corrupted", "baseline", "projected", "fixed"];

pub fn eval(args: &EvalArgs) -> anyhow::Result<()> {
    refuse_draws_that_repeat(args)?;
    let files = dataset::collect_inputs(&args.inputs)?;
    refuse_empty_groups(&args.group, &files)?;
    let (gpu, model, corruption, choice) = args.using.open()?;
    let fixing = if args.fix {
        let decoder = manifold_editor::Decoder::of(&gpu, &model.model)?.fold();
        Some((decoder, manifold_editor::EditGraph::max_frames(&gpu, model.model.config.hidden)))
    } else {
        None
    };
    let judge = Judge { args, gpu, model, corruption, fixing };
    let mut tally = Tally::new(args);
    for (i, path) in files.iter().enumerate() {
        if let Some(clip) = load(path, &choice) {
            judge.clip(&mut tally, path, &clip, i)?;
        }
    }
    if tally.clips == 0 {
        bail!("none of the {} files could be evaluated", files.len());
    }
    let by_joint = metrics::joint_errors(&tally.displacements);
    let json = report::json(&tally, &by_joint, args, corruption);
    if args.json {
        println!("{json}");
    } else {
        report::print(&json, &by_joint, args);
    }
    Ok(())
}

/// `--masks N` with a corruption every seed draws alike would report one draw N times.
fn refuse_draws_that_repeat(args: &EvalArgs) -> anyhow::Result<()> {
    if args.using.corruption()?.is_some_and(|c| args.masks > 1 && !c.is_random()) {
        bail!(
            "--masks {} draws the corruption from {} seeds, but `{}` loses the same values from every seed, \
             so each draw would be the first; use --masks with dropout:RATE, or leave it out",
            args.masks,
            args.masks,
            args.using.corrupt.as_deref().unwrap_or_default()
        );
    }
    Ok(())
}

/// A group no input is in is a mistyped name, found before the model is read.
fn refuse_empty_groups(groups: &[String], files: &[PathBuf]) -> anyhow::Result<()> {
    for text in groups {
        let group = std::slice::from_ref(text);
        if text.is_empty() || !files.iter().any(|f| dataset::held_out_by_name(f, group)) {
            bail!(
                "--group {text:?}: no input's file name contains it ({} files given); give part of a file name, as \
                 `--group 08_` takes 08_01.bvh, 08_02.bvh, …",
                files.len()
            );
        }
    }
    Ok(())
}

/// The clip at `path`, or none (said on stderr) where it cannot be read: one bad file among many
/// does not stop the measurement.
fn load(path: &Path, choice: &SkeletonChoice) -> Option<Clip> {
    match Clip::load(path, choice, MODEL_FPS) {
        Ok(clip) => {
            crate::warn(&clip.warnings);
            Some(clip)
        }
        Err(e) => {
            eprintln!("skipped {}: {e}", path.display());
            None
        }
    }
}

/// Everything `eval` gathers clip by clip.
struct Tally {
    clean: Sum,
    corrupted: Sum,
    projected: Sum,
    /// One for each of [`METHODS`].
    methods: Vec<Sum>,
    draws: Draws,
    frames: usize,
    clips: usize,
    /// Every joint's displacement in every frame, in cm, to split the error by joint.
    displacements: Vec<Vec3>,
    /// Each bone's length error in cm, times the frames it was measured on.
    bone_sums: Vec<f64>,
    /// Each clip's own figures, for finding the clips a model fails on.
    rows: Vec<serde_json::Value>,
}

impl Tally {
    fn new(args: &EvalArgs) -> Tally {
        Tally {
            clean: Sum::default(),
            corrupted: Sum::default(),
            projected: Sum::default(),
            methods: vec![Sum::default(); METHODS.len()],
            draws: Draws::new(args.using.seed, args.masks),
            frames: 0,
            clips: 0,
            displacements: Vec::new(),
            bone_sums: vec![0.0; metrics::BONES.len()],
            rows: Vec::new(),
        }
    }
}

/// What measures each clip: the model on its GPU, the corruption, and `--fix`'s decoder with the
/// most frames the editor takes at once.
struct Judge<'a> {
    args: &'a EvalArgs,
    gpu: Gpu,
    model: Manifold,
    corruption: Option<Corruption>,
    fixing: Option<(Folded, usize)>,
}

impl Judge<'_> {
    /// Measures clip `i` of the run, read from `path`, into `tally`.
    fn clip(&self, tally: &mut Tally, path: &Path, clip: &Clip, i: usize) -> anyhow::Result<()> {
        let f = self.model.features(clip);
        let cm = clip.binding.cm_per_unit();
        let n = f.frames();
        let input_skate = metrics::foot_skate(&f.data, &f.data);
        let output = self.model.reconstruct(&self.gpu, &f.data)?;
        let (own, bones) = metrics::errors_by_bone(&f.data, &output);
        tally.displacements.extend(metrics::joint_displacements(&f.data, &output).into_iter().map(|d| d * cm as f32));
        for (sum, e) in tally.bone_sums.iter_mut().zip(bones) {
            *sum += e * cm * n as f64;
        }
        tally.clean.add(own, input_skate, n, cm);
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
        tally.clean.ratio_input += ratio(&f.data) * n as f64;
        tally.clean.ratio += ratio(&output) * n as f64;
        if let Some(c) = self.corruption {
            self.corrupted(tally, &mut row, &f.data, c, i, (input_skate, cm))?;
        }
        tally.rows.push(row);
        tally.frames += n;
        tally.clips += 1;
        Ok(())
    }

    /// Measures clip `i`'s features `data` corrupted by `c`: the corrupted input, the plain
    /// baseline, the projection and (`--fix`) the fix, and the projection over `--masks` draws.
    /// `units` are the clip's input skating and its cm per unit.
    fn corrupted(
        &self,
        tally: &mut Tally,
        row: &mut serde_json::Value,
        data: &[f32],
        c: Corruption,
        i: usize,
        (input_skate, cm): (f64, f64),
    ) -> anyhow::Result<()> {
        let n = data.len() / CHANNELS;
        let (bad, mask) = self.model.corrupt_with_mask(data, c, self.args.using.seed.wrapping_add(i as u64));
        let back = self.model.reconstruct(&self.gpu, &bad)?;
        let (noisy, denoised) = (metrics::errors(data, &bad), metrics::errors(data, &back));
        tally.corrupted.add(noisy, input_skate, n, cm);
        tally.projected.add(denoised, input_skate, n, cm);
        let first = tally.draws.add(0, noisy, denoised, n, cm);
        let more = tally.draws.add_more(&self.gpu, &self.model, data, c, i, cm)?;
        if self.args.masks > 1 {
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
            Corruption::Dropout(_) => (manifold_editor::fill::smooth(&bad, 3), Lost::Noise),
            _ => (manifold_editor::fill::interpolate(&bad, &mask), Lost::Values(&mask)),
        };
        let mut outputs = vec![Some(bad.clone()), Some(plain), Some(back), None];
        if let Some((decoder, max)) = &self.fixing {
            let iterations = self.args.iterations;
            let fixed = crate::edit::fix_features(&self.gpu, &self.model, decoder, &bad, lost, iterations, *max)?;
            outputs[3] = Some(fixed.edited);
        }
        for (sum, out) in tally.methods.iter_mut().zip(&outputs) {
            if let Some(out) = out {
                sum.add(metrics::errors(data, out), input_skate, n, cm);
                if let Corruption::MissingJoint(j) = c {
                    sum.joint += sums::joint_error(data, out, j) * cm * n as f64;
                }
            }
        }
        Ok(())
    }
}
