//! `manifold prepare`: BVH files and folders to a training dataset.

use std::path::PathBuf;

use anyhow::{Context, bail};
use manifold_motion::dataset::{self, Dataset, PrepareOptions};
use manifold_motion::features::Quirks;
use manifold_motion::retarget::{Proportions, SkeletonChoice};
use manifold_motion::window::Windowing;

#[derive(clap::Args)]
pub struct Args {
    /// BVH files, or folders searched recursively for *.bvh.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The dataset to write (safetensors).
    #[arg(long)]
    out: PathBuf,
    /// Joint map: auto (detect CMU or Bandai-Namco names), cmu, bandai, or a TOML map file.
    #[arg(long, default_value = "auto")]
    skeleton: String,
    /// Model frame rate.
    #[arg(long, default_value_t = 60.0)]
    fps: f64,
    /// Window length in frames.
    #[arg(long, default_value_t = 240)]
    window: usize,
    /// Frames between window starts.
    #[arg(long, default_value_t = 120)]
    step: usize,
    /// Also add every clip mirrored left to right.
    #[arg(long)]
    mirror: bool,
    /// `corrected`, or `original` to reproduce the original export exactly (floor and windowing quirks,
    /// which the released weights were trained on).
    #[arg(long, value_enum, default_value_t = QuirksArg::Corrected)]
    quirks: QuirksArg,
    /// Whose body the features are in: `canonical-pelvis` (every bone at the canonical length along
    /// its own direction, so every clip is one body, and the hips and spine joints placed on the hip
    /// joints as the canonical skeleton places them, whatever the rig's convention), `canonical`
    /// (the lengths alone), `canonical-pelvis-feet` (the pelvis's, and each clip's toes turned
    /// about the ankles so that a flat foot is pitched as the canonical skeleton's),
    /// `canonical-pelvis-feet-shoulders` (those, and the shoulders turned about Neck1 so that hanging
    /// arms hang from where the canonical skeleton's do) or `source` (each performer's own
    /// proportions).
    #[arg(long, value_enum, default_value_t = ProportionsArg::CanonicalPelvis)]
    proportions: ProportionsArg,
    /// Fraction of source files held out for validation.
    #[arg(long, default_value_t = 0.1)]
    validation: f64,
    /// Also hold out every file whose name contains this text (repeatable): e.g. `--hold-out _elderly_`
    /// leaves a style out of training, so that validation measures how the manifold carries to it.
    #[arg(long, value_name = "TEXT")]
    hold_out: Vec<String>,
    /// Per-bone length augmentation: every training clip (and mirror image) in a body of its own,
    /// each bone at the canonical length times a factor in [1 − A, 1 + A] drawn from the file name,
    /// left and right alike. Validation windows stay in the canonical body. 0 is off.
    #[arg(long, value_name = "A", default_value_t = 0.0)]
    bone_jitter: f32,
    /// Shoulder augmentation: every training clip (and mirror image) with each shoulder placed
    /// otherwise on the chest, the bone from the neck to it turned by up to DEG degrees about an
    /// axis drawn from the file name, the arm's pose unchanged: where a rig puts the shoulder
    /// joints is its maker's convention. Validation windows keep theirs. 0 is off.
    #[arg(long, value_name = "DEG", default_value_t = 0.0)]
    shoulder_jitter: f32,
    /// Turning augmentation: every training clip (and mirror image) turned by extra turning that
    /// swings left and right, 2 to 6 s a swing, at up to this many degrees a second (each clip its
    /// own peak, drawn from the file name). A walk comes out curved, standing turns on the spot;
    /// the pose relative to the facing is untouched. Validation windows do not turn. 0 is off.
    #[arg(long, value_name = "DEG_PER_S", default_value_t = 0.0)]
    turning: f32,
    /// Weight of the root motion (velocity and turning) in the training loss, against the
    /// original normalisation: their deviations are divided by √W. 1 keeps spec §1.4.
    #[arg(long, value_name = "W", default_value_t = 1.0)]
    root_weight: f32,
    /// Arm mixing: this fraction of the training clips (and mirror images, each drawn on its own)
    /// take the arms of another training clip, shoulders to finger tips, relative to the torso,
    /// from a point in it drawn from the file name. Arms and legs meet in combinations no capture
    /// holds. Validation windows keep their own arms. 0 is off.
    #[arg(long, value_name = "F", default_value_t = 0.0)]
    arm_mix: f32,
    /// Reversal augmentation: this fraction of the training clips (and mirror images, each drawn on
    /// its own) play backwards, so that forward and backward motion balance: a walk becomes a walk
    /// backwards, a left turn a right one, and planted feet stay planted. Validation windows play
    /// as captured. 0 is off.
    #[arg(long, value_name = "F", default_value_t = 0.0)]
    reverse: f32,
    /// Tempo augmentation: every training clip (and mirror image, each drawn on its own) plays at a
    /// rate in [1/(1 + A), 1 + A], drawn from the file name, evenly in its logarithm: 0.2 plays
    /// each between 0.83 and 1.2 times as fast as captured, so that the manifold sees runs faster
    /// and walks slower than its performers did them. Validation windows play as captured. 0 is off.
    #[arg(long, value_name = "A", default_value_t = 0.0)]
    tempo: f32,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ProportionsArg {
    Canonical,
    Source,
    CanonicalPelvis,
    CanonicalPelvisFeet,
    CanonicalPelvisFeetShoulders,
}

impl From<ProportionsArg> for Proportions {
    fn from(p: ProportionsArg) -> Proportions {
        match p {
            ProportionsArg::Canonical => Proportions::Canonical,
            ProportionsArg::Source => Proportions::Source,
            ProportionsArg::CanonicalPelvis => Proportions::CanonicalPelvis,
            ProportionsArg::CanonicalPelvisFeet => Proportions::CanonicalPelvisFeet,
            ProportionsArg::CanonicalPelvisFeetShoulders => Proportions::CanonicalPelvisFeetShoulders,
        }
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum QuirksArg {
    Corrected,
    Original,
}

impl From<QuirksArg> for Quirks {
    fn from(q: QuirksArg) -> Quirks {
        match q {
            QuirksArg::Corrected => Quirks::Corrected,
            QuirksArg::Original => Quirks::Original,
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let options = options(args)?;
    let files = dataset::collect_inputs(&args.inputs)?;
    if files.is_empty() {
        bail!(
            "no .bvh files found in {}",
            args.inputs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    let started = std::time::Instant::now();
    let bar = crate::progress::bar(files.len() as u64, "files");
    let data = dataset::prepare(&files, &options, |path| {
        bar.set_message(path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
        bar.inc(1);
    });
    bar.finish_and_clear();

    crate::warn(&data.warnings);
    for (path, reason) in &data.skipped {
        eprintln!("skipped {}: {reason}", path.display());
    }
    if data.is_empty() {
        bail!("none of the {} files gave a training window; nothing written", files.len());
    }
    dataset::write(&data, &args.out).with_context(|| format!("writing {}", args.out.display()))?;
    summary(&data, &options, args);
    let seconds = started.elapsed().as_secs_f64();
    match peak_memory_bytes() {
        Some(peak) => println!("  took      {seconds:.1} s, peak memory {:.0} MB", peak as f64 / 1e6),
        None => println!("  took      {seconds:.1} s"),
    }
    Ok(())
}

/// The flags as dataset options, each refused with its range where it is out of it, and the
/// augmentations that need one body refused without it.
fn options(args: &Args) -> anyhow::Result<PrepareOptions> {
    check_sampling(args)?;
    check_augmentations(args)?;
    Ok(PrepareOptions {
        skeleton: SkeletonChoice::parse(&args.skeleton)?,
        fps: args.fps,
        windowing: Windowing { window: args.window, step: args.step },
        quirks: args.quirks.into(),
        proportions: args.proportions.into(),
        mirror: args.mirror,
        validation: args.validation,
        hold_out: args.hold_out.clone(),
        bone_jitter: args.bone_jitter,
        shoulder_jitter: args.shoulder_jitter,
        turning: args.turning,
        root_weight: args.root_weight,
        arm_mix: args.arm_mix,
        reverse: args.reverse,
        tempo: args.tempo,
    })
}

/// The frame rate, windows and validation share in their ranges.
fn check_sampling(args: &Args) -> anyhow::Result<()> {
    if !(args.fps > 0.0 && args.fps <= 1000.0) {
        bail!("--fps {} must be between 0 and 1000", args.fps);
    }
    if args.window < 2 || args.window % 2 != 0 || args.step == 0 {
        bail!("--window {} must be even and at least 2, and --step {} at least 1", args.window, args.step);
    }
    if !(0.0..1.0).contains(&args.validation) {
        bail!("--validation {} must be in [0, 1)", args.validation);
    }
    Ok(())
}

/// Each augmentation in its range, those that need one body with it, and no name holding out every
/// file.
fn check_augmentations(args: &Args) -> anyhow::Result<()> {
    if !(0.0..0.5).contains(&args.bone_jitter) {
        bail!("--bone-jitter {} must be in [0, 0.5): it is a fraction of each bone's length", args.bone_jitter);
    }
    if !(0.0..=45.0).contains(&args.shoulder_jitter) {
        bail!(
            "--shoulder-jitter {} must be in [0, 45]: it is the most a shoulder turns, in degrees",
            args.shoulder_jitter
        );
    }
    if args.bone_jitter > 0.0 && matches!(args.proportions, ProportionsArg::Source) {
        bail!("--bone-jitter varies the canonical body's bone lengths; it needs --proportions canonical");
    }
    if !(0.0..=720.0).contains(&args.turning) {
        bail!("--turning {} must be in [0, 720] degrees a second (a person turns at up to about 360)", args.turning);
    }
    if !(args.root_weight > 0.0 && args.root_weight <= 100.0) {
        bail!("--root-weight {} must be above 0 and at most 100", args.root_weight);
    }
    if !(0.0..=1.0).contains(&args.arm_mix) {
        bail!(
            "--arm-mix {} must be in [0, 1]: it is the fraction of training clips that take another's arms",
            args.arm_mix
        );
    }
    if args.arm_mix > 0.0 && matches!(args.proportions, ProportionsArg::Source) {
        bail!(
            "--arm-mix moves arms between bodies, which keeps bone lengths only in one body: it needs --proportions canonical"
        );
    }
    if !(0.0..=1.0).contains(&args.reverse) {
        bail!("--reverse {} must be in [0, 1]: it is the fraction of training clips played backwards", args.reverse);
    }
    if !(0.0..=1.0).contains(&args.tempo) {
        bail!("--tempo {} must be in [0, 1]: clips play between 1/(1 + A) and 1 + A times as fast", args.tempo);
    }
    if let Some(empty) = args.hold_out.iter().find(|t| t.is_empty()) {
        bail!("--hold-out {empty:?} would match every file; give part of a file name, such as _elderly_");
    }
    Ok(())
}

/// What was written: files, frames, windows, the skeletons' scales, the body and every
/// augmentation in use.
fn summary(data: &Dataset, options: &PrepareOptions, args: &Args) {
    let (frames, minutes) = data.frames_and_minutes();
    let validation = data.window_split.iter().filter(|&&s| s == 1).count();
    let held_out = data.files.iter().filter(|f| f.validation).count();
    let size = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!("wrote {} ({:.1} MB)", args.out.display(), size as f64 / 1e6);
    println!(
        "  files     {} used, {} skipped ({} held out for validation)",
        data.files.len(),
        data.skipped.len(),
        held_out
    );
    println!(
        "  frames    {frames} at {} fps, {minutes:.1} minutes{}",
        args.fps,
        if args.mirror { " (before mirroring)" } else { "" }
    );
    println!(
        "  windows   {} ({} training, {validation} validation) of {} frames, step {}",
        data.len(),
        data.len() - validation,
        args.window,
        args.step
    );
    print_skeletons(data);
    print_body(data, options);
}

/// Each joint map and scale the files were read with, the first five.
fn print_skeletons(data: &Dataset) {
    let mut maps: Vec<(String, f32, f64)> = Vec::new();
    for f in &data.files {
        if !maps.iter().any(|(m, s, _)| *m == f.joint_map && (s - f.scale).abs() < 1e-6) {
            maps.push((f.joint_map.clone(), f.scale, f.unit_cm / f64::from(f.scale)));
        }
    }
    for (map, scale, cm) in maps.iter().take(5) {
        println!("  skeleton  {map}: scaled ×{scale:.5} to the canonical leg length (1 unit = {cm:.3} cm)");
    }
    if maps.len() > 5 {
        println!("  skeleton  … and {} more scale factors", maps.len() - 5);
    }
}

/// The quirks, the body and every augmentation in use.
fn print_body(data: &Dataset, options: &PrepareOptions) {
    println!("  quirks    {}", options.quirks.name());
    if options.bone_jitter > 0.0 {
        println!(
            "  body      {} proportions, training bones jittered ±{:.0} %",
            options.proportions.name(),
            options.bone_jitter * 100.0
        );
    } else {
        println!("  body      {} proportions", options.proportions.name());
    }
    if options.shoulder_jitter > 0.0 {
        println!("  shoulders training clips' shoulders turned by up to {}° on the chest", options.shoulder_jitter);
    }
    if options.turning > 0.0 {
        println!("  turning   training clips turned by up to {} °/s more, left and right by turns", options.turning);
    }
    if options.arm_mix > 0.0 {
        println!(
            "  arms      {:.0} % of the training clips take another training clip's arms",
            options.arm_mix * 100.0
        );
    }
    if options.tempo > 0.0 {
        let (slow, fast) = (1.0 / (1.0 + options.tempo), 1.0 + options.tempo);
        println!("  tempo     the training clips play at {slow:.2}–{fast:.2} times their speed");
    }
    if options.reverse > 0.0 {
        println!("  reversed  {:.0} % of the training clips play backwards", options.reverse * 100.0);
    }
    if options.root_weight != 1.0 {
        println!(
            "  loss      root motion weighted ×{} (its deviations ÷{:.3})",
            options.root_weight,
            options.root_weight.sqrt()
        );
    }
    if !options.hold_out.is_empty() {
        let held =
            data.files.iter().filter(|f| dataset::held_out_by_name(std::path::Path::new(&f.path), &options.hold_out));
        println!("  held out  {} files by name ({})", held.count(), options.hold_out.join(", "));
    }
}

/// The process's peak resident memory (`VmHWM` in /proc/self/status), where the system says it.
fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.trim_start_matches("VmHWM:").trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kb * 1024)
}
