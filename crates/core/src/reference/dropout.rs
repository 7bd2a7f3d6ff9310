//! Inverted dropout: element `i` is kept when `uniform(i, seed) >= rate`, then scaled by `1/(1-rate)`;
//! a spared channel passes unchanged.

use crate::ops::dropout::Dropout;
use crate::rng::{Seed, uniform};
use crate::tensor::Shape;

pub fn forward(
    dropout: &Dropout,
    seed: Seed,
    shape: Shape, // of x, (batch, channels, frames)
    x: &[f32],
) -> Vec<f32> {
    let factor = |i: usize| dropout.factor(i, shape.channels, shape.frames, || uniform(i as u32, seed));
    x.iter().enumerate().map(|(i, &v)| v * factor(i)).collect()
}

pub fn backward(
    dropout: &Dropout,
    seed: Seed,
    shape: Shape, // of dy, the same as the forward input's
    dy: &[f32],
) -> Vec<f32> {
    forward(dropout, seed, shape, dy)
}
