//! Training the 2016 autoencoder on a dataset: seeded shuffles, dropout-corrupted steps, validation
//! on the held-out files, and checkpoints that resume to the same loss sequence.
//!
//! Everything random is a function of the seed and a counter: the epoch's shuffle of
//! `(seed, epoch)`, each step's dropout and depool masks of `(seed, step)` (see
//! [`crate::train::step_seeds`]). A checkpoint stores the parameters, Adam's moments, the epoch, the
//! batch within it and the step, so a resumed run repeats an uninterrupted one bit for bit.

use std::path::Path;

use manifold_core::ops::adam::Adam;
use manifold_core::{Gpu, Part, Seed, Shape, Tensor};
use manifold_motion::dataset::Dataset;
use manifold_motion::layout::CHANNELS;

use crate::autoencoder::{Autoencoder, AutoencoderConfig};
use crate::checkpoint::{Checkpoint, CheckpointError, Named};
use crate::error::Error;
use crate::train::TrainStep;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainOptions {
    pub epochs: u64,
    pub batch: usize,
    pub lr: f32,
    pub seed: u64,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions { epochs: 25, batch: 16, lr: 1e-3, seed: 1 }
    }
}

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
}

pub struct Trainer {
    pub model: Autoencoder,
    step: TrainStep,
    pub options: TrainOptions,
    pub position: Position,
    /// Normalised training and validation windows, (N, CHANNELS, frames).
    train: Vec<f32>,
    validation: Vec<f32>,
    frames: usize,
    mean: Vec<f32>,
    std: Vec<f32>,
    meta: Vec<(String, String)>,
    /// Losses of the epoch so far (for the epoch's mean).
    epoch_losses: Vec<f32>,
    /// The window order of `order_epoch`, computed once per epoch.
    order: Vec<usize>,
    order_epoch: Option<u64>,
}

impl Trainer {
    /// A fresh model for `data`, or the one in `resume` (whose options then win over `options`'
    /// epochs only).
    pub fn new(
        gpu: &Gpu,
        data: &Dataset,
        options: TrainOptions,
        resume: Option<(&Checkpoint, &Path)>,
    ) -> Result<Trainer, Error> {
        let frames = data.window;
        let size = CHANNELS * frames;
        let normalise = |split: u8| -> Vec<f32> {
            (0..data.len())
                .filter(|&n| data.window_split[n] == split)
                .flat_map(|n| {
                    data.window(n).iter().enumerate().map(|(i, &x)| (x - data.mean[i / frames]) / data.std[i / frames])
                })
                .collect()
        };
        let (train, validation) = (normalise(0), normalise(1));
        if train.len() / size < options.batch {
            return Err(Error::Train(format!(
                "{} training windows are fewer than one batch of {}; lower --batch or add data",
                train.len() / size,
                options.batch
            )));
        }
        let mut options = options;
        let mut position = Position::default();
        let model = match resume {
            None => Autoencoder::new(gpu, AutoencoderConfig::default(), Seed(options.seed))?,
            Some((checkpoint, path)) => {
                let fail = |problem: String| Error::from(CheckpointError { path: path.into(), problem });
                let number = |key: &str| {
                    checkpoint
                        .meta
                        .get(key)
                        .and_then(|v| v.parse::<f64>().ok())
                        .ok_or_else(|| fail(format!("no `{key}` to resume from")))
                };
                options = TrainOptions {
                    epochs: options.epochs,
                    batch: number("batch")? as usize,
                    lr: number("lr")? as f32,
                    seed: number("seed")? as u64,
                };
                position = Position {
                    epoch: number("epoch")? as u64,
                    batch: number("epoch_batch")? as usize,
                    step: number("step")? as u64,
                };
                let model = Autoencoder::from_checkpoint(gpu, checkpoint, path)?;
                let (m, v) = checkpoint
                    .adam
                    .as_ref()
                    .ok_or_else(|| fail("no Adam state: only training checkpoints resume".into()))?;
                for (k, slot) in model.store.slots().iter().enumerate() {
                    model.store.upload(gpu, Part::FirstMoment, &slot.name, &m[k])?;
                    model.store.upload(gpu, Part::SecondMoment, &slot.name, &v[k])?;
                }
                model
            }
        };
        let shape = Shape::new(options.batch, CHANNELS, frames);
        let adam = Adam { lr: options.lr, ..Adam::default() };
        let mut step = TrainStep::new(gpu, &model, shape, adam, Seed(options.seed))?;
        step.set_steps(position.step);
        let meta = vec![
            ("quirks".to_string(), data.quirks.clone()),
            ("frame_rate".to_string(), data.frame_rate.to_string()),
            ("window".to_string(), frames.to_string()),
            ("joint_map".to_string(), joint_maps(data)),
        ];
        Ok(Trainer {
            model,
            step,
            options,
            position,
            train,
            validation,
            frames,
            mean: data.mean.clone(),
            std: data.std.clone(),
            meta,
            epoch_losses: Vec::new(),
            order: Vec::new(),
            order_epoch: None,
        })
    }

    pub fn train_windows(&self) -> usize {
        self.train.len() / (CHANNELS * self.frames)
    }

    pub fn validation_windows(&self) -> usize {
        self.validation.len() / (CHANNELS * self.frames)
    }

    pub fn batches_per_epoch(&self) -> usize {
        self.train_windows() / self.options.batch
    }

    /// The window order of `epoch`: a Fisher–Yates shuffle driven by SplitMix64 of (seed, epoch).
    pub fn order(&self, epoch: u64) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.train_windows()).collect();
        let mut state = Seed(self.options.seed).derive(1 << 40 | epoch).0;
        for i in (1..order.len()).rev() {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            order.swap(i, (z % (i as u64 + 1)) as usize);
        }
        order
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
        let size = CHANNELS * self.frames;
        let b = self.options.batch;
        let mut batch = Vec::with_capacity(b * size);
        for &w in &self.order[self.position.batch * b..(self.position.batch + 1) * b] {
            batch.extend_from_slice(&self.train[w * size..(w + 1) * size]);
        }
        self.step.input().upload(gpu, &batch)?;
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

    /// Validates and starts the next epoch.
    pub fn finish_epoch(&mut self, gpu: &Gpu, seconds: f64) -> Result<EpochLog, Error> {
        let train_loss =
            self.epoch_losses.iter().map(|&l| f64::from(l)).sum::<f64>() / self.epoch_losses.len().max(1) as f64;
        let validation_loss = self.validation_loss(gpu)?;
        let log =
            EpochLog { epoch: self.position.epoch + 1, step: self.position.step, train_loss, validation_loss, seconds };
        self.position.epoch += 1;
        self.position.batch = 0;
        self.epoch_losses.clear();
        Ok(log)
    }

    /// Reconstruction MSE at inference over the validation windows (NaN when there are none).
    pub fn validation_loss(&self, gpu: &Gpu) -> Result<f64, Error> {
        let size = CHANNELS * self.frames;
        let n = self.validation_windows();
        if n == 0 {
            return Ok(f64::NAN);
        }
        let (mut sum, chunk) = (0.0f64, 16);
        for start in (0..n).step_by(chunk) {
            let count = chunk.min(n - start);
            let x = &self.validation[start * size..(start + count) * size];
            let input = Tensor::from_slice(gpu, Shape::new(count, CHANNELS, self.frames), x)?;
            let y = self.model.reconstruct(gpu, &input)?.download(gpu)?;
            sum += x.iter().zip(&y).map(|(a, b)| f64::from(a - b).powi(2)).sum::<f64>();
        }
        Ok(sum / (n * size) as f64)
    }

    /// A checkpoint of everything needed to resume: parameters, Adam's moments, position, options.
    pub fn checkpoint(&self, gpu: &Gpu, log: &[EpochLog]) -> Result<Checkpoint, Error> {
        let store = &self.model.store;
        let mut params = Vec::new();
        let (mut m, mut v) = (Vec::new(), Vec::new());
        for slot in store.slots() {
            let (enc, dec) = (self.model.encoder, self.model.decoder);
            let shape = match slot.name.as_str() {
                crate::autoencoder::ENCODER_WEIGHT => vec![enc.c_out, enc.c_in, enc.width],
                crate::autoencoder::DECODER_WEIGHT => vec![dec.c_out, dec.c_in, dec.width],
                _ => vec![slot.len],
            };
            params.push(Named { name: slot.name.clone(), shape, data: store.download(gpu, Part::Value, &slot.name)? });
            m.push(store.download(gpu, Part::FirstMoment, &slot.name)?);
            v.push(store.download(gpu, Part::SecondMoment, &slot.name)?);
        }
        let mut meta: std::collections::BTreeMap<String, String> = self.meta.iter().cloned().collect();
        let p = self.position;
        for (k, value) in [
            ("epoch", p.epoch.to_string()),
            ("epoch_batch", p.batch.to_string()),
            ("step", p.step.to_string()),
            ("batch", self.options.batch.to_string()),
            ("lr", self.options.lr.to_string()),
            ("seed", self.options.seed.to_string()),
            ("source", "manifold train cae".to_string()),
        ] {
            meta.insert(k.into(), value);
        }
        meta.insert("log".into(), log.iter().map(EpochLog::csv).collect::<Vec<_>>().join("\n"));
        Ok(Checkpoint {
            arch: "cae2016".into(),
            params,
            adam: Some((m, v)),
            mean: self.mean.clone(),
            std: self.std.clone(),
            meta,
        })
    }
}

impl EpochLog {
    pub const CSV_HEADER: &'static str = "epoch,step,train_loss,validation_loss,seconds";

    pub fn csv(&self) -> String {
        format!("{},{},{},{},{:.3}", self.epoch, self.step, self.train_loss, self.validation_loss, self.seconds)
    }

    /// The epoch log a checkpoint carries (`log` metadata, one CSV line per epoch).
    pub fn history(checkpoint: &Checkpoint) -> Vec<EpochLog> {
        let text = checkpoint.meta.get("log").map_or("", String::as_str);
        text.lines()
            .filter_map(|line| {
                let f: Vec<&str> = line.split(',').collect();
                Some(EpochLog {
                    epoch: f.first()?.parse().ok()?,
                    step: f.get(1)?.parse().ok()?,
                    train_loss: f.get(2)?.parse().ok()?,
                    validation_loss: f.get(3)?.parse().unwrap_or(f64::NAN),
                    seconds: f.get(4)?.parse().ok()?,
                })
            })
            .collect()
    }
}

fn joint_maps(data: &Dataset) -> String {
    let mut maps: Vec<&str> = data.files.iter().map(|f| f.joint_map.as_str()).collect();
    maps.sort_unstable();
    maps.dedup();
    maps.join(",")
}
