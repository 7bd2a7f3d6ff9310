//! How a run begins: a fresh network on a dataset, a checkpoint resumed where it stopped, or a
//! checkpoint fine-tuned on new data; each checked against the data before anything is trained.

use std::path::Path;

use manifold_core::{Gpu, Part, Shape};
use manifold_motion::dataset::Dataset;
use manifold_motion::features;
use manifold_motion::layout::CHANNELS;

use super::data::{data_metadata, normalised_splits, same_conventions};
use super::{FINE_TUNED_DATA_KEY, Position, TrainOptions, Trainer, exact, graph};
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::error::Error;
use crate::network::{Network, Targets};

impl<N: Network> Trainer<N> {
    /// Trains `model`, a fresh network, on `data`.
    pub fn new(gpu: &Gpu, data: &Dataset, model: N, options: TrainOptions) -> Result<Trainer<N>, Error> {
        // A model learns the features its windows hold, and is given this build's: windows from an
        // earlier build would teach it features no clip reaches it in.
        if let Some(problem) = features::earlier_windows(data.features_version) {
            return Err(Error::Train(format!("the dataset was {problem}")));
        }
        Trainer::build(gpu, data, model, options, Position::default(), (&data.mean, &data.std), false)
    }

    /// Continues the run `checkpoint` (read from `path`) stopped: its network, Adam's moments, its
    /// position and its batch, rate, decay and seed. `epochs` is where the run ends now. A
    /// checkpoint from before decay was recorded kept a constant rate.
    pub fn resume(
        gpu: &Gpu,
        data: &Dataset,
        checkpoint: &Checkpoint,
        path: &Path,
        epochs: u64,
    ) -> Result<Trainer<N>, Error> {
        let fail = |problem: String| Error::from(CheckpointError { path: path.into(), problem });
        let options = TrainOptions::recorded(checkpoint, path, epochs)?;
        let position = Position {
            epoch: exact(checkpoint, path, "epoch")?,
            batch: exact(checkpoint, path, "epoch_batch")?,
            step: exact(checkpoint, path, "step")?,
        };
        same_conventions(checkpoint, data).map_err(fail)?;
        // One run trains on windows of one version.
        let run = checkpoint.features_version().map_err(fail)?;
        if run != data.features_version {
            return Err(fail(format!(
                "the run trained on windows in features {run}, but this dataset is in features {}; resume it on \
                 the dataset it started on, or train a new run on this one (--fine-tune starts one from it)",
                data.features_version
            )));
        }
        let model = N::from_checkpoint(gpu, checkpoint, path)?;
        upload_adam(gpu, &model, checkpoint, path, "resume")?;
        let mut trainer =
            Trainer::build(gpu, data, model, options, position, (&checkpoint.mean, &checkpoint.std), true)?;
        // A fine-tuned run goes on recording the data it is fine-tuned on.
        if let Some(fingerprint) = checkpoint.meta.get(FINE_TUNED_DATA_KEY) {
            trainer.meta.push((FINE_TUNED_DATA_KEY.into(), fingerprint.clone()));
        }
        Ok(trainer)
    }

    /// Starts a new run on `data` from the network `checkpoint` (read from `path`) holds: its
    /// weights and its normalisation, which the windows are then normalised by, so that the network
    /// is first shown inputs as it was trained on them. Adam, the position and the log start afresh
    /// under `options`. The data must be in the checkpoint's quirks and proportions, and in this
    /// build's features, which the network may not have learnt yet (a model of an earlier build, or
    /// one imported).
    ///
    /// With `keep_adam`, Adam's moments and step count are the checkpoint's instead, as a resume
    /// takes them: a fresh Adam's first step moves every parameter by the rate whatever its
    /// gradient. Only a training checkpoint has them, and they suit more of the corpus they were
    /// averaged over: on other captures, with larger gradients, the first steps are too large
    /// (`docs/transfer.md`, "Fine-tuning on your own captures").
    pub fn fine_tune(
        gpu: &Gpu,
        data: &Dataset,
        checkpoint: &Checkpoint,
        path: &Path,
        options: TrainOptions,
        keep_adam: bool,
    ) -> Result<Trainer<N>, Error> {
        let fail = |problem: String| Error::from(CheckpointError { path: path.into(), problem });
        if let Some(problem) = features::earlier_windows(data.features_version) {
            return Err(Error::Train(format!("the dataset was {problem}")));
        }
        same_conventions(checkpoint, data).map_err(fail)?;
        // The network may have learnt an earlier build's features: the new run learns this build's
        // alone (`data` is in them), and its checkpoint records them. A newer build's is refused.
        checkpoint.features_version().map_err(fail)?;
        // Read from a file: a normalisation that could not divide every channel is refused.
        let (mean, std) = (&checkpoint.mean, &checkpoint.std);
        if mean.len() != CHANNELS || std.len() != CHANNELS {
            return Err(fail(format!(
                "normalisation has {} / {} channels, expected {CHANNELS}",
                mean.len(),
                std.len()
            )));
        }
        if let Some(c) = std.iter().position(|&s| s <= 0.0) {
            return Err(fail(format!("the std of channel {c} is {}, not a positive scale", std[c])));
        }
        let model = N::from_checkpoint(gpu, checkpoint, path)?;
        let mut position = Position::default();
        if keep_adam {
            upload_adam(gpu, &model, checkpoint, path, "keep (--keep-adam)")?;
            // Adam's bias correction goes on from the step its moments were averaged to.
            position.step = exact(checkpoint, path, "step")?;
        }
        let mut trainer =
            Trainer::build(gpu, data, model, options, position, (&checkpoint.mean, &checkpoint.std), true)?;
        trainer.meta.push((FINE_TUNED_DATA_KEY.into(), data.normalisation_fingerprint()));
        Ok(trainer)
    }

    fn build(
        gpu: &Gpu,
        data: &Dataset,
        mut model: N,
        options: TrainOptions,
        position: Position,
        (mean, std): (&[f32], &[f32]),
        trained: bool,
    ) -> Result<Trainer<N>, Error> {
        let frames = data.window;
        let size = CHANNELS * frames;
        let (train, validation) = normalised_splits(data, &model, options.batch, (mean, std))?;
        let inputs = model.inputs();
        let pick = |windows: &[f32]| -> Vec<f32> {
            windows.chunks(size).flat_map(|w| w[inputs.start * frames..inputs.end * frames].iter().copied()).collect()
        };
        // (inputs, targets) of each split; a network that reads the whole window and is trained to
        // give it back (an autoencoder) has no targets beside its inputs.
        let (train, validation, target_channels) = match model.targets(data, trained) {
            Targets::Window if inputs == (0..CHANNELS) => ((train, None), (validation, None), CHANNELS),
            Targets::Window => ((pick(&train), Some(train)), (pick(&validation), Some(validation)), CHANNELS),
            Targets::Own { channels, train: t, validation: v } => {
                ((pick(&train), Some(t)), (pick(&validation), Some(v)), channels)
            }
        };
        let shape = Shape::new(options.batch, inputs.len(), frames);
        let target = train.1.is_some().then_some(target_channels);
        let step = graph(gpu, &model, &options, shape, target, (mean, std), position.step)?;
        let mut meta = data_metadata(data);
        meta.extend(model.metadata());
        Ok(Trainer {
            model,
            step,
            options,
            position,
            train,
            validation,
            frames,
            input_channels: inputs.len(),
            target_channels,
            mean: mean.to_vec(),
            std: std.to_vec(),
            meta,
            epoch_losses: Vec::new(),
            order: Vec::new(),
            order_epoch: None,
        })
    }
}

/// Puts the Adam moments `checkpoint` (read from `path`) stored for each of `model`'s parameters into
/// its store; `what` names the use (`resume`) in the error where the checkpoint has none.
fn upload_adam<N: Network>(
    gpu: &Gpu,
    model: &N,
    checkpoint: &Checkpoint,
    path: &Path,
    what: &str,
) -> Result<(), Error> {
    let fail = |problem: String| Error::from(CheckpointError { path: path.into(), problem });
    let (m, v) = checkpoint.adam.as_ref().ok_or_else(|| {
        fail(format!("no Adam state to {what}: a training checkpoint has it, a finished model does not"))
    })?;
    let store = model.store();
    for slot in store.slots() {
        let k = checkpoint.params.iter().position(|p| p.name == slot.name);
        let (m, v) = match k {
            Some(k) if m[k].len() == slot.len && v[k].len() == slot.len => (&m[k], &v[k]),
            _ => return Err(fail(format!("no Adam state for `{}`", slot.name))),
        };
        store.upload(gpu, Part::FirstMoment, &slot.name, m)?;
        store.upload(gpu, Part::SecondMoment, &slot.name, v)?;
    }
    Ok(())
}
