//! The autoencoder's training step composed from the CPU reference ops: loss terms and gradients for
//! given weights, batch and step seeds. The GPU step is tested against it.

use manifold_core::Seed;
use manifold_core::ops::activation::Activation;
use manifold_core::ops::conv1d::Conv1d;
use manifold_core::ops::depool::Depool;
use manifold_core::ops::l1::weight_scale;
use manifold_core::reference::{activation, conv1d, depool, dropout, l1, maxpool, mse};

use crate::autoencoder::AutoencoderConfig;
use crate::train::{DECODER_L1_LAYERS, ENCODER_L1_LAYERS};

/// Parameters or their gradients, by layer.
#[derive(Clone, Debug, PartialEq)]
pub struct Weights {
    pub encoder_weight: Vec<f32>, // (hidden, channels, width)
    pub encoder_bias: Vec<f32>,   // (hidden)
    pub decoder_weight: Vec<f32>, // (channels, hidden, width)
    pub decoder_bias: Vec<f32>,   // (channels)
}

/// Loss terms [reconstruction, encoder L1, decoder L1] and the gradients of their sum.
pub fn step(
    config: AutoencoderConfig,
    weights: &Weights,
    batch: usize,
    frames: usize,
    x: &[f32],         // (batch, channels, frames)
    seeds: [Seed; 3], // input dropout, depool, hidden dropout
) -> ([f32; 3], Weights) {
    let (c, hid, width) = (config.channels, config.hidden, config.width);
    let enc = Conv1d { c_in: c, c_out: hid, width };
    let dec = Conv1d { c_in: hid, c_out: c, width };
    let rate = config.dropout;
    let pool = Depool::Random(seeds[1]);
    let xd = dropout::forward(rate, seeds[0], x);
    let z = conv1d::forward(enc, batch, frames, &xd, &weights.encoder_weight, &weights.encoder_bias);
    let a = activation::forward(Activation::Relu, &z);
    let (h, argmax) = maxpool::forward(&a);
    let u = depool::forward(pool, &h);
    let ud = dropout::forward(rate, seeds[2], &u);
    let y = conv1d::forward(dec, batch, frames, &ud, &weights.decoder_weight, &weights.decoder_bias);

    let enc_scale = weight_scale(config.l1, ENCODER_L1_LAYERS, enc.weight_len());
    let dec_scale = weight_scale(config.l1, DECODER_L1_LAYERS, dec.weight_len());
    let losses = [
        mse::forward(1.0, &y, x),
        l1::forward(enc_scale, &weights.encoder_weight),
        l1::forward(dec_scale, &weights.decoder_weight),
    ];

    let dy = mse::backward(1.0, &y, x);
    let mut decoder_weight = conv1d::backward_weight(dec, batch, frames, &ud, &dy);
    let decoder_bias = conv1d::backward_bias(c, batch, frames, &dy);
    let dud = conv1d::backward_input(dec, batch, frames, &dy, &weights.decoder_weight);
    let du = dropout::backward(rate, seeds[2], &dud);
    let dh = depool::backward(pool, &du);
    let da = maxpool::backward(&dh, &argmax);
    let dz = activation::backward(Activation::Relu, &z, &da);
    let mut encoder_weight = conv1d::backward_weight(enc, batch, frames, &xd, &dz);
    let encoder_bias = conv1d::backward_bias(hid, batch, frames, &dz);
    l1::backward(enc_scale, &weights.encoder_weight, &mut encoder_weight);
    l1::backward(dec_scale, &weights.decoder_weight, &mut decoder_weight);
    (
        losses,
        Weights {
            encoder_weight,
            encoder_bias,
            decoder_weight,
            decoder_bias,
        },
    )
}
