//! The decoder the editor differentiates through: the 2016 CAE's `Depool(spread) → Conv + b`, with
//! the spread depool folded into the convolution.
//!
//! Spreading `h/2` into both frames of a pair and then convolving with a width-K kernel is the same
//! as convolving `h` at half rate with two kernels of width about K/2, one per output phase: output
//! frame `t = 2s + p` reads `x[2s + p + k − pad] = h[s + ⌊(p + k − pad)/2⌋] / 2`, so the taps k that
//! land on the same hidden frame add up. The folded layer maps `hidden → 2 × channels` channels of
//! width `2 pad' + 1` (13 for K = 25) and [`manifold_core::ops::interleave`] weaves the two phases back
//! together. It does half the multiply-adds of the unfolded pair, with the engine's own conv kernel.

use manifold_core::ops::conv1d::Conv1d;
use manifold_core::{Gpu, Part};
use manifold_model::autoencoder::{self, Arch, Autoencoder};

use crate::error::{Error, Result};

/// A linear decoder layer `y = conv(spread(h), weight) + bias` on the host.
#[derive(Clone, Debug, PartialEq)]
pub struct Decoder {
    pub conv: Conv1d,
    /// `(channels, hidden, width)`: c_out = motion channels, c_in = hidden units.
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

impl Decoder {
    /// The decoder of a 2016 CAE, untied or tied (the tied kernel made explicit: the encoder's,
    /// transposed and reversed in time). The 2015 model's decoder is not linear (tanh⁻¹ between its
    /// layers) and is refused.
    pub fn of(gpu: &Gpu, model: &Autoencoder) -> Result<Decoder> {
        let c = model.config;
        let (hidden, channels, width) = (c.hidden, c.channels, c.width);
        let download = |name: &str| model.store.download(gpu, Part::Value, name);
        let weight = match c.arch {
            Arch::Cae2016 => download(autoencoder::DECODER_WEIGHT)?,
            Arch::Cae2016Tied => {
                let enc = download(autoencoder::ENCODER_WEIGHT)?; // (hidden, channels, width)
                let mut w = vec![0.0; enc.len()];
                for o in 0..channels {
                    for i in 0..hidden {
                        for k in 0..width {
                            w[(o * hidden + i) * width + k] = enc[(i * channels + o) * width + (width - 1 - k)];
                        }
                    }
                }
                w
            }
            Arch::Cae2015 => return Err(Error::Unsupported(c.arch.name())),
        };
        let bias = download(autoencoder::DECODER_BIAS)?;
        Ok(Decoder { conv: Conv1d { c_in: hidden, c_out: channels, width }, weight, bias })
    }

    /// The folded layer: `(2 channels, hidden, width')` weights and `2 channels` biases.
    pub fn fold(&self) -> Folded {
        let Conv1d { c_in: hidden, c_out: channels, width } = self.conv;
        let pad = (width / 2) as isize;
        let phase_tap = |p: isize, k: isize| (p + k - pad).div_euclid(2);
        let reach = (0..2).flat_map(|p| (0..width as isize).map(move |k| phase_tap(p, k).abs())).max().unwrap_or(0);
        let folded_width = (2 * reach + 1) as usize;
        let mut weight = vec![0.0f32; 2 * channels * hidden * folded_width];
        for p in 0..2 {
            for o in 0..channels {
                for i in 0..hidden {
                    for k in 0..width {
                        let q = (phase_tap(p as isize, k as isize) + reach) as usize;
                        let w = self.weight[(o * hidden + i) * width + k];
                        weight[((p * channels + o) * hidden + i) * folded_width + q] += 0.5 * w;
                    }
                }
            }
        }
        let bias = [self.bias.as_slice(), self.bias.as_slice()].concat();
        Folded { conv: Conv1d { c_in: hidden, c_out: 2 * channels, width: folded_width }, weight, bias, channels }
    }
}

/// The folded decoder layer; its output is two phase planes of `channels` channels at half rate.
#[derive(Clone, Debug, PartialEq)]
pub struct Folded {
    pub conv: Conv1d,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
    pub channels: usize,
}
