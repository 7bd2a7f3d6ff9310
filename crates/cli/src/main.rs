//! `manifold`: Manifold's tool for everything but training.

mod bench;
mod blend;
mod edit;
mod eval;
mod joint_map;
mod prepare;
mod progress;
mod retarget;
mod search;
mod style;
mod synth;
mod use_model;
mod view;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "manifold", version, about = "Learn and use motion manifolds on any Vulkan, Metal or DX12 GPU")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Time the kernels and the autoencoder's training step on this machine's GPU.
    Bench(bench::Args),
    /// Turn BVH files or folders into a training dataset: windows of the 73-channel features, their
    /// normalisation and per-file metadata, in one safetensors file.
    Prepare(prepare::Args),
    /// Move a clip onto another skeleton through the features and back (IK), writing BVH.
    Retarget(retarget::Args),
    /// Print a BVH file's joint map as TOML: the built-in one it matches, or a template to fill in.
    JointMap(joint_map::Args),
    /// Write clips as one self-contained HTML skeleton viewer, and optionally a PNG filmstrip.
    View(view::Args),
    /// Convert the authors' released CAE weights and normalisation into a checkpoint.
    ImportHolden(use_model::ImportArgs),
    /// Project a clip onto the manifold (optionally corrupted first) and write it as BVH.
    Reconstruct(use_model::ReconstructArgs),
    /// Measure a model's reconstruction (and denoising) errors on BVH files.
    Eval(eval::EvalArgs),
    /// Synthesise full-body motion along a path on the ground (Γ, F(ω, τ), Υ, the decoder, editing).
    Synth(synth::Args),
    /// Edit a clip in the manifold's hidden space: no foot sliding, its bone lengths and trajectory, pinned joints.
    Edit(edit::Args),
    /// Fix a broken capture (noise, a missing joint, held frames): project it onto the manifold, then
    /// keep its contacts, trajectory and bone lengths.
    Fix(edit::FixArgs),
    /// One clip's motion in another clip's style: the Gram of the hidden units, then the constraints.
    Style(style::Args),
    /// The style classifier's accuracy on a dataset's validation captures, and the share of transfers
    /// it assigns to their target style.
    StyleEval(style::eval::EvalArgs),
    /// Mix two clips, or go from one into the other, in hidden space (beside the naive blend).
    Blend(blend::Args),
    /// Describe every window of a dataset in hidden space, for `search`.
    Index(search::IndexArgs),
    /// The windows of an index nearest to query clips in hidden space.
    Search(search::SearchArgs),
}

fn main() -> std::process::ExitCode {
    // SAFETY: first thing in main, before any thread exists.
    unsafe { manifold_core::gpu::quiet_headless_vulkan() };
    let result = match Cli::parse().command {
        Command::Bench(args) => bench::run(&args),
        Command::Prepare(args) => prepare::run(&args),
        Command::Retarget(args) => retarget::run(&args),
        Command::JointMap(args) => joint_map::run(&args),
        Command::View(args) => view::run(&args),
        Command::ImportHolden(args) => use_model::import_holden(&args),
        Command::Reconstruct(args) => use_model::reconstruct(&args),
        Command::Eval(args) => eval::eval(&args),
        Command::Synth(args) => synth::run(&args),
        Command::Edit(args) => edit::run(&args),
        Command::Fix(args) => edit::fix(&args),
        Command::Style(args) => style::run(&args),
        Command::StyleEval(args) => style::eval::run(&args),
        Command::Blend(args) => blend::run(&args),
        Command::Index(args) => search::index(&args),
        Command::Search(args) => search::run(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // The message and its causes, without a backtrace: these are a user's errors, not crashes.
        Err(error) => {
            eprintln!("error: {error:#}");
            if let Some(manifold_motion::Error::Unmapped { path, unmapped, .. }) = error.downcast_ref() {
                write_template(path, unmapped);
            }
            std::process::ExitCode::FAILURE
        }
    }
}

/// A rig `--skeleton auto` could not map leaves a template beside the command, filled in as far as
/// the mapping got: `STEM.joint-map.toml` in the working directory, never over an existing file.
fn write_template(path: &std::path::Path, unmapped: &manifold_motion::automap::Unmapped) {
    let stem = path.file_stem().map_or("skeleton".into(), |s| s.to_string_lossy().into_owned());
    let stem: String = stem.chars().map(|c| if c.is_alphanumeric() || "-_.".contains(c) { c } else { '_' }).collect();
    let out = std::path::PathBuf::from(format!("{stem}.joint-map.toml"));
    let written =
        std::fs::OpenOptions::new().write(true).create_new(true).open(&out).and_then(|mut f| {
            std::io::Write::write_all(&mut f, unmapped.template(&path.display().to_string()).as_bytes())
        });
    match written {
        Ok(()) => eprintln!("wrote {}: finish it and pass it as --skeleton {}", out.display(), out.display()),
        Err(e) => eprintln!("(no template written to {}: {e})", out.display()),
    }
}

/// A clip loaded for a command that works on it alone; when `--skeleton auto` found its map from
/// the rig itself (no built-in map matched), the map and its confidence go to stderr, so that a user
/// sees which joint plays which before trusting the result.
pub fn load_clip(
    path: &std::path::Path,
    skeleton: &manifold_motion::retarget::SkeletonChoice,
    fps: f64,
) -> manifold_motion::Result<manifold_motion::clip::Clip> {
    let clip = manifold_motion::clip::Clip::load(path, skeleton, fps)?;
    warn(&clip.warnings);
    if let Some(found) = &clip.binding.found {
        eprintln!("{}: no built-in joint map fits; mapped from the rig itself:\n{}", path.display(), found.describe());
    }
    Ok(clip)
}

/// A model for a command that gives it clips; where it learnt features of an earlier build than
/// this one computes, what changed goes to stderr, so that a user knows which clips it reads unlike
/// its training windows.
pub fn load_model(
    gpu: &manifold_core::Gpu,
    path: &std::path::Path,
) -> Result<manifold_model::manifold::Manifold, manifold_model::Error> {
    let model = manifold_model::manifold::Manifold::load(gpu, path)?;
    if let Some(note) = model.stale_features() {
        eprintln!("warning: {}: {note}", path.display());
    }
    Ok(model)
}

/// What a file does against the letter of the format that its reading accepted, on stderr.
pub fn warn(warnings: &[manifold_motion::BvhWarning]) {
    for w in warnings {
        eprintln!("warning: {w}");
    }
}
