//! Training any of Manifold's networks on a dataset: seeded shuffles, dropout-corrupted steps,
//! validation on the held-out files, and checkpoints that resume to the same loss sequence.
//!
//! Everything random is a function of the seed and a counter: the epoch's shuffle of
//! `(seed, epoch)`, each step's dropout and depool masks of `(seed, step)` (see
//! [`crate::net::step_seed`]). A checkpoint stores the parameters, Adam's moments, the epoch, the
//! batch within it and the step, so a resumed run repeats an uninterrupted one bit for bit.
//!
//! | model | input | target |
//! |---|---|---|
//! | autoencoder | the normalised window | itself |
//! | trajectory network Υ (+ frozen decoder) | root motion and contacts (7 channels) | the window |
//! | foot-contact network Γ | root motion (3 channels) | the gait labels of its contacts (spec §1.8) |

use std::path::Path;

use manifold_core::ops::adam::Adam;
use manifold_core::ops::bone_length::Bone;
use manifold_core::{Gpu, Seed, Shape, Tensor};
use manifold_motion::layout::{self, CHANNELS};

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::error::Error;
use crate::net::{self, Task, TrainGraph};
use crate::network::Network;

mod begin;
mod data;

pub use data::{SKATING_RATIO_KEY, SPEED_RANGE_KEY, trained_on};

/// How a run trains: its length, batch, rate and the rate's decay, seed, and the bone-length term.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainOptions {
    pub epochs: u64,
    pub batch: usize,
    /// Adam's learning rate for the epoch being trained: each epoch's end multiplies it by `lr_decay`.
    pub lr: f32,
    /// The factor the rate is multiplied by at the end of every epoch (1: a constant rate). The
    /// rate lives in the checkpoint, so a resumed run decays exactly as an uninterrupted one.
    pub lr_decay: f32,
    pub seed: u64,
    /// The weight of the bone-length term ([`crate::net::BoneTerm`]): each bone of the output as
    /// long as the target's, in units of the joints' std. 0 (the original's objective) leaves it out.
    pub bone_weight: f32,
    /// Which output the bone-length term holds.
    pub bone_pass: BonePass,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            epochs: 25,
            batch: 16,
            lr: 1e-3,
            lr_decay: 1.0,
            seed: 1,
            bone_weight: 0.0,
            bone_pass: BonePass::Training,
        }
    }
}

/// Which output the bone-length term holds ([`crate::net::BoneTerm::clean`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BonePass {
    /// The training pass's, through the dropout masks and the random depool.
    #[default]
    Training,
    /// A second pass of each batch without dropout and with the spread depool: the
    /// reconstruction `eval` measures.
    Clean,
}

impl BonePass {
    pub const ALL: [BonePass; 2] = [BonePass::Training, BonePass::Clean];

    pub fn name(self) -> &'static str {
        match self {
            BonePass::Training => "training",
            BonePass::Clean => "clean",
        }
    }
}

impl TrainOptions {
    /// The options the run of `checkpoint` (read from `path`) trained under, ending at `epochs`. A
    /// checkpoint from before decay or the bone term were recorded trained without them.
    pub fn recorded(checkpoint: &Checkpoint, path: &Path, epochs: u64) -> Result<TrainOptions, Error> {
        let fail = |problem: String| Error::from(CheckpointError { path: path.into(), problem });
        let options = TrainOptions {
            epochs,
            batch: exact(checkpoint, path, "batch")?,
            lr: exact(checkpoint, path, "lr")?,
            lr_decay: if checkpoint.meta.contains_key("lr_decay") { exact(checkpoint, path, "lr_decay")? } else { 1.0 },
            seed: exact(checkpoint, path, "seed")?,
            bone_weight: if checkpoint.meta.contains_key(BONE_WEIGHT_KEY) {
                exact(checkpoint, path, BONE_WEIGHT_KEY)?
            } else {
                0.0
            },
            bone_pass: match checkpoint.meta.get(BONE_PASS_KEY) {
                None => BonePass::Training,
                Some(text) => BonePass::ALL
                    .into_iter()
                    .find(|p| p.name() == text)
                    .ok_or_else(|| fail(format!("`{BONE_PASS_KEY}` is {text:?}, not `training` or `clean`")))?,
            },
        };
        // Read from a file: a rate or factor that no run could have written is refused, not trained at.
        if !(options.lr > 0.0 && options.lr.is_finite()) {
            return Err(fail(format!("`lr` is {}, not a positive rate", options.lr)));
        }
        if !(options.lr_decay > 0.0 && options.lr_decay <= 1.0) {
            return Err(fail(format!("`lr_decay` is {}, not a factor in (0, 1]", options.lr_decay)));
        }
        if !(options.bone_weight >= 0.0 && options.bone_weight.is_finite()) {
            return Err(fail(format!("`{BONE_WEIGHT_KEY}` is {}, not a weight of 0 or more", options.bone_weight)));
        }
        Ok(options)
    }
}

/// The checkpoint metadata of a fine-tuned run: the fingerprint of the normalisation of the data it
/// is fine-tuned on ([`Dataset::normalisation_fingerprint`]), whose windows it normalises by the
/// checkpoint's own.
///
/// [`Dataset::normalisation_fingerprint`]: manifold_motion::dataset::Dataset::normalisation_fingerprint
pub const FINE_TUNED_DATA_KEY: &str = "fine_tuned_data";

/// The checkpoint metadata with [`TrainOptions::bone_weight`], written where it is not 0.
pub const BONE_WEIGHT_KEY: &str = "bone_weight";

/// The checkpoint metadata with [`TrainOptions::bone_pass`], written where the term is on the
/// clean pass (`clean`); a checkpoint without it trained on the training pass.
pub const BONE_PASS_KEY: &str = "bone_pass";

/// Where training stands: the next batch to train is `batch` of `epoch` (both from 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Position {
    pub epoch: u64,
    pub batch: usize,
    pub step: u64,
}

/// One finished epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpochLog {
    pub epoch: u64,
    pub step: u64,
    /// Mean reconstruction loss of the epoch's training steps (with dropout), normalised space.
    pub train_loss: f64,
    /// Reconstruction MSE on the validation windows at inference (no dropout, spread depool).
    pub validation_loss: f64,
    pub seconds: f64,
    /// The learning rate the epoch ended at (unknown in logs from before rates were logged).
    pub lr: Option<f32>,
}

pub struct Trainer<N> {
    pub model: N,
    step: TrainGraph,
    pub options: TrainOptions,
    pub position: Position,
    /// Network inputs and targets of the training and validation windows, (N, channels, frames);
    /// no targets for an autoencoder, whose target is its input.
    train: (Vec<f32>, Option<Vec<f32>>),
    validation: (Vec<f32>, Option<Vec<f32>>),
    frames: usize,
    input_channels: usize,
    target_channels: usize,
    mean: Vec<f32>,
    std: Vec<f32>,
    meta: Vec<(String, String)>,
    /// Losses of the epoch so far (for the epoch's mean).
    epoch_losses: Vec<f32>,
    /// The window order of `order_epoch`, computed once per epoch.
    order: Vec<usize>,
    order_epoch: Option<u64>,
}

impl<N: Network> Trainer<N> {
    pub fn train_windows(&self) -> usize {
        self.train.0.len() / (self.input_channels * self.frames)
    }

    pub fn validation_windows(&self) -> usize {
        self.validation.0.len() / (self.input_channels * self.frames)
    }

    pub fn batches_per_epoch(&self) -> usize {
        self.train_windows() / self.options.batch
    }

    /// The window order of `epoch`: a Fisher–Yates shuffle driven by SplitMix64 of (seed, epoch),
    /// the stream [`Seed::derive`] gives (its k-th value is the k-th SplitMix64 output).
    pub fn order(&self, epoch: u64) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.train_windows()).collect();
        let stream = Seed(self.options.seed).derive(1 << 40 | epoch);
        for (k, i) in (1..order.len()).rev().enumerate() {
            let z = stream.derive(k as u64).0;
            order.swap(i, (z % (i as u64 + 1)) as usize);
        }
        order
    }

    /// Another learning rate from the next step on (a resumed run that spiked, continued lower).
    /// Checkpoints record it; the loss sequence is then no longer the uninterrupted run's. A
    /// decaying run decays from this rate.
    pub fn set_lr(&mut self, lr: f32) {
        self.options.lr = lr;
        self.step.set_lr(lr);
    }

    /// Trains from here on with the bone-length term at `weight` (0: without it). Checkpoints
    /// record it, and the loss sequence is no longer the uninterrupted run's.
    pub fn set_bone_weight(&mut self, gpu: &Gpu, weight: f32) -> Result<(), Error> {
        self.rebuild(gpu, TrainOptions { bone_weight: weight, ..self.options })
    }

    /// Trains from here on with the bone-length term on `pass`'s output, as
    /// [`Trainer::set_bone_weight`] with its weight.
    pub fn set_bone_pass(&mut self, gpu: &Gpu, pass: BonePass) -> Result<(), Error> {
        self.rebuild(gpu, TrainOptions { bone_pass: pass, ..self.options })
    }

    /// The training step rebuilt for `options`, at the step count reached.
    fn rebuild(&mut self, gpu: &Gpu, options: TrainOptions) -> Result<(), Error> {
        let shape = self.step.input().shape();
        let target = self.train.1.is_some().then_some(self.target_channels);
        let step = graph(gpu, &self.model, &options, shape, target, (&self.mean, &self.std), self.step.steps())?;
        self.step = step;
        self.options = options;
        Ok(())
    }

    /// Another per-epoch decay from the end of this epoch on.
    pub fn set_lr_decay(&mut self, decay: f32) {
        self.options.lr_decay = decay;
    }

    /// Trains the next batch and returns its reconstruction loss. Returns `None` at the end of the
    /// epoch without training; [`Trainer::finish_epoch`] then validates and moves on.
    pub fn next_batch(&mut self, gpu: &Gpu) -> Result<Option<f32>, Error> {
        if self.position.batch >= self.batches_per_epoch() {
            return Ok(None);
        }
        if self.order_epoch != Some(self.position.epoch) {
            self.order = self.order(self.position.epoch);
            self.order_epoch = Some(self.position.epoch);
        }
        let (size, target_size) = (self.input_channels * self.frames, self.target_channels * self.frames);
        let b = self.options.batch;
        let windows = &self.order[self.position.batch * b..(self.position.batch + 1) * b];
        let gather = |data: &[f32], size: usize| -> Vec<f32> {
            windows.iter().flat_map(|&w| data[w * size..(w + 1) * size].iter().copied()).collect()
        };
        self.step.input().upload(gpu, &gather(&self.train.0, size))?;
        if let (Some(targets), Some(tensor)) = (&self.train.1, self.step.target()) {
            tensor.upload(gpu, &gather(targets, target_size))?;
        }
        let loss = match self.step.step(gpu, true) {
            Ok(terms) => terms.map_or(f32::NAN, |t| t[0]),
            Err(manifold_core::Error::NonFiniteLoss { step, value }) => {
                return Err(Error::Train(format!(
                    "the loss became {value} at step {step} (epoch {}); lower the learning rate (--lr {:e} now) and \
                     resume from the last checkpoint, which is kept as it was",
                    self.position.epoch + 1,
                    self.options.lr
                )));
            }
            Err(e) => return Err(e.into()),
        };
        self.position.batch += 1;
        self.position.step = self.step.steps();
        self.epoch_losses.push(loss);
        Ok(Some(loss))
    }

    /// Validates, decays the rate and starts the next epoch.
    pub fn finish_epoch(&mut self, gpu: &Gpu, seconds: f64) -> Result<EpochLog, Error> {
        let train_loss =
            self.epoch_losses.iter().map(|&l| f64::from(l)).sum::<f64>() / self.epoch_losses.len().max(1) as f64;
        let validation_loss = self.validation_loss(gpu)?;
        let log = EpochLog {
            epoch: self.position.epoch + 1,
            step: self.position.step,
            train_loss,
            validation_loss,
            seconds,
            lr: Some(self.options.lr),
        };
        self.position.epoch += 1;
        self.position.batch = 0;
        self.epoch_losses.clear();
        if self.options.lr_decay != 1.0 {
            self.set_lr(self.options.lr * self.options.lr_decay);
        }
        Ok(log)
    }

    /// The MSE against the targets at inference over the validation windows (NaN when there are
    /// none).
    pub fn validation_loss(&self, gpu: &Gpu) -> Result<f64, Error> {
        let (size, target_size) = (self.input_channels * self.frames, self.target_channels * self.frames);
        let n = self.validation_windows();
        if n == 0 {
            return Ok(f64::NAN);
        }
        let layers = self.model.layers();
        let (mut sum, chunk) = (0.0f64, 16);
        for start in (0..n).step_by(chunk) {
            let count = chunk.min(n - start);
            let x = &self.validation.0[start * size..(start + count) * size];
            let target = match &self.validation.1 {
                Some(t) => &t[start * target_size..(start + count) * target_size],
                None => x,
            };
            let input = Tensor::from_slice(gpu, Shape::new(count, self.input_channels, self.frames), x)?;
            let y = net::infer(gpu, &layers, self.model.stores(), &input)?.download(gpu)?;
            sum += target.iter().zip(&y).map(|(a, b)| f64::from(a - b).powi(2)).sum::<f64>();
        }
        Ok(sum / (n * target_size) as f64)
    }

    /// A checkpoint of everything needed to resume: parameters, Adam's moments, position, options.
    pub fn checkpoint(&self, gpu: &Gpu, log: &[EpochLog]) -> Result<Checkpoint, Error> {
        let (params, moments) = self.model.named(gpu)?;
        let mut meta: std::collections::BTreeMap<String, String> = self.meta.iter().cloned().collect();
        let p = self.position;
        for (k, value) in [
            ("epoch", p.epoch.to_string()),
            ("epoch_batch", p.batch.to_string()),
            ("step", p.step.to_string()),
            ("batch", self.options.batch.to_string()),
            ("lr", self.options.lr.to_string()),
            ("lr_decay", self.options.lr_decay.to_string()),
            ("seed", self.options.seed.to_string()),
            ("source", format!("manifold train {}", self.model.arch())),
        ] {
            meta.insert(k.into(), value);
        }
        if self.options.bone_weight > 0.0 {
            meta.insert(BONE_WEIGHT_KEY.into(), self.options.bone_weight.to_string());
            if self.options.bone_pass == BonePass::Clean {
                meta.insert(BONE_PASS_KEY.into(), BonePass::Clean.name().into());
            }
        }
        meta.insert("log".into(), log.iter().map(EpochLog::csv).collect::<Vec<_>>().join("\n"));
        Ok(Checkpoint {
            arch: self.model.arch().into(),
            params,
            adam: Some(moments),
            mean: self.mean.clone(),
            std: self.std.clone(),
            meta,
        })
    }
}

impl EpochLog {
    pub const CSV_HEADER: &'static str = "epoch,step,train_loss,validation_loss,seconds,lr";

    pub fn csv(&self) -> String {
        let lr = self.lr.map_or(String::new(), |lr| lr.to_string());
        format!("{},{},{},{},{:.3},{lr}", self.epoch, self.step, self.train_loss, self.validation_loss, self.seconds)
    }

    /// The epoch log a checkpoint carries (`log` metadata, one CSV line per epoch). A line that is
    /// not six fields (or five, from before rates were logged) is an error naming the checkpoint
    /// and the line: a resumed run's log and loss curve must not quietly lose epochs.
    pub fn history(checkpoint: &Checkpoint, path: &Path) -> Result<Vec<EpochLog>, Error> {
        let text = checkpoint.meta.get("log").map_or("", String::as_str);
        let parse = |line: &str| {
            let f: Vec<&str> = line.split(',').collect();
            if !(5..=6).contains(&f.len()) {
                return None;
            }
            let lr = match f.get(5) {
                None | Some(&"") => None,
                Some(lr) => Some(lr.parse().ok()?),
            };
            Some(EpochLog {
                epoch: f[0].parse().ok()?,
                step: f[1].parse().ok()?,
                train_loss: f[2].parse().ok()?,
                validation_loss: f[3].parse().ok()?,
                seconds: f[4].parse().ok()?,
                lr,
            })
        };
        text.lines()
            .enumerate()
            .map(|(i, line)| {
                parse(line).ok_or_else(|| {
                    Error::from(CheckpointError {
                        path: path.into(),
                        problem: format!(
                            "line {} of its epoch log, {line:?}, is not `{}`",
                            i + 1,
                            EpochLog::CSV_HEADER
                        ),
                    })
                })
            })
            .collect()
    }
}

/// The training step of `model` for batches of `shape`, its objective with the bone-length term
/// where `options` ask for one, Adam at the run's rate and its step count at `steps`.
fn graph<N: Network>(
    gpu: &Gpu,
    model: &N,
    options: &TrainOptions,
    shape: Shape,
    target: Option<usize>,
    (mean, std): (&[f32], &[f32]),
    steps: u64,
) -> Result<TrainGraph, Error> {
    let mut objective = model.objective(shape);
    if options.bone_weight > 0.0 {
        let term = bone_term(target.unwrap_or(shape.channels), mean, std, options.bone_weight)?;
        objective.bone_lengths = Some(net::BoneTerm { clean: options.bone_pass == BonePass::Clean, ..term });
    }
    let layers = model.layers();
    let task = Task { layers: &layers, stores: model.stores(), target, objective: &objective };
    let adam = Adam { lr: options.lr, ..Adam::default() };
    let mut step = TrainGraph::new(gpu, task, shape, adam, Seed(options.seed))?;
    step.set_steps(steps);
    Ok(step)
}

/// The bone-length term on an output of `channels` feature channels: every bone of the canonical
/// skeleton, read out of normalised space by the dataset's statistics and measured in units of the
/// joints' mean std, so `weight` means the same on every dataset. It holds the training pass's
/// output; [`BonePass::Clean`] sets [`net::BoneTerm::clean`].
pub fn bone_term(channels: usize, mean: &[f32], std: &[f32], weight: f32) -> Result<net::BoneTerm, Error> {
    if channels != CHANNELS {
        return Err(Error::Train(format!(
            "--bone-weight holds each bone of a pose to its target's length, but this network outputs {channels} \
             channels, not the {CHANNELS} of a pose; leave it out"
        )));
    }
    let unit = std[layout::POSITIONS].iter().sum::<f32>() / layout::POSITIONS.len() as f32;
    let bones = layout::bones().map(|(_, child, parent)| Bone { child, parent, length: 0.0 }).collect();
    Ok(net::BoneTerm {
        bones,
        gain: std.iter().map(|s| s / unit).collect(),
        offset: mean.iter().map(|m| m / unit).collect(),
        weight,
        clean: false,
    })
}

/// A resume number read with its own type: a seed above 2^53 or a step count comes back exactly,
/// and anything that does not parse as that type is an error naming the key and the value.
fn exact<T: std::str::FromStr>(checkpoint: &Checkpoint, path: &Path, key: &str) -> Result<T, Error> {
    let fail = |problem: String| Error::from(CheckpointError { path: path.into(), problem });
    let text = checkpoint.meta.get(key).ok_or_else(|| fail(format!("no `{key}` to resume from")))?;
    text.parse().map_err(|_| fail(format!("`{key}` is {text:?}, not a {}", std::any::type_name::<T>())))
}
