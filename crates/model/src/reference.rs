//! The autoencoder's training step composed from the CPU reference ops: loss terms and gradients for
//! given weights, batch and step seeds. The GPU step is tested against it.

use manifold_core::ops::activation::Activation;
use manifold_core::ops::conv1d::Conv1d;
use manifold_core::ops::depool::Depool;
use manifold_core::ops::dropout::Dropout;
use manifold_core::ops::l1::weight_scale;
use manifold_core::reference::{activation, conv1d, depool, dropout, l1, maxpool, mse};
use manifold_core::{Seed, Shape};

use crate::autoencoder::{AutoencoderConfig, DECODER_L1_LAYERS, ENCODER_L1_LAYERS};

/// Parameters or their gradients, by layer.
#[derive(Clone, Debug, PartialEq)]
pub struct Weights {
    pub encoder_weight: Vec<f32>, // (hidden, channels, width)
    pub encoder_bias: Vec<f32>,   // (hidden)
    pub decoder_weight: Vec<f32>, // (channels, hidden, width)
    pub decoder_bias: Vec<f32>,   // (channels)
}

/// Everything the forward pass keeps for the backward pass.
pub struct Forward {
    pub dropped: Vec<f32>, // (batch, channels, frames)
    pub z: Vec<f32>,       // (batch, hidden, frames), before the ReLU
    pub argmax: Vec<u32>,  // (batch, hidden, frames/2)
    pub ud: Vec<f32>,      // (batch, hidden, frames), depooled and dropped
    pub y: Vec<f32>,       // (batch, channels, frames)
}

fn layers(config: AutoencoderConfig) -> (Conv1d, Conv1d) {
    let (c, hid, width) = (config.channels, config.hidden, config.width);
    (Conv1d { c_in: c, c_out: hid, width }, Conv1d { c_in: hid, c_out: c, width })
}

/// The training-mode forward pass: dropout (sparing the channels the config spares), conv, ReLU, max-pool, random depool, dropout, conv.
pub fn forward(
    config: AutoencoderConfig,
    weights: &Weights,
    batch: usize,
    frames: usize,
    x: &[f32],        // (batch, channels, frames)
    seeds: [Seed; 3], // input dropout, depool, hidden dropout
) -> Forward {
    let (enc, dec) = layers(config);
    let (hidden, hidden_shape) = (Dropout::new(config.dropout), Shape::new(batch, config.hidden, frames));
    let dropped = dropout::forward(&config.input_dropout(), seeds[0], Shape::new(batch, config.channels, frames), x);
    let z = conv1d::forward(enc, batch, frames, &dropped, &weights.encoder_weight, &weights.encoder_bias);
    let (h, argmax) = maxpool::forward(&activation::forward(Activation::Relu, &z));
    let ud = dropout::forward(&hidden, seeds[2], hidden_shape, &depool::forward(Depool::Random(seeds[1]), &h));
    let y = conv1d::forward(dec, batch, frames, &ud, &weights.decoder_weight, &weights.decoder_bias);
    Forward { dropped, z, argmax, ud, y }
}

/// Loss terms [reconstruction, encoder L1, decoder L1] and the gradients of their sum.
pub fn step(
    config: AutoencoderConfig,
    weights: &Weights,
    batch: usize,
    frames: usize,
    x: &[f32],        // (batch, channels, frames)
    seeds: [Seed; 3], // input dropout, depool, hidden dropout
) -> ([f32; 3], Weights) {
    let (enc, dec) = layers(config);
    let Forward { dropped, z, argmax, ud, y } = forward(config, weights, batch, frames, x, seeds);
    let enc_scale = weight_scale(config.l1, ENCODER_L1_LAYERS, enc.weight_len());
    let dec_scale = weight_scale(config.l1, DECODER_L1_LAYERS, dec.weight_len());
    let losses = [
        mse::forward(1.0, &y, x),
        l1::forward(enc_scale, &weights.encoder_weight),
        l1::forward(dec_scale, &weights.decoder_weight),
    ];

    let (hidden, hidden_shape) = (Dropout::new(config.dropout), Shape::new(batch, config.hidden, frames));
    let dy = mse::backward(1.0, &y, x);
    let mut decoder_weight = conv1d::backward_weight(dec, batch, frames, &ud, &dy);
    let decoder_bias = conv1d::backward_bias(dec.c_out, batch, frames, &dy);
    let dud = conv1d::backward_input(dec, batch, frames, &dy, &weights.decoder_weight);
    let dh = depool::backward(Depool::Random(seeds[1]), &dropout::backward(&hidden, seeds[2], hidden_shape, &dud));
    let dz = activation::backward(Activation::Relu, &z, &maxpool::backward(&dh, &argmax));
    let mut encoder_weight = conv1d::backward_weight(enc, batch, frames, &dropped, &dz);
    let encoder_bias = conv1d::backward_bias(enc.c_out, batch, frames, &dz);
    l1::backward(enc_scale, &weights.encoder_weight, &mut encoder_weight);
    l1::backward(dec_scale, &weights.decoder_weight, &mut decoder_weight);
    (losses, Weights { encoder_weight, encoder_bias, decoder_weight, decoder_bias })
}
