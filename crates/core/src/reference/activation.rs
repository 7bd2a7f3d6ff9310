//! `relu(x) = max(x, 0)`, `tanh(x)`, `atanh(clamp(x, ±ATANH_LIMIT))`, and `dx = dy * f'(x)`.

use crate::ops::activation::{ATANH_LIMIT, Activation};

pub fn forward(
    kind: Activation,
    x: &[f32], // any shape
) -> Vec<f32> {
    x.iter()
        .map(|&v| match kind {
            Activation::Relu => v.max(0.0),
            Activation::Tanh => v.tanh(),
            Activation::Atanh => v.clamp(-ATANH_LIMIT, ATANH_LIMIT).atanh(),
        })
        .collect()
}

pub fn backward(
    kind: Activation,
    x: &[f32],  // forward input
    dy: &[f32], // same shape
) -> Vec<f32> {
    x.iter()
        .zip(dy)
        .map(|(&v, &g)| match kind {
            Activation::Relu => {
                if v > 0.0 {
                    g
                } else {
                    0.0
                }
            }
            Activation::Tanh => g * (1.0 - v.tanh() * v.tanh()),
            Activation::Atanh => {
                if v.abs() < ATANH_LIMIT {
                    g / (1.0 - v * v)
                } else {
                    0.0
                }
            }
        })
        .collect()
}
