//! A trained autoencoder as a motion manifold: features in, their projection onto the manifold out,
//! with the checkpoint's normalisation and feature conventions.

use std::path::Path;

use manifold_core::{Gpu, Shape, Tensor};
use manifold_motion::canonical;
use manifold_motion::features::{self, Quirks};
use manifold_motion::layout::{self, CHANNELS};
use manifold_motion::retarget::Proportions;

use crate::autoencoder::Autoencoder;
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::error::Error;
use crate::network::Network;

/// A corruption applied in normalised space, as in the 2015 paper's Fig. 1 and the missing-joint demo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Corruption {
    /// Each normalised value dropped with probability `rate`, the rest scaled by 1/(1 − rate).
    Dropout(f32),
    /// One canonical joint's three channels set to the mean (0 once normalised).
    MissingJoint(usize),
    /// Every N-th frame held for N frames (every channel), as the original's demo_stepped does
    /// with N = 24: a capture at a 1/N frame rate.
    Stepped(usize),
}

impl Corruption {
    /// `dropout:0.5`, `missing-joint:LeftHand` or `stepped:24`.
    pub fn parse(text: &str) -> Result<Corruption, String> {
        match text.split_once(':') {
            Some(("stepped", n)) => match n.parse::<usize>() {
                Ok(n) if (2..=600).contains(&n) => Ok(Corruption::Stepped(n)),
                _ => Err(format!("`{text}`: the step must be a whole number of frames in 2..=600")),
            },
            Some(("dropout", rate)) => match rate.parse::<f32>() {
                Ok(r) if (0.0..1.0).contains(&r) => Ok(Corruption::Dropout(r)),
                _ => Err(format!("`{text}`: the dropout rate must be a number in [0, 1)")),
            },
            Some(("missing-joint", name)) => canonical::joint_named(name).map(Corruption::MissingJoint),
            _ => Err(format!("`{text}`: expected dropout:RATE, missing-joint:JOINT or stepped:FRAMES")),
        }
    }

    /// Whether the seed changes what is lost: dropout above 0 draws a new mask from each seed, and
    /// a missing joint or a stepped clip loses the same values from every seed.
    pub fn is_random(self) -> bool {
        matches!(self, Corruption::Dropout(rate) if rate > 0.0)
    }
}

pub struct Manifold {
    pub model: Autoencoder,
    pub checkpoint: Checkpoint,
}

impl Manifold {
    pub fn load(gpu: &Gpu, path: &Path) -> Result<Manifold, Error> {
        let checkpoint = Checkpoint::read(path)?;
        if checkpoint.mean.len() != CHANNELS || checkpoint.std.len() != CHANNELS {
            let problem = format!(
                "normalisation has {} / {} channels, expected {CHANNELS}",
                checkpoint.mean.len(),
                checkpoint.std.len()
            );
            return Err(CheckpointError { path: path.into(), problem }.into());
        }
        // The conventions its features are read in: a value this version does not know would
        // otherwise read clips in another body or with other quirks than the model learnt.
        let known = |key: &str, values: &[&str]| match checkpoint.meta.get(key) {
            Some(v) if !values.contains(&v.as_str()) => Err(CheckpointError {
                path: path.into(),
                problem: format!(
                    "metadata `{key}` is {v:?}; this version reads {} (a checkpoint from a newer version?)",
                    values.join(", ")
                ),
            }),
            _ => Ok(()),
        };
        known("quirks", &[Quirks::Corrected.name(), Quirks::Original.name()])?;
        checkpoint.proportions().map_err(|problem| CheckpointError { path: path.into(), problem })?;
        checkpoint.features_version().map_err(|problem| CheckpointError { path: path.into(), problem })?;
        let model = Autoencoder::from_checkpoint(gpu, &checkpoint, path)?;
        Ok(Manifold { model, checkpoint })
    }

    /// Whether `data` (read from `path`) was prepared with the feature conventions this model reads;
    /// a dataset of others would be described unlike the clips the model is given directly.
    pub fn check_conventions(&self, data: &manifold_motion::dataset::Dataset, path: &Path) -> Result<(), Error> {
        let model = self.quirks().name();
        if data.quirks != model {
            return Err(Error::Train(format!(
                "{}: prepared with --quirks {}, but the model reads `{model}` features; prepare it with --quirks {model}",
                path.display(),
                data.quirks
            )));
        }
        let body = self.proportions().name();
        if data.proportions != body {
            return Err(Error::Train(format!(
                "{}: prepared in {} proportions, but the model reads motion in {body} proportions; prepare it with \
                 --proportions {body}",
                path.display(),
                data.proportions
            )));
        }
        if let Some(problem) = features::earlier_windows(data.features_version) {
            return Err(Error::Train(format!(
                "{}: unlike the clips this build gives the model, {problem}",
                path.display()
            )));
        }
        Ok(())
    }

    /// Where the model learnt features of an earlier build than the ones it is now given, what
    /// changed since, for a warning. Clips that change are read unlike its training windows were;
    /// `None` where nothing changed for it: its own build's features, the original's export, or
    /// training files all on maps with toe joints (its metadata `joint_map`) where every change
    /// since was to rigs without.
    pub fn stale_features(&self) -> Option<String> {
        // Known: `load` refused a version it cannot read.
        let trained = self.checkpoint.features_version().unwrap_or(features::VERSION);
        let maps = self.checkpoint.meta.get("joint_map").map_or("", String::as_str);
        let toe_joints_only =
            !maps.is_empty() && maps.split(',').all(manifold_motion::retarget::JointMap::named_with_toe_joints);
        let unchanged = toe_joints_only && !features::changed_for_toe_joints_since(trained);
        (self.quirks() == Quirks::Corrected && trained < features::VERSION && !unchanged).then(|| {
            format!(
                "trained on windows in features {trained}, and this build reads clips in features {} ({}); where \
                 its training data held clips that changed, it learnt them unlike it reads them now: prepare that \
                 data again and train again to match",
                features::VERSION,
                features::changes_since(trained)
            )
        })
    }

    /// Whose body the model reads motion in: as its training data was prepared; `source` for the
    /// released weights (the original pipeline reads clips as they are, and the calibration holds it
    /// to that) and for checkpoints from before proportions were recorded.
    pub fn proportions(&self) -> Proportions {
        // Known: `load` refused any other.
        self.checkpoint.proportions().unwrap_or(Proportions::Source)
    }

    /// A clip's features in the model's conventions: its quirks and its proportions.
    pub fn features(&self, clip: &manifold_motion::clip::Clip) -> manifold_motion::features::Features {
        clip.features_in(self.quirks(), self.proportions())
    }

    /// The feature conventions the model was trained on.
    pub fn quirks(&self) -> Quirks {
        match self.checkpoint.meta.get("quirks").map(String::as_str) {
            Some("original") => Quirks::Original,
            _ => Quirks::Corrected,
        }
    }

    /// `features` (frames, CHANNELS) corrupted in normalised space; deterministic in `seed`.
    pub fn corrupt(&self, features: &[f32], corruption: Corruption, seed: u64) -> Vec<f32> {
        self.corrupt_with_mask(features, corruption, seed).0
    }

    /// The corrupted features and the mask of the values that survived (1) or were lost (0).
    pub fn corrupt_with_mask(&self, features: &[f32], corruption: Corruption, seed: u64) -> (Vec<f32>, Vec<f32>) {
        let frames = features.len() / CHANNELS;
        if let Corruption::Stepped(n) = corruption {
            let held = (0..frames).flat_map(|t| features[(t / n * n) * CHANNELS..][..CHANNELS].iter().copied());
            let mask = (0..frames).flat_map(|t| std::iter::repeat_n(if t % n == 0 { 1.0 } else { 0.0 }, CHANNELS));
            return (held.collect(), mask.collect());
        }
        let mut mask = vec![1.0f32; features.len()];
        let (mean, std) = (&self.checkpoint.mean, &self.checkpoint.std);
        // The k-th draw is SplitMix64's k-th output from the state `seed ^ γ`.
        let (stream, mut k) = (manifold_core::Seed(seed ^ 0x9E37_79B9_7F4A_7C15), 0u64);
        let mut uniform = move || {
            k += 1;
            (stream.derive(k - 1).0 >> 40) as f32 / (1u64 << 24) as f32
        };
        let corrupted = features
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let c = i % CHANNELS;
                let n = (x - mean[c]) / std[c];
                let lost = match corruption {
                    Corruption::Dropout(rate) => uniform() < rate,
                    Corruption::MissingJoint(j) => layout::joint(j).contains(&c),
                    Corruption::Stepped(_) => false,
                };
                let n = match corruption {
                    _ if lost => 0.0,
                    Corruption::Dropout(rate) => n / (1.0 - rate),
                    _ => n,
                };
                if lost {
                    mask[i] = 0.0;
                }
                n * std[c] + mean[c]
            })
            .collect();
        (corrupted, mask)
    }

    /// `features` (frames, CHANNELS) normalised, channel-major `(CHANNELS, padded)`, with `padded` the
    /// next frame count the model's pooling divides (even; for the 2015 model, a multiple of 8),
    /// the last frame repeated into the padding.
    pub fn normalise(&self, features: &[f32]) -> (Vec<f32>, usize) {
        let frames = features.len() / CHANNELS;
        let padded = frames.next_multiple_of(self.model.config.frame_multiple());
        let (mean, std) = (&self.checkpoint.mean, &self.checkpoint.std);
        let mut x = vec![0.0f32; CHANNELS * padded];
        for t in 0..padded {
            let source = t.min(frames.saturating_sub(1));
            for c in 0..CHANNELS {
                x[c * padded + t] = (features[source * CHANNELS + c] - mean[c]) / std[c];
            }
        }
        (x, padded)
    }

    /// Φ(x) of the dataset windows `chosen`, in batches of 16 (each window normalised with the
    /// checkpoint's statistics); `each` gets the window's number and its hidden units `(hidden,
    /// window / 2)` in `chosen`'s order.
    pub fn encode_windows(
        &self,
        gpu: &Gpu,
        data: &manifold_motion::dataset::Dataset,
        chosen: &[usize],
        mut each: impl FnMut(usize, &[f32]),
    ) -> Result<(), Error> {
        let frames = data.window;
        let (mean, std) = (&self.checkpoint.mean, &self.checkpoint.std);
        for batch in chosen.chunks(16) {
            let x: Vec<f32> = batch
                .iter()
                .flat_map(|&n| {
                    data.window(n).iter().enumerate().map(|(i, &v)| (v - mean[i / frames]) / std[i / frames])
                })
                .collect();
            let input = Tensor::from_slice(gpu, Shape::new(batch.len(), CHANNELS, frames), &x)?;
            let h = self.model.encode(gpu, &input)?.download(gpu)?;
            let size = h.len() / batch.len();
            for (k, &n) in batch.iter().enumerate() {
                each(n, &h[k * size..(k + 1) * size]);
            }
        }
        Ok(())
    }

    /// Φ(x) of `features` (frames, CHANNELS): the hidden units `(hidden, padded / 2)` and `padded`.
    pub fn encode(&self, gpu: &Gpu, features: &[f32]) -> Result<(Vec<f32>, usize), Error> {
        let (x, padded) = self.normalise(features);
        let input = Tensor::from_slice(gpu, Shape::new(1, CHANNELS, padded), &x)?;
        Ok((self.model.encode(gpu, &input)?.download(gpu)?, padded))
    }

    /// Φ†(Φ(x)) of `features` (frames, CHANNELS), normalised in and out. A frame count the model's
    /// pooling does not divide is padded by repeating the last frame (see [`Manifold::normalise`]),
    /// and the padding dropped again.
    pub fn reconstruct(&self, gpu: &Gpu, features: &[f32]) -> Result<Vec<f32>, Error> {
        let frames = features.len() / CHANNELS;
        let (x, padded) = self.normalise(features);
        let (mean, std) = (&self.checkpoint.mean, &self.checkpoint.std);
        let input = Tensor::from_slice(gpu, Shape::new(1, CHANNELS, padded), &x)?;
        let y = self.model.reconstruct(gpu, &input)?.download(gpu)?;
        let mut out = vec![0.0f32; frames * CHANNELS];
        for t in 0..frames {
            for c in 0..CHANNELS {
                out[t * CHANNELS + c] = y[c * padded + t] * std[c] + mean[c];
            }
        }
        Ok(out)
    }
}
