//! `train`: learn a motion manifold (`cae`), the trajectory network that drives it (`regressor`)
//! and the foot-contact network (`footstepper`). With no arguments it trains the 2016 autoencoder
//! on the embedded synthetic locomotion set for a short run and writes `cae.safetensors` with its
//! loss curve.

#[path = "train/begin.rs"]
mod begin;
#[path = "train/epochs.rs"]
mod epochs;
#[path = "progress.rs"]
mod progress;

use std::path::{Path, PathBuf};

use anyhow::bail;
use clap::{Parser, Subcommand};
use manifold_core::{Gpu, Seed};
use manifold_model::autoencoder::{Arch, AutoencoderConfig};
use manifold_model::trainer::{BonePass, EpochLog, Trainer};
use manifold_model::{Autoencoder, Footstepper, Network, Regressor};
use manifold_motion::dataset::{self, Dataset, PrepareOptions};

use begin::{Begin, FINE_TUNE_RATE_SHARE};

#[derive(Parser)]
#[command(name = "train", version, about = "Train Manifold's networks on a dataset from `manifold prepare`")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// The convolutional autoencoder: the motion manifold itself.
    Cae(Args),
    /// The trajectory network Υ, trained through the frozen decoder of `--cae`.
    Regressor(Args),
    /// The foot-contact network Γ: root motion to a gait, labelled from the data's contacts.
    Footstepper(Args),
}

#[derive(Clone, Copy, PartialEq)]
enum Job {
    Cae,
    Regressor,
    Footstepper,
}

impl Job {
    fn name(self) -> &'static str {
        match self {
            Job::Cae => "cae",
            Job::Regressor => "regressor",
            Job::Footstepper => "footstepper",
        }
    }
}

#[derive(clap::Args, Clone)]
struct Args {
    /// A dataset from `manifold prepare`; without it, the embedded synthetic locomotion set.
    #[arg(long)]
    data: Option<PathBuf>,
    /// The checkpoint to write after every epoch (atomically); the loss curve and log go beside it,
    /// and so does NAME.best.safetensors, the epoch of lowest validation loss so far.
    /// Default: cae.safetensors, regressor.safetensors or footstepper.safetensors.
    #[arg(long)]
    out: Option<PathBuf>,
    /// regressor: the trained autoencoder whose decoder turns Υ's hidden units into motion.
    #[arg(long)]
    cae: Option<PathBuf>,
    #[arg(long, default_value_t = 25)]
    epochs: u64,
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Adam's learning rate; default 1e-3, or 1e-4 for the 2015 CAE. With --resume, the checkpoint's
    /// unless given: a run whose loss spiked continues from its best checkpoint at a lower rate.
    #[arg(long)]
    lr: Option<f32>,
    /// Multiply the learning rate by this at the end of every epoch (e.g. 0.75: 1e-3, 7.5e-4,
    /// 5.6e-4, …); default 1, a constant rate. With --resume, the checkpoint's unless given.
    #[arg(long)]
    lr_decay: Option<f32>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// cae: 2016 (the SIGGRAPH 2016 CAE) or 2015 (three tanh layers with the tied inverse
    /// projection). regressor: must agree with the --cae model's. Not for the footstepper.
    #[arg(long, value_enum)]
    arch: Option<ArchYear>,
    /// cae --arch 2016: tie the decoder to the encoder (W̃ = the encoder's weights flipped in time
    /// and transposed).
    #[arg(long)]
    tied: bool,
    /// cae: the input dropout never drops the root-motion channels (vx, vz, ω), so the root's
    /// motion is always shown rather than guessed from the pose. Recorded in the checkpoint, which
    /// --resume keeps.
    #[arg(long)]
    spare_root_motion: bool,
    /// cae: the input dropout's rate, the denoising corruption, in [0, 1); default 0.25, the rate of
    /// every other dropout layer (as the original). Recorded in the checkpoint, which --resume keeps.
    #[arg(long)]
    input_dropout: Option<f32>,
    /// cae, regressor: also hold each bone of the output to the length of the same bone in the
    /// training window, frame by frame, at this weight (in units of the joints' std; 0, the
    /// original's objective, by default). Recorded in the checkpoint; with --resume, the
    /// checkpoint's unless given.
    #[arg(long)]
    bone_weight: Option<f32>,
    /// cae, regressor, with a bone weight: the output the bone-length term holds. training (the
    /// default): the training pass's, through the dropout masks and the random depool. clean: a
    /// second pass of each batch without them, the reconstruction `eval` measures (a step takes
    /// about twice as long). Recorded in the checkpoint; with --resume or --fine-tune, the
    /// checkpoint's unless given.
    #[arg(long, value_enum)]
    bone_pass: Option<BonePassArg>,
    /// Continue from this checkpoint: the loss sequence is the one an uninterrupted run gives.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Fine-tune: a new run on --data from the network this checkpoint holds (a finished model or
    /// a training checkpoint), with a fresh Adam and epochs counted from 0. --data is normalised as
    /// the checkpoint was, so the network first sees its inputs as it learnt them, and it must be
    /// prepared in the checkpoint's body and quirks, by this build. The rate is 0.3 of the
    /// checkpoint's last unless given (3e-5 after 1e-4; its own with --keep-adam; an imported
    /// model, which records no rate, needs --lr), and the decay and bone weight are the
    /// checkpoint's; its input dropout is kept.
    #[arg(long, conflicts_with = "resume", value_name = "CHECKPOINT")]
    fine_tune: Option<PathBuf>,
    /// With --fine-tune from a training checkpoint: go on with its Adam moments and step count,
    /// at its rate unless --lr is given, instead of a fresh Adam, whose first step moves every
    /// weight by the rate. For more of the checkpoint's own corpus (another body or augmentation);
    /// on other captures, whose gradients are larger than those the moments were averaged over,
    /// its steps are too large, and `train` warns where the network's validation loss on --data is
    /// over twice its own run's last.
    #[arg(long, requires = "fine_tune")]
    keep_adam: bool,
}

fn main() -> std::process::ExitCode {
    // SAFETY: first thing in main, before any thread exists.
    unsafe { manifold_core::gpu::quiet_headless_vulkan() };
    let result = match Cli::parse().command {
        None => {
            let args = Args {
                data: None,
                out: None,
                cae: None,
                epochs: 30,
                batch: 8,
                lr: None,
                lr_decay: None,
                seed: 1,
                arch: None,
                tied: false,
                spare_root_motion: false,
                input_dropout: None,
                bone_weight: None,
                bone_pass: None,
                resume: None,
                fine_tune: None,
                keep_adam: false,
            };
            println!("train: no arguments, so the 2016 CAE on the embedded synthetic walks for {} epochs", args.epochs);
            train(Job::Cae, &args)
        }
        Some(Command::Cae(args)) => train(Job::Cae, &args),
        Some(Command::Regressor(args)) => train(Job::Regressor, &args),
        Some(Command::Footstepper(args)) => train(Job::Footstepper, &args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn beside(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "cae".into());
    out.with_file_name(format!("{stem}{suffix}"))
}

/// `--bone-pass`: the output the bone-length term holds.
#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
enum BonePassArg {
    Training,
    Clean,
}

impl From<BonePassArg> for BonePass {
    fn from(pass: BonePassArg) -> BonePass {
        match pass {
            BonePassArg::Training => BonePass::Training,
            BonePassArg::Clean => BonePass::Clean,
        }
    }
}

/// `--arch`: the paper the autoencoder comes from.
#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum)]
enum ArchYear {
    #[value(name = "2016")]
    Siggraph2016,
    #[value(name = "2015")]
    Motion2015,
}

/// The autoencoder architecture `--arch` (default 2016) and `--tied` ask for.
fn arch(args: &Args) -> anyhow::Result<Arch> {
    match (args.arch.unwrap_or(ArchYear::Siggraph2016), args.tied) {
        (ArchYear::Siggraph2016, false) => Ok(Arch::Cae2016),
        (ArchYear::Siggraph2016, true) => Ok(Arch::Cae2016Tied),
        (ArchYear::Motion2015, false) => Ok(Arch::Cae2015),
        (ArchYear::Motion2015, true) => bail!("--tied: the 2015 model is always tied"),
    }
}

/// Each flag refused where `job` has nothing it sets, or out of its range.
fn check_flags(job: Job, args: &Args) -> anyhow::Result<()> {
    if job != Job::Cae && args.tied {
        bail!("--tied chooses an autoencoder: it is for `train cae`");
    }
    if job == Job::Footstepper && args.arch.is_some() {
        bail!("--arch chooses an autoencoder; the foot-contact network has one architecture");
    }
    if job != Job::Cae && args.spare_root_motion {
        bail!("--spare-root-motion sets the autoencoder's input dropout: it is for `train cae`");
    }
    if let Some(rate) = args.input_dropout {
        if job != Job::Cae {
            bail!("--input-dropout sets the autoencoder's input dropout: it is for `train cae`");
        }
        if !(0.0..1.0).contains(&rate) {
            bail!("--input-dropout {rate}: the share of input values dropped must be in [0, 1), e.g. 0.5");
        }
    }
    if job != Job::Regressor && args.cae.is_some() {
        bail!("--cae is for `train regressor`, which trains through that model's decoder");
    }
    if args.batch == 0 || args.lr.is_some_and(|lr| !(lr > 0.0 && lr.is_finite())) {
        bail!("--batch must be at least 1 and --lr a positive number");
    }
    if let Some(decay) = args.lr_decay
        && !(decay > 0.0 && decay <= 1.0)
    {
        bail!("--lr-decay {decay}: the factor the rate is multiplied by each epoch must be in (0, 1], e.g. 0.75");
    }
    if let Some(weight) = args.bone_weight {
        if job == Job::Footstepper {
            bail!(
                "--bone-weight holds a pose's bones to their lengths; the foot-contact network outputs a gait, not a pose"
            );
        }
        if !(0.0..=1000.0).contains(&weight) {
            bail!("--bone-weight {weight}: the weight of the bone-length term must be in [0, 1000], e.g. 1");
        }
    }
    if job == Job::Footstepper && args.bone_pass.is_some() {
        bail!(
            "--bone-pass places the bone-length term, which the foot-contact network, whose output is a gait, has not"
        );
    }
    Ok(())
}

fn train(job: Job, args: &Args) -> anyhow::Result<()> {
    check_flags(job, args)?;
    let data: Dataset = match &args.data {
        Some(path) => dataset::read(path)?,
        None => dataset::synthetic(&PrepareOptions::default()),
    };
    let gpu = Gpu::new()?;
    let asked = if args.arch.is_some() || args.tied { Some(arch(args)?) } else { None };
    match job {
        Job::Cae => {
            let config = AutoencoderConfig {
                spare_root_motion: args.spare_root_motion,
                input_rate: args.input_dropout,
                ..AutoencoderConfig::of(arch(args)?)
            };
            run::<Autoencoder>(&gpu, &data, job, args, asked, |gpu, seed| Autoencoder::fresh(gpu, config, seed))
        }
        Job::Regressor => run::<Regressor>(&gpu, &data, job, args, None, |gpu, seed| {
            Regressor::fresh(gpu, driven_cae(gpu, &data, args, asked)?, seed)
        }),
        Job::Footstepper => {
            run::<Footstepper>(&gpu, &data, job, args, None, |gpu, seed| Footstepper::fresh(gpu, (), seed))
        }
    }
}

/// The trained CAE of `--cae`, which `train regressor` trains Υ through: trained on this dataset,
/// and of the architecture `--arch`/`--tied` ask for, if they ask.
fn driven_cae(
    gpu: &Gpu,
    data: &Dataset,
    args: &Args,
    asked: Option<Arch>,
) -> Result<Autoencoder, manifold_model::Error> {
    let fail = |problem: String| manifold_model::Error::Train(problem);
    let path = args
        .cae
        .as_ref()
        .ok_or_else(|| fail("train regressor needs --cae CAE.safetensors, the model it drives".into()))?;
    let (cae, checkpoint) = Autoencoder::read(gpu, path)?;
    if checkpoint.mean != data.mean || checkpoint.std != data.std {
        return Err(fail(format!(
            "{}: this CAE was trained with another normalisation than {}; train the regressor on the CAE's own dataset",
            path.display(),
            args.data.as_ref().map_or("the synthetic set".into(), |p| p.display().to_string())
        )));
    }
    if let Some(asked) = asked.filter(|&a| a != cae.config.arch) {
        return Err(fail(format!(
            "--arch/--tied ask for `{}`, but the CAE in {} is `{}`; leave them out to take the CAE's",
            asked.name(),
            path.display(),
            cae.config.arch.name()
        )));
    }
    Ok(cae)
}

/// Trains a network of kind `N`: a fresh one from `fresh`, the run in `--resume` continued, or a
/// new run from `--fine-tune`'s network (an autoencoder's must be of the architecture `asked`,
/// when that is given); then the epochs, with their checkpoints, log and loss curve.
fn run<N: Network>(
    gpu: &Gpu,
    data: &Dataset,
    job: Job,
    args: &Args,
    asked: Option<Arch>,
    fresh: impl FnOnce(&Gpu, Seed) -> Result<N, manifold_model::Error>,
) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(|| format!("{}.safetensors", job.name()).into());
    let begin = Begin::open(args)?;
    begin.check(data, asked)?;
    let (mut trainer, shared_rate) = begin::start(gpu, data, &begin, job, args, fresh)?;
    let spared = begin::input_dropout(&trainer, &begin, args)?;
    let changed = match begin {
        Begin::Resume(..) => begin::apply_changes(gpu, &mut trainer, args)?,
        _ => String::new(),
    };
    if args.bone_pass == Some(BonePassArg::Clean) && trainer.options.bone_weight == 0.0 {
        bail!("--bone-pass clean places the bone-length term, which this run has not: give --bone-weight W too");
    }
    if let Begin::FineTune(checkpoint, path) = &begin
        && args.keep_adam
    {
        begin::warn_if_far(gpu, &trainer, checkpoint, path)?;
    }
    let mut log: Vec<EpochLog> = match &begin {
        Begin::Resume(c, path) => EpochLog::history(c, path)?,
        _ => Vec::new(),
    };
    banner(&trainer, &begin, args, &changed, shared_rate, spared);
    if epochs::train(gpu, &mut trainer, &mut log, &out, args.epochs)? {
        epochs::report(&out, &log);
    }
    Ok(())
}

/// What the run trains, on what, from where, and at what rate.
fn banner<N: Network>(
    trainer: &Trainer<N>,
    begin: &Begin,
    args: &Args,
    changed: &str,
    shared_rate: Option<f32>,
    spared: bool,
) {
    let per_epoch = trainer.batches_per_epoch();
    let start = trainer.position;
    let decay = trainer.options.lr_decay;
    let decay = if decay == 1.0 { String::new() } else { format!(" × {decay} an epoch") };
    println!(
        "{} training and {} validation windows, batch {}, {} steps per epoch, lr {:e}{decay}, seed {}{}",
        trainer.train_windows(),
        trainer.validation_windows(),
        trainer.options.batch,
        per_epoch,
        trainer.options.lr,
        trainer.options.seed,
        match begin {
            Begin::Resume(..) => format!(", resuming at epoch {} batch {}{changed}", start.epoch + 1, start.batch),
            Begin::FineTune(_, path) => format!(
                ", fine-tuning {} in its normalisation{}{}",
                path.display(),
                if args.keep_adam { ", with its Adam" } else { "" },
                shared_rate.map_or_else(String::new, |lr| format!(
                    " (lr {FINE_TUNE_RATE_SHARE} × its last, {lr:e}; --lr sets another)"
                ))
            ),
            Begin::Fresh => String::new(),
        }
    );
    if spared {
        println!("the input dropout spares the root motion (vx, vz, ω): it is always seen");
    }
    if trainer.options.bone_weight > 0.0 {
        let pass = match trainer.options.bone_pass {
            BonePass::Training => "",
            BonePass::Clean => ", on a clean pass of each batch (no dropout, the spread depool: what eval measures)",
        };
        println!(
            "each output bone is held to the training window's own length at weight {}{pass}",
            trainer.options.bone_weight
        );
    }
    if let Some(rate) = begin::input_rate(trainer) {
        println!(
            "the input dropout drops {rate} of the input values (every other dropout layer {})",
            begin::hidden_rate()
        );
    }
}
