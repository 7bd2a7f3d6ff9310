//! Where a `train` run starts: a fresh network, a checkpoint's run resumed, or a fine-tune from a
//! checkpoint's network, and the rate, flags and warnings that go with each.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use manifold_core::{Gpu, Seed};
use manifold_model::autoencoder::{self, Arch, AutoencoderConfig};
use manifold_model::trainer::{self, BonePass, EpochLog, TrainOptions, Trainer};
use manifold_model::{Checkpoint, Network};
use manifold_motion::dataset::Dataset;

use super::{Args, Job};

/// Where a run's network comes from.
pub(super) enum Begin {
    /// A fresh network from the seed.
    Fresh,
    /// The run this checkpoint (read from the path) stopped, continued (--resume).
    Resume(Checkpoint, PathBuf),
    /// A new run from the network this checkpoint holds (--fine-tune).
    FineTune(Checkpoint, PathBuf),
}

impl Begin {
    /// The run `--resume` or `--fine-tune` names, read, or a fresh one.
    pub(super) fn open(args: &Args) -> anyhow::Result<Begin> {
        Ok(match (&args.resume, &args.fine_tune) {
            (Some(path), _) => Begin::Resume(Checkpoint::read(path)?, path.clone()),
            (None, Some(path)) => Begin::FineTune(Checkpoint::read(path)?, path.clone()),
            (None, None) => Begin::Fresh,
        })
    }

    /// Refuses a resume on another dataset than its own, and a checkpoint of another architecture
    /// than `asked`.
    pub(super) fn check(&self, data: &Dataset, asked: Option<Arch>) -> anyhow::Result<()> {
        let Some((checkpoint, path)) = self.checkpoint() else { return Ok(()) };
        if matches!(self, Begin::Resume(..)) && !trainer::trained_on(checkpoint, data) {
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
        Ok(())
    }

    /// The checkpoint a resumed or fine-tuned run starts from, and its path.
    pub(super) fn checkpoint(&self) -> Option<(&Checkpoint, &PathBuf)> {
        match self {
            Begin::Fresh => None,
            Begin::Resume(c, p) | Begin::FineTune(c, p) => Some((c, p)),
        }
    }
}

/// The trainer of a run of `job`: the checkpoint's run continued, a fine-tune from its network, or
/// a fresh network from `fresh`; and, where a fine-tune's rate is the default share of the
/// checkpoint's, the rate it was a share of (for the banner).
pub(super) fn start<N: Network>(
    gpu: &Gpu,
    data: &Dataset,
    begin: &Begin,
    job: Job,
    args: &Args,
    fresh: impl FnOnce(&Gpu, Seed) -> Result<N, manifold_model::Error>,
) -> anyhow::Result<(Trainer<N>, Option<f32>)> {
    Ok(match begin {
        Begin::Resume(checkpoint, path) => {
            let trainer = Trainer::<N>::resume(gpu, data, checkpoint, path, args.epochs)
                .with_context(|| format!("--resume: {} does not resume `train {}`", path.display(), job.name()))?;
            (trainer, None)
        }
        Begin::FineTune(checkpoint, path) => {
            let (options, shared_rate) = fine_tune_options(checkpoint, path, args)?;
            let trainer = Trainer::<N>::fine_tune(gpu, data, checkpoint, path, options, args.keep_adam)
                .with_context(|| format!("--fine-tune: {} does not start `train {}`", path.display(), job.name()))?;
            (trainer, shared_rate)
        }
        Begin::Fresh => {
            let model = fresh(gpu, Seed(args.seed))?;
            let lr = args.lr.unwrap_or(model.default_lr());
            let lr_decay = args.lr_decay.unwrap_or(1.0);
            let bone_weight = args.bone_weight.unwrap_or(0.0);
            let bone_pass = args.bone_pass.map(BonePass::from).unwrap_or_default();
            let (epochs, batch, seed) = (args.epochs, args.batch, args.seed);
            let options = TrainOptions { epochs, batch, lr, lr_decay, seed, bone_weight, bone_pass };
            let trainer = Trainer::new(gpu, data, model, options).with_context(|| match &args.data {
                Some(path) => format!("--data {}", path.display()),
                None => "the synthetic data".into(),
            })?;
            (trainer, None)
        }
    })
}

/// A fine-tune's options from `checkpoint` (read from `path`) and the flags: the rate `--lr`
/// gives, else the checkpoint's with a kept Adam, else [`FINE_TUNE_RATE_SHARE`] of it (returned
/// beside the options, for the banner); the checkpoint's decay and bone weight unless given.
fn fine_tune_options(checkpoint: &Checkpoint, path: &Path, args: &Args) -> anyhow::Result<(TrainOptions, Option<f32>)> {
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
    let (lr, shared_rate) = match (args.lr, args.keep_adam) {
        (Some(lr), _) => (lr, None),
        (None, true) => (recorded.lr, None),
        (None, false) => (decimal_share(recorded.lr, FINE_TUNE_RATE_SHARE), Some(recorded.lr)),
    };
    let options = TrainOptions {
        batch: args.batch,
        lr,
        lr_decay: args.lr_decay.unwrap_or(recorded.lr_decay),
        seed: args.seed,
        bone_weight: args.bone_weight.unwrap_or(recorded.bone_weight),
        bone_pass: args.bone_pass.map_or(recorded.bone_pass, BonePass::from),
        ..recorded
    };
    Ok((options, shared_rate))
}

/// Whether the model's input dropout spares the root motion, refusing the flags that would change
/// a checkpoint's input dropout: a fresh model's is as asked, a resumed one's as its checkpoint
/// recorded.
pub(super) fn input_dropout<N: Network>(trainer: &Trainer<N>, begin: &Begin, args: &Args) -> anyhow::Result<bool> {
    let spared = (autoencoder::SPARED_KEY.to_string(), autoencoder::SPARED_ROOT_MOTION.to_string());
    let spared = trainer.model.metadata().contains(&spared);
    if let Some((_, path)) = begin.checkpoint().filter(|_| args.spare_root_motion && !spared) {
        bail!(
            "{}: this run's input dropout drops every channel, so --spare-root-motion cannot join it; leave the flag out to go on from it",
            path.display()
        );
    }
    if let (Some((_, path)), Some(asked)) = (begin.checkpoint(), args.input_dropout)
        && input_rate(trainer).unwrap_or_else(|| hidden_rate().to_string()) != asked.to_string()
    {
        bail!(
            "{}: this run was trained with another input dropout, so --input-dropout {asked} cannot join it; leave the flag out to go on from it",
            path.display()
        );
    }
    Ok(spared)
}

/// The input dropout's rate as the model records it, where it is not every layer's.
pub(super) fn input_rate<N: Network>(trainer: &Trainer<N>) -> Option<String> {
    trainer.model.metadata().into_iter().find(|(k, _)| k == autoencoder::INPUT_RATE_KEY).map(|(_, v)| v)
}

/// Every dropout layer's rate but the input's.
pub(super) fn hidden_rate() -> f32 {
    AutoencoderConfig::default().dropout
}

/// A resumed run's rate, decay, bone weight and bone pass changed to the flags' where they differ, said as
/// `, lr 1e-3 → 3e-4 from here on, …` for the banner.
pub(super) fn apply_changes<N: Network>(gpu: &Gpu, trainer: &mut Trainer<N>, args: &Args) -> anyhow::Result<String> {
    let mut changed = String::new();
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
    if let Some(pass) = args.bone_pass.map(BonePass::from)
        && pass != trainer.options.bone_pass
    {
        changed += &format!(", bone pass {} → {} from here on", trainer.options.bone_pass.name(), pass.name());
        trainer.set_bone_pass(gpu, pass)?;
    }
    Ok(changed)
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
pub(super) const FINE_TUNE_RATE_SHARE: f32 = 0.3;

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
pub(super) fn warn_if_far<N: Network>(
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

#[cfg(test)]
mod tests {
    use super::*;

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
