//! The convolutional autoencoders: the 2016 model (Holden, Saito, Komura 2016 §4; spec §1.5), with
//! untied or tied weights, and the 2015 three-layer model (Holden et al. 2015; slides chapter 02).
//!
//! ```text
//! 2016  Φ:  Dropout(0.25) → Conv(73→256, w25) → ReLU → MaxPool(2)               H: (batch, 256, frames/2)
//!       Φ†: Depool(2) → Dropout(0.25) → Conv(256→73, w25)                         untied, linear
//!       Φ† tied: Depool(2) → Dropout(0.25) → Conv(·, W̃_enc) + b_dec               W̃: time-flipped transpose
//! 2015  Φ:  Dropout(0.25) → [Conv(w15) → tanh → MaxPool(2)] × 3, 64/128/256     H: (batch, 256, frames/8)
//!       Φ†: [(Ψ†(tanh⁻¹(Y)) − b_k) ∗ W̃_k] for k = 3, 2, 1                        tied inverse projection
//! ```
//!
//! At inference dropout is off and the depool spreads `x/2` into both frames, so results are
//! deterministic. The 2015 decoder spreads in training too: what follows its depool is not linear
//! (the next layer's atanh), so a random depool's expectation would not be what inference computes.

use manifold_core::ops::activation::Activation;
use manifold_core::ops::adam::Adam;
use manifold_core::ops::conv1d::Conv1d;
use manifold_core::ops::dropout::Dropout;
use manifold_core::ops::l1::weight_scale;
use manifold_core::{Gpu, ParamStore, Part, Result, Seed, Shape, Tensor};

use std::path::Path;

use manifold_motion::layout;

use crate::checkpoint::{Checkpoint, CheckpointError, Named};
use crate::net::{self, Layer, Objective, Store, Stores, Task, TrainGraph};
use crate::network::{self, Network};

/// Which autoencoder.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Default)]
pub enum Arch {
    /// The 2016 model, untied: 934,729 parameters at the released shape.
    #[default]
    Cae2016,
    /// The 2016 model with the decoder's weight the encoder's, time-flipped and transposed.
    Cae2016Tied,
    /// The 2015 model: three tanh layers and the tied inverse projection.
    Cae2015,
}

impl Arch {
    pub const ALL: [Arch; 3] = [Arch::Cae2016, Arch::Cae2016Tied, Arch::Cae2015];
    /// The names checkpoints record, in [`Arch::ALL`]'s order.
    pub const NAMES: [&'static str; 3] = ["cae2016", "cae2016-tied", "cae2015"];

    /// The name checkpoints record.
    pub fn name(self) -> &'static str {
        Arch::NAMES[self as usize]
    }

    pub fn parse(name: &str) -> Option<Arch> {
        Arch::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// Sizes and regularisation. The defaults are the released 2016 model's; [`AutoencoderConfig::cae2015`]
/// gives the 2015 one.
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct AutoencoderConfig {
    pub arch: Arch,
    pub channels: usize,
    /// Hidden units of the last (or only) layer; the 2015 model's first two have a quarter and a half.
    pub hidden: usize,
    pub width: usize,
    pub dropout: f32,
    /// The input dropout never drops the root-motion channels (vx, vz, ω), so the network is
    /// always shown the root's own motion rather than left to guess it from the pose.
    pub spare_root_motion: bool,
    /// The input dropout's rate, the denoising corruption, where it is not `dropout`'s (the
    /// original drops 0.25 before every convolution; `train cae --input-dropout`).
    pub input_rate: Option<f32>,
    /// 2016: the original's per-layer L1 factor on mean |W| (spec §1.6). 2015: α on the mean |H| of
    /// the hidden units of the corrupted input. 0 turns the penalty off.
    pub l1: f32,
}

impl Default for AutoencoderConfig {
    fn default() -> Self {
        AutoencoderConfig {
            arch: Arch::Cae2016,
            channels: 73,
            hidden: 256,
            width: 25,
            dropout: 0.25,
            spare_root_motion: false,
            input_rate: None,
            l1: 0.01,
        }
    }
}

impl AutoencoderConfig {
    /// The 2015 model: filters 64, 128, 256 of width 15 (slides Fig. 2), α = 0.01.
    pub fn cae2015() -> Self {
        AutoencoderConfig { arch: Arch::Cae2015, width: 15, ..AutoencoderConfig::default() }
    }

    /// The default configuration of `arch`.
    pub fn of(arch: Arch) -> Self {
        match arch {
            Arch::Cae2015 => AutoencoderConfig::cae2015(),
            arch => AutoencoderConfig { arch, ..AutoencoderConfig::default() },
        }
    }

    /// The dropout on the input, before the first convolution.
    pub fn input_dropout(&self) -> Dropout {
        let dropout = Dropout::new(self.input_rate.unwrap_or(self.dropout));
        if self.spare_root_motion { dropout.sparing(layout::ROOT_MOTION) } else { dropout }
    }

    /// Window lengths must be a multiple of this (one halving per pooling layer).
    pub fn frame_multiple(&self) -> usize {
        match self.arch {
            Arch::Cae2015 => 8,
            _ => 2,
        }
    }
}

pub const ENCODER_WEIGHT: &str = "encoder.weight";
pub const ENCODER_BIAS: &str = "encoder.bias";
pub const DECODER_WEIGHT: &str = "decoder.weight";
pub const DECODER_BIAS: &str = "decoder.bias";

/// The checkpoint metadata naming the channels the input dropout spares, and its two values.
pub const SPARED_KEY: &str = "input_dropout_spares";
pub const SPARED_NONE: &str = "none";
pub const SPARED_ROOT_MOTION: &str = "root_motion";
/// The checkpoint metadata with the input dropout's rate, where it is not the hidden layers'.
pub const INPUT_RATE_KEY: &str = "input_dropout_rate";

/// Layer-list nesting that divides each layer's L1 term in the original (spec §1.6).
pub const ENCODER_L1_LAYERS: f32 = 10.0;
pub const DECODER_L1_LAYERS: f32 = 8.0;

/// The seeds of step `t`: input dropout, depool, hidden dropout (the 2016 model's random layers).
pub fn step_seeds(seed: Seed, t: u64) -> [Seed; 3] {
    [net::step_seed(seed, t, 0), net::step_seed(seed, t, 1), net::step_seed(seed, t, 2)]
}

/// The layers and their parameters in one flat store.
pub struct Autoencoder {
    pub config: AutoencoderConfig,
    pub encoder: Vec<Layer>,
    pub decoder: Vec<Layer>,
    pub store: ParamStore,
}

fn layers(config: AutoencoderConfig) -> (Vec<Layer>, Vec<Layer>) {
    let AutoencoderConfig { channels, hidden, width, dropout, .. } = config;
    let (input, dropout) = (Layer::Dropout(config.input_dropout()), Dropout::new(dropout));
    let own = Store::Own;
    match config.arch {
        Arch::Cae2016 | Arch::Cae2016Tied => {
            let enc = Conv1d { c_in: channels, c_out: hidden, width };
            let encoder = vec![input, Layer::conv(enc, "encoder", own), Layer::Act(Activation::Relu), Layer::Pool];
            let last = if config.arch == Arch::Cae2016 {
                vec![Layer::conv(Conv1d { c_in: hidden, c_out: channels, width }, "decoder", own)]
            } else {
                vec![
                    Layer::TiedConv { conv: enc, weight: ENCODER_WEIGHT.into(), store: own },
                    Layer::Bias { name: DECODER_BIAS.into(), channels, scale: 1.0, store: own },
                ]
            };
            let decoder = [vec![Layer::Depool, Layer::Dropout(dropout)], last].concat();
            (encoder, decoder)
        }
        Arch::Cae2015 => {
            let sizes = [channels, hidden / 4, hidden / 2, hidden];
            let mut encoder = vec![input];
            let mut decoder = Vec::new();
            for k in 0..3 {
                let conv = Conv1d { c_in: sizes[k], c_out: sizes[k + 1], width };
                let name = format!("layer{}", k + 1);
                encoder.extend([Layer::conv(conv, &name, own), Layer::Act(Activation::Tanh), Layer::Pool]);
                let inverse = [
                    Layer::Act(Activation::Atanh),
                    Layer::Spread,
                    Layer::Bias { name: format!("{name}.bias"), channels: conv.c_out, scale: -1.0, store: own },
                    Layer::TiedConv { conv, weight: format!("{name}.weight"), store: own },
                ];
                decoder.splice(0..0, inverse);
            }
            (encoder, decoder)
        }
    }
}

impl Autoencoder {
    /// A fresh model: Glorot-uniform weights from `seed`, zero biases.
    pub fn new(gpu: &Gpu, config: AutoencoderConfig, seed: Seed) -> Result<Self> {
        let (encoder, decoder) = layers(config);
        let all = [encoder.as_slice(), decoder.as_slice()].concat();
        let store = net::store_for(gpu, &all)?;
        crate::init::initialise(gpu, &store, &all, seed)?;
        Ok(Autoencoder { config, encoder, decoder, store })
    }

    /// The training path: encoder then decoder.
    pub fn layers(&self) -> Vec<Layer> {
        [self.encoder.as_slice(), self.decoder.as_slice()].concat()
    }

    /// The loss beside the reconstruction MSE: the 2016 weight penalty or the 2015 sparsity.
    pub fn objective(&self, shape: Shape) -> Objective {
        let c = self.config;
        let len = |name: &str| self.store.slot(name).map_or(1, |s| s.len);
        match c.arch {
            Arch::Cae2016 => Objective {
                weight_l1: vec![
                    (ENCODER_WEIGHT.into(), weight_scale(c.l1, ENCODER_L1_LAYERS, len(ENCODER_WEIGHT))),
                    (DECODER_WEIGHT.into(), weight_scale(c.l1, DECODER_L1_LAYERS, len(DECODER_WEIGHT))),
                ],
                ..Objective::default()
            },
            Arch::Cae2016Tied => Objective {
                weight_l1: vec![(ENCODER_WEIGHT.into(), weight_scale(c.l1, ENCODER_L1_LAYERS, len(ENCODER_WEIGHT)))],
                ..Objective::default()
            },
            Arch::Cae2015 => {
                let hidden = shape.batch * c.hidden * shape.frames / 8;
                let activation_l1 = Some((self.encoder.len() - 1, c.l1 / hidden as f32));
                Objective { activation_l1, ..Objective::default() }
            }
        }
    }

    /// One reusable training step for batches of `shape`, trained to reproduce its input.
    pub fn train_step(&self, gpu: &Gpu, shape: Shape, adam: Adam, seed: Seed) -> Result<TrainGraph> {
        let (layers, objective) = (self.layers(), self.objective(shape));
        let task = Task { layers: &layers, stores: Stores::own(&self.store), target: None, objective: &objective };
        TrainGraph::new(gpu, task, shape, adam, seed)
    }

    /// Φ(x) at inference: x `(batch, channels, frames)` to H.
    pub fn encode(&self, gpu: &Gpu, x: &Tensor) -> Result<Tensor> {
        net::infer(gpu, &self.encoder, Stores::own(&self.store), x)
    }

    /// Φ†(H) at inference, back to `(batch, channels, frames)`.
    pub fn decode(&self, gpu: &Gpu, h: &Tensor) -> Result<Tensor> {
        net::infer(gpu, &self.decoder, Stores::own(&self.store), h)
    }

    /// Φ†(Φ(x)).
    pub fn reconstruct(&self, gpu: &Gpu, x: &Tensor) -> Result<Tensor> {
        self.decode(gpu, &self.encode(gpu, x)?)
    }

    /// The parameters with their shapes and values, for a checkpoint.
    pub fn named_parameters(&self, gpu: &Gpu, part: Part) -> Result<Vec<Named>> {
        net::parameters(&self.layers())
            .into_iter()
            .map(|(name, shape)| Ok(Named { data: self.store.download(gpu, part, &name)?, name, shape }))
            .collect()
    }

    /// Number of trainable parameters (934,729 for the released shape).
    pub fn parameter_count(&self) -> usize {
        self.store.parameter_count()
    }
}

impl Network for Autoencoder {
    type Config = AutoencoderConfig;
    const ARCHS: &'static [&'static str] = &Arch::NAMES;
    const WHAT: &'static str = "an autoencoder";
    const TRAINED_BY: &'static str = "train cae";

    fn fresh(gpu: &Gpu, config: AutoencoderConfig, seed: Seed) -> Result<Self, crate::Error> {
        Ok(Autoencoder::new(gpu, config, seed)?)
    }

    /// Sizes from the first kernel's shape: hidden units, channels and width.
    fn restore(gpu: &Gpu, checkpoint: &Checkpoint, path: &Path) -> Result<Self, crate::Error> {
        let arch = Arch::parse(&checkpoint.arch).ok_or_else(|| CheckpointError {
            path: path.into(),
            problem: format!("architecture `{}` is not an autoencoder", checkpoint.arch),
        })?;
        let first = if arch == Arch::Cae2015 { "layer1.weight" } else { ENCODER_WEIGHT };
        let shape = network::kernel_shape(checkpoint, path, first)?;
        let hidden = if arch == Arch::Cae2015 { shape[0] * 4 } else { shape[0] };
        let spare_root_motion = match checkpoint.meta.get(SPARED_KEY).map(String::as_str) {
            None | Some(SPARED_NONE) => false,
            Some(SPARED_ROOT_MOTION) => true,
            Some(other) => {
                let problem = format!(
                    "`{SPARED_KEY}` is `{}`; this version knows `{SPARED_NONE}` and `{SPARED_ROOT_MOTION}`",
                    other.escape_debug()
                );
                return Err(CheckpointError { path: path.into(), problem }.into());
            }
        };
        let input_rate = match checkpoint.meta.get(INPUT_RATE_KEY) {
            None => None,
            Some(text) => match text.parse::<f32>() {
                Ok(rate) if (0.0..1.0).contains(&rate) => Some(rate),
                _ => {
                    let problem = format!("`{INPUT_RATE_KEY}` is `{}`, not a rate in [0, 1)", text.escape_debug());
                    return Err(CheckpointError { path: path.into(), problem }.into());
                }
            },
        };
        let config = AutoencoderConfig {
            hidden,
            channels: shape[1],
            width: shape[2],
            spare_root_motion,
            input_rate,
            ..AutoencoderConfig::of(arch)
        };
        let model = Autoencoder::new(gpu, config, Seed(0))?;
        network::load_parameters(gpu, &model.store, checkpoint, path)?;
        Ok(model)
    }

    fn arch(&self) -> &'static str {
        self.config.arch.name()
    }

    fn title(&self) -> String {
        let name = match self.config.arch {
            Arch::Cae2016 => "2016 CAE",
            Arch::Cae2016Tied => "2016 CAE, tied",
            Arch::Cae2015 => "2015 CAE",
        };
        format!("{name}: reconstruction MSE (normalised)")
    }

    /// The 2015 model's stacked tanh and atanh diverge at 1e-3 and train at 1e-4.
    fn default_lr(&self) -> f32 {
        if self.config.arch == Arch::Cae2015 { 1e-4 } else { 1e-3 }
    }

    fn layers(&self) -> Vec<Layer> {
        Autoencoder::layers(self)
    }

    fn store(&self) -> &ParamStore {
        &self.store
    }

    fn objective(&self, shape: Shape) -> Objective {
        Autoencoder::objective(self, shape)
    }

    fn inputs(&self) -> std::ops::Range<usize> {
        0..self.config.channels
    }

    fn frame_multiple(&self) -> usize {
        self.config.frame_multiple()
    }

    fn metadata(&self) -> Vec<(String, String)> {
        let spared = if self.config.spare_root_motion { SPARED_ROOT_MOTION } else { SPARED_NONE };
        let mut meta = vec![(SPARED_KEY.into(), spared.into())];
        if let Some(rate) = self.config.input_rate {
            meta.push((INPUT_RATE_KEY.into(), rate.to_string()));
        }
        meta
    }
}
