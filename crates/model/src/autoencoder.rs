//! The 2016 convolutional autoencoder (Holden, Saito, Komura 2016 §4; spec §1.5):
//!
//! ```text
//! encoder Φ:  Dropout(0.25) → Conv(73→256, w25) → ReLU → MaxPool(2)           H: (batch, 256, frames/2)
//! decoder Φ†: Depool(2) → Dropout(0.25) → Conv(256→73, w25)                   linear output
//! ```
//!
//! Weights are untied. At inference dropout is off and the depool spreads `x/2` into both frames.

use manifold_core::ops::activation::{self, Activation};
use manifold_core::ops::conv1d::{self, Conv1d};
use manifold_core::ops::depool::{self, Depool};
use manifold_core::ops::maxpool;
use manifold_core::{Gpu, Indices, ParamStore, Part, Result, Seed, Shape, Tensor};

use std::path::Path;

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::init::glorot_uniform;

/// Sizes and regularisation; the defaults are the released model's.
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct AutoencoderConfig {
    pub channels: usize,
    pub hidden: usize,
    pub width: usize,
    pub dropout: f32,
    /// The original's per-layer L1 factor on mean |W| (spec §1.6); 0 turns the penalty off.
    pub l1: f32,
}

impl Default for AutoencoderConfig {
    fn default() -> Self {
        AutoencoderConfig { channels: 73, hidden: 256, width: 25, dropout: 0.25, l1: 0.01 }
    }
}

pub const ENCODER_WEIGHT: &str = "encoder.weight";
pub const ENCODER_BIAS: &str = "encoder.bias";
pub const DECODER_WEIGHT: &str = "decoder.weight";
pub const DECODER_BIAS: &str = "decoder.bias";

/// The layers and their parameters in one flat store.
pub struct Autoencoder {
    pub config: AutoencoderConfig,
    pub encoder: Conv1d,
    pub decoder: Conv1d,
    pub store: ParamStore,
}

impl Autoencoder {
    /// A fresh model: Glorot-uniform weights from `seed`, zero biases.
    pub fn new(gpu: &Gpu, config: AutoencoderConfig, seed: Seed) -> Result<Self> {
        let encoder = Conv1d { c_in: config.channels, c_out: config.hidden, width: config.width };
        let decoder = Conv1d { c_in: config.hidden, c_out: config.channels, width: config.width };
        let store = ParamStore::new(
            gpu,
            &[
                (ENCODER_WEIGHT, encoder.weight_len()),
                (ENCODER_BIAS, encoder.c_out),
                (DECODER_WEIGHT, decoder.weight_len()),
                (DECODER_BIAS, decoder.c_out),
            ],
        )?;
        store.upload(gpu, Part::Value, ENCODER_WEIGHT, &glorot_uniform(encoder, seed.derive(0)))?;
        store.upload(gpu, Part::Value, DECODER_WEIGHT, &glorot_uniform(decoder, seed.derive(1)))?;
        Ok(Autoencoder { config, encoder, decoder, store })
    }

    /// Φ(x) at inference: x `(batch, channels, frames)` to H `(batch, hidden, frames/2)`.
    pub fn encode(&self, gpu: &Gpu, x: &Tensor) -> Result<Tensor> {
        let wide = x.shape().with_channels(self.config.hidden);
        let hidden = wide.with_frames(wide.frames / 2);
        let (z, a) = (Tensor::zeros(gpu, wide)?, Tensor::zeros(gpu, wide)?);
        let h = Tensor::zeros(gpu, hidden)?;
        let argmax = Indices::zeros(gpu, hidden.len())?;
        let weight = self.store.view(Part::Value, ENCODER_WEIGHT)?;
        let bias = self.store.view(Part::Value, ENCODER_BIAS)?;
        let conv = conv1d::forward(gpu, self.encoder, x, weight, bias, &z)?;
        let relu = activation::forward(gpu, Activation::Relu, &z, &a)?;
        let pool = maxpool::forward(gpu, &a, &h, &argmax)?;
        gpu.run(conv.iter().chain([&relu, &pool]))?;
        Ok(h)
    }

    /// Φ†(H) at inference: H `(batch, hidden, frames/2)` to `(batch, channels, frames)`.
    pub fn decode(&self, gpu: &Gpu, h: &Tensor) -> Result<Tensor> {
        let s = h.shape();
        let wide = Shape::new(s.batch, s.channels, s.frames * 2);
        let u = Tensor::zeros(gpu, wide)?;
        let y = Tensor::zeros(gpu, wide.with_channels(self.config.channels))?;
        let weight = self.store.view(Part::Value, DECODER_WEIGHT)?;
        let bias = self.store.view(Part::Value, DECODER_BIAS)?;
        let depool = depool::forward(gpu, Depool::Spread, h, &u)?;
        let conv = conv1d::forward(gpu, self.decoder, &u, weight, bias, &y)?;
        gpu.run([&depool].into_iter().chain(&conv))?;
        Ok(y)
    }

    /// Φ†(Φ(x)).
    pub fn reconstruct(&self, gpu: &Gpu, x: &Tensor) -> Result<Tensor> {
        self.decode(gpu, &self.encode(gpu, x)?)
    }

    /// A model with a checkpoint's weights. The checkpoint must be a `cae2016` of the default shape.
    pub fn from_checkpoint(gpu: &Gpu, checkpoint: &Checkpoint, path: &Path) -> Result<Self, crate::Error> {
        let fail = |problem: String| CheckpointError { path: path.into(), problem };
        if checkpoint.arch != "cae2016" {
            return Err(
                fail(format!("architecture `{}` is not the 2016 autoencoder (cae2016)", checkpoint.arch)).into()
            );
        }
        let model = Autoencoder::new(gpu, AutoencoderConfig::default(), Seed(0))?;
        for slot in model.store.slots() {
            let p = checkpoint.param(&slot.name).ok_or_else(|| fail(format!("no parameter `{}`", slot.name)))?;
            if p.data.len() != slot.len {
                return Err(
                    fail(format!("`{}` has {} values, the model needs {}", slot.name, p.data.len(), slot.len)).into()
                );
            }
            model.store.upload(gpu, Part::Value, &slot.name, &p.data)?;
        }
        Ok(model)
    }

    /// Number of trainable parameters (934,729 for the released shape).
    pub fn parameter_count(&self) -> usize {
        self.store.parameter_count()
    }
}
