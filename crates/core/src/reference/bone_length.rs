//! `loss = weight * mean_{n, b, t} (sqrt(|p_child − p_parent|² + eps) − length_b)²` and its gradient.

use crate::ops::bone_length::{Bone, EPS};
use crate::tensor::Shape;

fn position(shape: Shape, v: &[f32], n: usize, c: usize, t: usize) -> [f64; 3] {
    let base = (n * shape.channels + c) * shape.frames + t;
    [0, 1, 2].map(|k| f64::from(v[base + k * shape.frames]))
}

fn difference(shape: Shape, v: &[f32], n: usize, b: &Bone, t: usize) -> [f64; 3] {
    let (p, q) = (position(shape, v, n, b.child, t), position(shape, v, n, b.parent, t));
    [p[0] - q[0], p[1] - q[1], p[2] - q[2]]
}

pub fn forward(
    bones: &[Bone],
    shape: Shape,
    v: &[f32], // (batch, channels, frames)
    weight: f32,
) -> f32 {
    let mut sum = 0.0f64;
    for n in 0..shape.batch {
        for b in bones {
            for t in 0..shape.frames {
                let d = difference(shape, v, n, b, t);
                let l = (d.iter().map(|x| x * x).sum::<f64>() + f64::from(EPS)).sqrt();
                sum += (l - f64::from(b.length)).powi(2);
            }
        }
    }
    (f64::from(weight) * sum / (shape.batch * bones.len().max(1) * shape.frames) as f64) as f32
}

/// Returns dv `(batch, channels, frames)`.
pub fn backward(bones: &[Bone], shape: Shape, v: &[f32], weight: f32) -> Vec<f32> {
    let scale = f64::from(weight) / (shape.batch * bones.len().max(1) * shape.frames) as f64;
    let mut dv = vec![0.0f32; shape.len()];
    for n in 0..shape.batch {
        for b in bones {
            for t in 0..shape.frames {
                let d = difference(shape, v, n, b, t);
                let l = (d.iter().map(|x| x * x).sum::<f64>() + f64::from(EPS)).sqrt();
                let g = 2.0 * scale * (l - f64::from(b.length)) / l;
                for k in 0..3 {
                    dv[(n * shape.channels + b.child + k) * shape.frames + t] += (g * d[k]) as f32;
                    dv[(n * shape.channels + b.parent + k) * shape.frames + t] -= (g * d[k]) as f32;
                }
            }
        }
    }
    dv
}
