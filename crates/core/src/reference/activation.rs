//! `relu(x) = max(x, 0)`, `tanh(x)`, `atanh(x)`, and `dx = dy * f'(x)`.

use crate::ops::activation::Activation;

pub fn forward(
    kind: Activation,
    x: &[f32], // any shape
) -> Vec<f32> {
    x.iter()
        .map(|&v| match kind {
            Activation::Relu => v.max(0.0),
            Activation::Tanh => v.tanh(),
            Activation::Atanh => v.atanh(),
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
            Activation::Atanh => g / (1.0 - v * v),
        })
        .collect()
}
