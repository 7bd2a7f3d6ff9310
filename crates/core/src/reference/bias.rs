//! `x[n, c, t] += scale * b[c]` and its bias gradient `db[c] = scale * sum_{n,t} dy[n, c, t]`.

use crate::tensor::Shape;

pub fn forward(
    shape: Shape,
    x: &[f32], // (batch, channels, frames)
    b: &[f32], // (channels)
    scale: f32,
) -> Vec<f32> {
    x.iter().enumerate().map(|(i, &v)| v + scale * b[(i / shape.frames) % shape.channels]).collect()
}

pub fn backward(
    shape: Shape,
    dy: &[f32], // (batch, channels, frames)
    scale: f32,
) -> Vec<f32> {
    (0..shape.channels)
        .map(|c| {
            let mut sum = 0.0f32;
            for n in 0..shape.batch {
                let row = (n * shape.channels + c) * shape.frames;
                sum += dy[row..row + shape.frames].iter().sum::<f32>();
            }
            scale * sum
        })
        .collect()
}
