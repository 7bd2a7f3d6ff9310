//! Inverted dropout: element `i` is kept when `uniform(i, seed) >= rate`, then scaled by `1/(1-rate)`.

use crate::rng::{Seed, uniform};

fn keep_scale(i: usize, rate: f32, seed: Seed) -> f32 {
    if uniform(i as u32, seed) >= rate { 1.0 / (1.0 - rate) } else { 0.0 }
}

pub fn forward(
    rate: f32,
    seed: Seed,
    x: &[f32], // any shape
) -> Vec<f32> {
    x.iter().enumerate().map(|(i, &v)| v * keep_scale(i, rate, seed)).collect()
}

pub fn backward(
    rate: f32,
    seed: Seed,
    dy: &[f32], // same shape as the forward input
) -> Vec<f32> {
    forward(rate, seed, dy)
}
