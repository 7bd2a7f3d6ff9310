//! The encoder the style term can measure through: the 2016 CAE's `Conv + b → ReLU → MaxPool`, on
//! the normalised motion, so that an edit can ask for a style of the motion it writes, Φ(V(H)),
//! rather than of the hidden units it moves.

use manifold_core::Gpu;
use manifold_core::Part;
use manifold_core::ops::conv1d::Conv1d;
use manifold_model::autoencoder::{self, Arch, Autoencoder};

use crate::error::{Error, Result};

/// A 2016 CAE's encoder layer on the host: `Φ(x) = pool(relu(conv(x, weight) + bias))`.
#[derive(Clone, Debug, PartialEq)]
pub struct Encoder {
    pub conv: Conv1d,
    /// `(hidden, channels, width)`: c_out = hidden units, c_in = motion channels.
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

impl Encoder {
    /// The encoder of a 2016 CAE, tied or untied. The 2015 model's three layers are refused.
    pub fn of(gpu: &Gpu, model: &Autoencoder) -> Result<Encoder> {
        let c = model.config;
        if c.arch == Arch::Cae2015 {
            return Err(Error::Unsupported(c.arch.name()));
        }
        let download = |name: &str| model.store.download(gpu, Part::Value, name);
        Ok(Encoder {
            conv: Conv1d { c_in: c.channels, c_out: c.hidden, width: c.width },
            weight: download(autoencoder::ENCODER_WEIGHT)?,
            bias: download(autoencoder::ENCODER_BIAS)?,
        })
    }

    /// The kernel that maps a gradient with respect to the encoder's input x = (V − mean) / std back
    /// to V: each input channel's taps divided by its std.
    pub fn unnormalised(&self, std: &[f32]) -> Vec<f32> {
        let Conv1d { c_in, width, .. } = self.conv;
        self.weight.iter().enumerate().map(|(n, w)| w / std[(n / width) % c_in]).collect()
    }
}
