//! The editor's cost and its gradient with respect to H composed from the engine's CPU references,
//! through the unfolded decoder (spread depool, then the conv): the specification the folded GPU
//! graph is held to; and the encoder a decoded style is measured through.

use manifold_core::ops::activation::Activation;
use manifold_core::ops::depool::Depool;
use manifold_core::ops::gram::GramScale;
use manifold_core::reference as r;
use manifold_core::{Shape, ops::pin};
use manifold_motion::layout::{self, CHANNELS};

use crate::cost::{self, Cost, TRAJECTORY_SCALE, Term};
use crate::decoder::Decoder;
use crate::encoder::Encoder;

/// V(H) `(1, CHANNELS, frames)`, channel-major.
pub fn decode(decoder: &Decoder, mean: &[f32], std: &[f32], h: &[f32], frames: usize) -> Vec<f32> {
    let up = r::depool::forward(Depool::Spread, h);
    let y = r::conv1d::forward(decoder.conv, 1, frames, &up, &decoder.weight, &decoder.bias);
    y.iter().enumerate().map(|(i, &v)| v * std[i / frames] + mean[i / frames]).collect()
}

/// Φ(V) `(hidden, frames / 2)` of V `(1, CHANNELS, frames)`, channel-major.
pub fn encode(encoder: &Encoder, mean: &[f32], std: &[f32], v: &[f32], frames: usize) -> Vec<f32> {
    encode_layers(encoder, mean, std, v, frames).1
}

/// The conv's output, the pooled hidden units and the pool's switches.
fn encode_layers(
    encoder: &Encoder,
    mean: &[f32],
    std: &[f32],
    v: &[f32],
    frames: usize,
) -> (Vec<f32>, Vec<f32>, Vec<u32>) {
    let x: Vec<f32> = v.iter().enumerate().map(|(i, &v)| (v - mean[i / frames]) / std[i / frames]).collect();
    let a = r::conv1d::forward(encoder.conv, 1, frames, &x, &encoder.weight, &encoder.bias);
    let (p, argmax) = r::maxpool::forward(&r::activation::forward(Activation::Relu, &a));
    (a, p, argmax)
}

/// Each term's weighted value, and dCost/dH, at `h` `(hidden, frames / 2)`.
pub fn cost(
    decoder: &Decoder,
    mean: &[f32],
    std: &[f32],
    h: &[f32],
    frames: usize,
    cost: &Cost,
) -> (Vec<f32>, Vec<f32>) {
    let v = decode(decoder, mean, std, h, frames);
    let shape = Shape::new(1, CHANNELS, frames);
    let mut dv = vec![0.0f32; v.len()];
    let mut dh = vec![0.0f32; h.len()];
    let values = (cost.terms.iter())
        .map(|(w, term)| match term {
            Term::Trajectory { target } => {
                let (range, scale) = (layout::ROOT_MOTION, w * TRAJECTORY_SCALE);
                add(&mut dv, &r::channel_mse::backward(shape, &v, range.clone(), target, scale));
                r::channel_mse::forward(shape, &v, range, target, scale)
            }
            Term::Known { target, weights } => {
                let (all, scale) = (0..CHANNELS, w * TRAJECTORY_SCALE);
                add(&mut dv, &r::channel_mse::backward_weighted(shape, &v, all.clone(), target, weights, scale));
                r::channel_mse::forward_weighted(shape, &v, all, target, weights, scale)
            }
            Term::FootSliding { contacts } => {
                add(&mut dv, &r::foot_sliding::backward(cost::feet(), shape, &v, contacts, *w));
                r::foot_sliding::forward(cost::feet(), shape, &v, contacts, *w)
            }
            Term::BoneLengths { lengths } => {
                let bones = cost::bones(lengths);
                add(&mut dv, &r::bone_length::backward(&bones, shape, &v, *w));
                r::bone_length::forward(&bones, shape, &v, *w)
            }
            Term::Pins(list) => pins(list, *w, shape, &v, &mut dv),
            Term::Content { hidden } => {
                let hs = Shape::new(1, decoder.conv.c_in, frames / 2);
                add(&mut dh, &r::channel_mse::backward(hs, h, 0..hs.channels, hidden, *w));
                r::channel_mse::forward(hs, h, 0..hs.channels, hidden, *w)
            }
            Term::Style { gram, scale } => style(gram, *scale, *w, (decoder.conv.c_in, frames / 2), h, &mut dh),
            Term::DecodedStyle { gram, scale, encoder } => {
                decoded_style(gram, *scale, *w, encoder, (mean, std), &v, &mut dv)
            }
        })
        .collect();
    let dy: Vec<f32> = dv.iter().enumerate().map(|(i, &g)| g * std[i / frames]).collect();
    let dup = r::conv1d::backward_input(decoder.conv, 1, frames, &dy, &decoder.weight);
    add(&mut dh, &r::depool::backward(Depool::Spread, &dup));
    (values, dh)
}

fn add(sum: &mut [f32], more: &[f32]) {
    sum.iter_mut().zip(more).for_each(|(a, b)| *a += b);
}

/// The pins' value at weight `w`; their gradient, direct and through the root's path, added to `dv`.
fn pins(list: &[pin::Pin], w: f32, shape: Shape, v: &[f32], dv: &mut [f32]) -> f32 {
    let pins: Vec<_> = list.iter().map(|p| pin::Pin { weight: p.weight * w, ..*p }).collect();
    let path = r::root_path::forward(cost::root(), shape, v);
    let value = r::pin::forward(&pins, shape, v, &path);
    let (direct, dpath) = r::pin::backward(&pins, shape, v, &path);
    add(dv, &direct);
    add(dv, &r::root_path::backward(cost::root(), shape, v, &dpath));
    value
}

/// `w · mse(G(H), gram)` of H `(c, half)`; its gradient added to `dh`.
fn style(gram: &[f32], scale: GramScale, w: f32, (c, half): (usize, usize), h: &[f32], dh: &mut [f32]) -> f32 {
    let g = r::gram::forward(scale, 1, c, half, h);
    let gs = Shape::new(1, c, c);
    let value = r::channel_mse::forward(gs, &g, 0..c, gram, w);
    let dg = r::channel_mse::backward(gs, &g, 0..c, gram, w);
    add(dh, &r::gram::backward(scale, 1, c, half, h, &dg));
    value
}

/// `w · mse(G(Φ(V)), gram)`, Φ the encoder on V normalised by `(mean, std)`; its gradient back
/// through the encoder added to `dv`.
fn decoded_style(
    gram: &[f32],
    scale: GramScale,
    w: f32,
    encoder: &Encoder,
    (mean, std): (&[f32], &[f32]),
    v: &[f32],
    dv: &mut [f32],
) -> f32 {
    let frames = v.len() / CHANNELS;
    let (c, half) = (encoder.conv.c_out, frames / 2);
    let (a, p, argmax) = encode_layers(encoder, mean, std, v, frames);
    let g = r::gram::forward(scale, 1, c, half, &p);
    let gs = Shape::new(1, c, c);
    let value = r::channel_mse::forward(gs, &g, 0..c, gram, w);
    let dg = r::channel_mse::backward(gs, &g, 0..c, gram, w);
    let dr = r::maxpool::backward(&r::gram::backward(scale, 1, c, half, &p, &dg), &argmax);
    let da = r::activation::backward(Activation::Relu, &a, &dr);
    let dx = r::conv1d::backward_input(encoder.conv, 1, frames, &da, &encoder.weight);
    let dv_x: Vec<f32> = dx.iter().enumerate().map(|(i, &g)| g / std[i / frames]).collect();
    add(dv, &dv_x);
    value
}
