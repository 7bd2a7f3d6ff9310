//! `loss = weight * mean((x[:, range, :] - target)^2)` and its gradient with respect to x.

use std::ops::Range;

use crate::tensor::Shape;

pub fn forward(
    shape: Shape,
    x: &[f32], // (batch, channels, frames)
    range: Range<usize>,
    target: &[f32], // (batch, range.len(), frames)
    weight: f32,
) -> f32 {
    let mut sum = 0.0f64;
    for n in 0..shape.batch {
        for (k, c) in range.clone().enumerate() {
            for t in 0..shape.frames {
                let d =
                    x[(n * shape.channels + c) * shape.frames + t] - target[(n * range.len() + k) * shape.frames + t];
                sum += f64::from(d) * f64::from(d);
            }
        }
    }
    (f64::from(weight) * sum / (shape.batch * range.len() * shape.frames) as f64) as f32
}

/// Returns dx `(batch, channels, frames)`: zero outside the range.
pub fn backward(shape: Shape, x: &[f32], range: Range<usize>, target: &[f32], weight: f32) -> Vec<f32> {
    let scale = weight / (shape.batch * range.len() * shape.frames) as f32;
    let mut dx = vec![0.0; shape.len()];
    for n in 0..shape.batch {
        for (k, c) in range.clone().enumerate() {
            for t in 0..shape.frames {
                let i = (n * shape.channels + c) * shape.frames + t;
                dx[i] = 2.0 * scale * (x[i] - target[(n * range.len() + k) * shape.frames + t]);
            }
        }
    }
    dx
}

/// `weight * sum(w (x - target)^2) / sum(w)` over the range, `w` of the target's shape.
pub fn forward_weighted(shape: Shape, x: &[f32], range: Range<usize>, target: &[f32], w: &[f32], weight: f32) -> f32 {
    let (mut sum, mut total) = (0.0f64, 0.0f64);
    for n in 0..shape.batch {
        for (k, c) in range.clone().enumerate() {
            for t in 0..shape.frames {
                let j = (n * range.len() + k) * shape.frames + t;
                let d = f64::from(x[(n * shape.channels + c) * shape.frames + t] - target[j]);
                sum += f64::from(w[j]) * d * d;
                total += f64::from(w[j]);
            }
        }
    }
    (f64::from(weight) * sum / total.max(f64::from(f32::MIN_POSITIVE))) as f32
}

/// The gradient of [`forward_weighted`]: zero outside the range.
pub fn backward_weighted(
    shape: Shape,
    x: &[f32],
    range: Range<usize>,
    target: &[f32],
    w: &[f32],
    weight: f32,
) -> Vec<f32> {
    let total: f64 = w.iter().map(|&v| f64::from(v)).sum();
    let scale = (f64::from(weight) / total.max(f64::from(f32::MIN_POSITIVE))) as f32;
    let mut dx = vec![0.0; shape.len()];
    for n in 0..shape.batch {
        for (k, c) in range.clone().enumerate() {
            for t in 0..shape.frames {
                let (i, j) = ((n * shape.channels + c) * shape.frames + t, (n * range.len() + k) * shape.frames + t);
                dx[i] = 2.0 * scale * w[j] * (x[i] - target[j]);
            }
        }
    }
    dx
}
