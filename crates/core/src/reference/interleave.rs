//! `v[n, c, 2s + p] = y[n, p C + c, s] * scale[c] + offset[c]` and `dy[n, p C + c, s] = dv[n, c, 2s + p] * scale[c]`.

use crate::tensor::Shape;

/// Returns v `(batch, channels, frames)` for `v_shape`.
pub fn forward(
    v_shape: Shape,
    y: &[f32],      // (batch, 2 channels, frames / 2)
    scale: &[f32],  // (channels)
    offset: &[f32], // (channels)
) -> Vec<f32> {
    let Shape { batch, channels, frames } = v_shape;
    let half = frames / 2;
    let mut v = vec![0.0; v_shape.len()];
    for n in 0..batch {
        for c in 0..channels {
            for t in 0..frames {
                let source = ((n * 2 + t % 2) * channels + c) * half + t / 2;
                v[(n * channels + c) * frames + t] = y[source] * scale[c] + offset[c];
            }
        }
    }
    v
}

/// Returns dy `(batch, 2 channels, frames / 2)`.
pub fn backward(
    v_shape: Shape,
    dv: &[f32],    // (batch, channels, frames)
    scale: &[f32], // (channels)
) -> Vec<f32> {
    let Shape { batch, channels, frames } = v_shape;
    let half = frames / 2;
    let mut dy = vec![0.0; v_shape.len()];
    for n in 0..batch {
        for c in 0..channels {
            for t in 0..frames {
                let target = ((n * 2 + t % 2) * channels + c) * half + t / 2;
                dy[target] = dv[(n * channels + c) * frames + t] * scale[c];
            }
        }
    }
    dy
}
