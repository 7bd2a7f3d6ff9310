//! `train`: learn a motion manifold (`cae`), the trajectory network that drives it (`regressor`)
//! and the foot-contact network (`footstepper`). With no arguments it trains the 2016 autoencoder
//! on the embedded synthetic locomotion set for a short run and writes `cae.safetensors` with its
//! loss curve.

#[path = "progress.rs"]
mod progress;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use manifold_core::{Gpu, Seed};
use manifold_model::autoencoder::{self, Arch, AutoencoderConfig};
use manifold_model::trainer::{self, EpochLog, TrainOptions, Trainer};
use manifold_model::{Autoencoder, Checkpoint, Footstepper, Network, Regressor};
use manifold_motion::dataset::{self, Dataset, PrepareOptions};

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

fn train(job: Job, args: &Args) -> anyhow::Result<()> {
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

/// Where a run's network comes from.
enum Begin {
    /// A fresh network from the seed.
    Fresh,
    /// The run this checkpoint (read from the path) stopped, continued (--resume).
    Resume(Checkpoint, PathBuf),
    /// A new run from the network this checkpoint holds (--fine-tune).
    FineTune(Checkpoint, PathBuf),
}

impl Begin {
    /// The checkpoint a resumed or fine-tuned run starts from, and its path.
    fn checkpoint(&self) -> Option<(&Checkpoint, &PathBuf)> {
        match self {
            Begin::Fresh => None,
            Begin::Resume(c, p) | Begin::FineTune(c, p) => Some((c, p)),
        }
    }
}

/// The rate a fine-tune with a fresh Adam starts at unless given, as a share of the checkpoint's
/// last. A fresh Adam's first steps move every weight by about the rate whatever its gradient,
/// where by the end of a run most steps are well under it (on the short run of `tests/trainer.rs`,
/// a fresh Adam moves 80 % of the weights it moves by 0.75–1× the rate, the run's own moments
/// 9.3 %). From the reference manifold's 1e-4 on cmu-daz's clips (`docs/transfer.md`, "The
/// fine-tune's rate"), 3e-5 left the held-out clips closer than 1e-4 at epochs 10 and 30, held
/// out by performer at two seeds and by take, and forgot less of the studio; 1e-5 forgot less
/// still but was behind 1e-4 on the take hold-out at epoch 10, and 3e-4 made the other performers
/// worse than the start. A kept Adam goes on at the checkpoint's rate, as its moments did.
const FINE_TUNE_RATE_SHARE: f32 = 0.3;

/// `share` of `rate`, each taken as the shortest decimal that reads back as it: 0.3 of 1e-4 is
/// 3e-5, where the product of the two f32s is 3.0000001e-5.
fn decimal_share(rate: f32, share: f32) -> f32 {
    let decimal = |x: f32| x.to_string().parse::<f64>().unwrap_or(f64::from(x));
    (decimal(rate) * decimal(share)) as f32
}

/// How many times the checkpoint's last validation loss the new data's may be before a kept Adam
/// is warned against: no warning on more of the checkpoint's corpus in another body, 3.4–4.3 from
/// the reference manifold on cmu-daz's clips, where a kept Adam made the first epochs worse than
/// the start.
const KEPT_ADAM_LOSS_RATIO: f64 = 2.0;

/// Warns where `--keep-adam` fine-tunes on data the network fits much worse than its own run's:
/// the kept second moments were averaged over that run's smaller gradients, so a step can be
/// several times the rate (`docs/transfer.md`, "Fine-tuning on your own captures").
fn warn_if_far<N: Network>(
    gpu: &Gpu,
    trainer: &Trainer<N>,
    checkpoint: &Checkpoint,
    path: &Path,
) -> anyhow::Result<()> {
    let Some(last) = EpochLog::history(checkpoint, path)?.last().map(|log| log.validation_loss) else { return Ok(()) };
    if trainer.validation_windows() == 0 || !last.is_finite() || last <= 0.0 {
        return Ok(());
    }
    let now = trainer.validation_loss(gpu)?;
    if now > KEPT_ADAM_LOSS_RATIO * last {
        eprintln!(
            "warning: --keep-adam: the network's validation loss on this data is {:.1}× its own run's last ({now:.5} \
             against {last:.5}), so its kept Adam moments were averaged over smaller gradients than these, and a \
             step can be several times the rate; on another lab's captures that made the first epochs worse than \
             the start. Leave --keep-adam out for a fresh Adam",
            now / last
        );
    }
    Ok(())
}

/// Trains a network of kind `N`: a fresh one from `fresh`, or the run in `--resume` continued
/// (an autoencoder's must be of the architecture `asked`, when that is given); then the loop, its checkpoints,
/// log and loss curve.
fn run<N: Network>(
    gpu: &Gpu,
    data: &Dataset,
    job: Job,
    args: &Args,
    asked: Option<Arch>,
    fresh: impl FnOnce(&Gpu, Seed) -> Result<N, manifold_model::Error>,
) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(|| format!("{}.safetensors", job.name()).into());
    let best_path = beside(&out, ".best.safetensors");
    // The run this one continues (--resume) or starts from (--fine-tune).
    let begin = match (&args.resume, &args.fine_tune) {
        (Some(path), _) => Begin::Resume(Checkpoint::read(path)?, path.clone()),
        (None, Some(path)) => Begin::FineTune(Checkpoint::read(path)?, path.clone()),
        (None, None) => Begin::Fresh,
    };
    if let Some((checkpoint, path)) = begin.checkpoint() {
        if matches!(begin, Begin::Resume(..)) && !trainer::trained_on(checkpoint, data) {
            bail!(
                "{}: this checkpoint was trained on another dataset (its normalisation differs); to train it \
                 further on this one, use --fine-tune {} in place of --resume",
                path.display(),
                path.display()
            );
        }
        if let Some(asked) = asked.filter(|a| a.name() != checkpoint.arch) {
            bail!("{}: a `{}` checkpoint does not resume a {}", path.display(), checkpoint.arch, asked.name());
        }
    }
    // The checkpoint's rate a fine-tune's default was a share of, for the banner.
    let mut shared_rate = None;
    let mut trainer = match &begin {
        Begin::Resume(checkpoint, path) => Trainer::<N>::resume(gpu, data, checkpoint, path, args.epochs)
            .with_context(|| format!("--resume: {} does not resume `train {}`", path.display(), job.name()))?,
        Begin::FineTune(checkpoint, path) => {
            // A model that records no run (an imported one) has no rate to go on at.
            let recorded = match checkpoint.meta.contains_key("lr") {
                true => TrainOptions::recorded(checkpoint, path, args.epochs)
                    .with_context(|| format!("--fine-tune {}", path.display()))?,
                false if args.lr.is_some() => TrainOptions { epochs: args.epochs, ..TrainOptions::default() },
                false => bail!(
                    "--fine-tune {}: the model records no training run to take a rate from (an imported model?); give --lr",
                    path.display()
                ),
            };
            let lr = match (args.lr, args.keep_adam) {
                (Some(lr), _) => lr,
                (None, true) => recorded.lr,
                (None, false) => {
                    shared_rate = Some(recorded.lr);
                    decimal_share(recorded.lr, FINE_TUNE_RATE_SHARE)
                }
            };
            let options = TrainOptions {
                batch: args.batch,
                lr,
                lr_decay: args.lr_decay.unwrap_or(recorded.lr_decay),
                seed: args.seed,
                bone_weight: args.bone_weight.unwrap_or(recorded.bone_weight),
                ..recorded
            };
            Trainer::<N>::fine_tune(gpu, data, checkpoint, path, options, args.keep_adam)
                .with_context(|| format!("--fine-tune: {} does not start `train {}`", path.display(), job.name()))?
        }
        Begin::Fresh => {
            let model = fresh(gpu, Seed(args.seed))?;
            let lr = args.lr.unwrap_or(model.default_lr());
            let lr_decay = args.lr_decay.unwrap_or(1.0);
            let bone_weight = args.bone_weight.unwrap_or(0.0);
            let options =
                TrainOptions { epochs: args.epochs, batch: args.batch, lr, lr_decay, seed: args.seed, bone_weight };
            Trainer::new(gpu, data, model, options).with_context(|| match &args.data {
                Some(path) => format!("--data {}", path.display()),
                None => "the synthetic data".into(),
            })?
        }
    };
    // The model says what its input dropout spares: a fresh one as asked, a resumed one as its
    // checkpoint recorded.
    let spared = (autoencoder::SPARED_KEY.to_string(), autoencoder::SPARED_ROOT_MOTION.to_string());
    let spared = trainer.model.metadata().contains(&spared);
    if let Some((_, path)) = begin.checkpoint().filter(|_| args.spare_root_motion && !spared) {
        bail!(
            "{}: this run's input dropout drops every channel, so --spare-root-motion cannot join it; leave the flag out to go on from it",
            path.display()
        );
    }
    // The input dropout's rate as the checkpoint records it, where it is not every layer's 0.25.
    let rate = |meta: Vec<(String, String)>| meta.into_iter().find(|(k, _)| k == autoencoder::INPUT_RATE_KEY);
    let hidden_rate = AutoencoderConfig::default().dropout;
    let resumed_rate = rate(trainer.model.metadata()).map_or(hidden_rate.to_string(), |(_, v)| v);
    if let (Some((_, path)), Some(asked)) = (begin.checkpoint(), args.input_dropout)
        && resumed_rate != asked.to_string()
    {
        bail!(
            "{}: this run was trained with another input dropout, so --input-dropout {asked} cannot join it; leave the flag out to go on from it",
            path.display()
        );
    }
    let mut changed = String::new();
    if let Begin::Resume(..) = begin {
        if let Some(lr) = args.lr
            && lr != trainer.options.lr
        {
            changed = format!(", lr {:e} → {lr:e} from here on", trainer.options.lr);
            trainer.set_lr(lr);
        }
        if let Some(decay) = args.lr_decay
            && decay != trainer.options.lr_decay
        {
            changed += &format!(", decay {} → {decay} an epoch from here on", trainer.options.lr_decay);
            trainer.set_lr_decay(decay);
        }
        if let Some(weight) = args.bone_weight
            && weight != trainer.options.bone_weight
        {
            changed += &format!(", bone weight {} → {weight} from here on", trainer.options.bone_weight);
            trainer.set_bone_weight(gpu, weight)?;
        }
    }
    if let Begin::FineTune(checkpoint, path) = &begin
        && args.keep_adam
    {
        warn_if_far(gpu, &trainer, checkpoint, path)?;
    }
    let title = trainer.model.title();
    let mut log: Vec<EpochLog> = match &begin {
        Begin::Resume(c, path) => EpochLog::history(c, path)?,
        _ => Vec::new(),
    };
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
        match &begin {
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
        println!(
            "each output bone is held to the training window's own length at weight {}",
            trainer.options.bone_weight
        );
    }
    if let Some((_, rate)) = rate(trainer.model.metadata()) {
        println!("the input dropout drops {rate} of the input values (every other dropout layer {hidden_rate})");
    }

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)).context("installing the Ctrl-C handler")?;
    }
    let total = (args.epochs.saturating_sub(start.epoch) as usize * per_epoch).saturating_sub(start.batch) as u64;
    let bar = progress::bar(total, "steps");
    let mut epoch_start = Instant::now();
    let mut last_val = f64::NAN;
    while trainer.position.epoch < args.epochs {
        match trainer.next_batch(gpu)? {
            Some(loss) => {
                bar.inc(1);
                let rate = (trainer.position.batch * trainer.options.batch) as f64
                    / epoch_start.elapsed().as_secs_f64().max(1e-9);
                bar.set_message(format!(
                    "epoch {} · loss {loss:.4} · val {last_val:.4} · {rate:.1} windows/s",
                    trainer.position.epoch + 1
                ));
                if stop.load(Ordering::SeqCst) {
                    save(&trainer, gpu, &log, &out)?;
                    bar.finish_and_clear();
                    println!(
                        "interrupted: wrote {} at epoch {} batch {}; continue with --resume {}",
                        out.display(),
                        trainer.position.epoch + 1,
                        trainer.position.batch,
                        out.display()
                    );
                    return Ok(());
                }
            }
            None => {
                let entry = trainer.finish_epoch(gpu, epoch_start.elapsed().as_secs_f64())?;
                last_val = entry.validation_loss;
                let best = is_best(&log, &entry);
                log.push(entry);
                save(&trainer, gpu, &log, &out)?;
                if best {
                    save(&trainer, gpu, &log, &best_path)?;
                }
                write_log(&out, &log, &title)?;
                let lr = entry.lr.map_or(String::new(), |lr| format!("  lr {lr:.2e}"));
                let line = format!(
                    "epoch {:>3}  loss {:.5}  validation {:.5}{lr}  {:.1} s{}",
                    entry.epoch,
                    entry.train_loss,
                    entry.validation_loss,
                    entry.seconds,
                    if best { "  (best so far)" } else { "" }
                );
                // A hidden bar (output not a terminal) drops its println.
                if bar.is_hidden() {
                    println!("{line}")
                } else {
                    bar.println(line)
                }
                epoch_start = Instant::now();
            }
        }
    }
    bar.finish_and_clear();
    println!(
        "wrote {}, {} and {}",
        out.display(),
        beside(&out, ".loss.png").display(),
        beside(&out, ".log.csv").display()
    );
    let best = log
        .iter()
        .filter(|l| l.validation_loss.is_finite())
        .min_by(|a, b| a.validation_loss.total_cmp(&b.validation_loss));
    match best {
        Some(b) if best_path.is_file() => {
            println!("best validation {:.5} at epoch {}: {}", b.validation_loss, b.epoch, best_path.display())
        }
        // A resumed run whose best epoch came before it, under another name, and was not beaten.
        Some(b) => println!(
            "best validation {:.5} at epoch {}, before this run resumed; no epoch since beat it, so {} was not written",
            b.validation_loss,
            b.epoch,
            best_path.display()
        ),
        None => println!("no validation windows, so no best checkpoint beside the last"),
    }
    Ok(())
}

/// Whether `entry` is the lowest finite validation loss of the run so far (ties go to the earlier
/// epoch), so that `NAME.best.safetensors` is the checkpoint to use when validation swings.
fn is_best(log: &[EpochLog], entry: &EpochLog) -> bool {
    entry.validation_loss.is_finite()
        && log.iter().all(|l| !l.validation_loss.is_finite() || entry.validation_loss < l.validation_loss)
}

/// Writes the checkpoint atomically; when that fails (a full disk, a file-size limit), the error
/// says that the previous checkpoint is still there and how to go on from it.
fn save<N: Network>(trainer: &Trainer<N>, gpu: &Gpu, log: &[EpochLog], out: &Path) -> anyhow::Result<()> {
    trainer.checkpoint(gpu, log)?.write(out).with_context(|| {
        let path = out.display();
        if out.exists() {
            format!("could not write the checkpoint {path}; the previous one there is intact: make room and continue with --resume {path}")
        } else {
            format!("could not write the checkpoint {path}, and nothing was written there: make room and run again")
        }
    })
}

/// The per-epoch CSV log and the loss-curve PNG beside the checkpoint.
fn write_log(out: &Path, log: &[EpochLog], title: &str) -> anyhow::Result<()> {
    let mut csv = format!("{}\n", EpochLog::CSV_HEADER);
    for entry in log {
        csv.push_str(&entry.csv());
        csv.push('\n');
    }
    let path = beside(out, ".log.csv");
    manifold_motion::fsutil::write_atomic(&path, csv.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    let train: Vec<f64> = log.iter().map(|l| l.train_loss).collect();
    let validation: Vec<f64> = log.iter().map(|l| l.validation_loss).collect();
    let series = [
        manifold_view::plot::Series { name: "training (with dropout)", values: &train },
        manifold_view::plot::Series { name: "validation", values: &validation },
    ];
    let png = beside(out, ".loss.png");
    if log.iter().any(|l| l.train_loss > 0.0)
        && manifold_view::plot::loss_curve(&png, title, &series)? == manifold_view::plot::Labels::Missing
    {
        static TOLD: std::sync::Once = std::sync::Once::new();
        TOLD.call_once(|| {
            eprintln!(
                "note: {} is drawn without its title, axis labels and legend: no TrueType font was found; set \
                 MANIFOLD_FONT to a .ttf file (e.g. DejaVuSans.ttf from fonts-dejavu-core) to have them",
                png.display()
            )
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(epoch: u64, validation_loss: f64) -> EpochLog {
        EpochLog { epoch, step: epoch * 10, train_loss: 0.1, validation_loss, seconds: 1.0, lr: Some(1e-3) }
    }

    /// The swinging run of the README (validation 0.0120, 0.0066, 0.0076, 0.0051, 0.0065, 0.0121):
    /// the best checkpoint is written at epochs 1, 2 and 4 only; no validation is never best.
    #[test]
    fn the_best_epoch_is_the_lowest_finite_validation_so_far() {
        let losses = [0.0120, 0.0066, 0.0076, 0.0051, 0.0065, 0.0121, 0.0051];
        let mut log = Vec::new();
        let mut written = Vec::new();
        for (k, v) in losses.into_iter().enumerate() {
            let e = entry(k as u64 + 1, v);
            if is_best(&log, &e) {
                written.push(e.epoch);
            }
            log.push(e);
        }
        assert_eq!(written, [1, 2, 4]);
        assert!(!is_best(&[], &entry(1, f64::NAN)));
        assert!(is_best(&[entry(1, f64::NAN)], &entry(2, 0.5)));
    }

    /// A fine-tune's default rate prints as the decimals it comes from, which the f32 product
    /// does not: 0.3 × 1e-4 is 3.0000001e-5 in f32.
    #[test]
    fn a_share_of_a_rate_is_the_share_of_its_decimal() {
        assert_ne!(format!("{:e}", 1e-4f32 * 0.3), "3e-5", "the f32 product no longer needs the decimal");
        for (rate, share, expected) in
            [(1e-4, 0.3, "3e-5"), (2.5e-4, 0.3, "7.5e-5"), (1e-3, 0.3, "3e-4"), (3e-4, 0.1, "3e-5")]
        {
            assert_eq!(format!("{:e}", decimal_share(rate, share)), expected, "{share} × {rate:e}");
        }
    }
}
