//! `manifold`: Manifold's tool for everything but training.

mod bench;
mod blend;
mod edit;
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
    Eval(use_model::EvalArgs),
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
    StyleEval(style::EvalArgs),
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
        Command::Eval(args) => use_model::eval(&args),
        Command::Synth(args) => synth::run(&args),
        Command::Edit(args) => edit::run(&args),
        Command::Fix(args) => edit::fix(&args),
        Command::Style(args) => style::run(&args),
        Command::StyleEval(args) => style::eval(&args),
        Command::Blend(args) => blend::run(&args),
        Command::Index(args) => search::index(&args),
        Command::Search(args) => search::run(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // The message and its causes, without a backtrace: these are a user's errors, not crashes.
        Err(error) => {
            eprintln!("error: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
