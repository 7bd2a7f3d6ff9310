//! Positional constraints: `loss = Σ_pins weight · mean_{first ≤ t ≤ last} |q(t) − target|²`, q the
//! joint in the root frame (less a relative joint), or in world space through the root's path.

use crate::ops::pin::{Pin, Space};
use crate::tensor::Shape;

fn point(pin: &Pin, shape: Shape, v: &[f32], path: &[f32], n: usize, t: usize) -> [f64; 3] {
    let Shape { channels, frames, .. } = shape;
    let p = |c: usize| [0, 1, 2].map(|k| f64::from(v[(n * channels + c + k) * frames + t]));
    let q = p(pin.channel);
    match pin.space {
        Space::World => {
            let a = f64::from(path[(n * 3) * frames + t]);
            let (tx, tz) = (f64::from(path[(n * 3 + 1) * frames + t]), f64::from(path[(n * 3 + 2) * frames + t]));
            [a.cos() * q[0] + a.sin() * q[2] + tx, q[1], -a.sin() * q[0] + a.cos() * q[2] + tz]
        }
        Space::Local { relative: Some(r) } => {
            let o = p(r);
            [q[0] - o[0], q[1] - o[1], q[2] - o[2]]
        }
        Space::Local { relative: None } => q,
    }
}

fn range(pin: &Pin, frames: usize) -> std::ops::Range<usize> {
    pin.first..(pin.last + 1).min(frames)
}

pub fn forward(
    pins: &[Pin],
    shape: Shape,
    v: &[f32],    // (batch, channels, frames)
    path: &[f32], // (batch, 3, frames): θ, tx, tz
) -> f32 {
    let mut sum = 0.0f64;
    for n in 0..shape.batch {
        for pin in pins {
            let count = (pin.last + 1).saturating_sub(pin.first).max(1) as f64;
            for t in range(pin, shape.frames) {
                let q = point(pin, shape, v, path, n, t);
                let e2: f64 = (0..3).map(|k| (q[k] - f64::from(pin.target[k])).powi(2)).sum();
                sum += f64::from(pin.weight) / count * e2;
            }
        }
    }
    sum as f32
}

/// Returns (dv `(batch, channels, frames)`, dpath `(batch, 3, frames)`).
pub fn backward(pins: &[Pin], shape: Shape, v: &[f32], path: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let Shape { batch, channels, frames } = shape;
    let mut dv = vec![0.0f32; shape.len()];
    let mut dpath = vec![0.0f32; batch * 3 * frames];
    for n in 0..batch {
        for pin in pins {
            let count = (pin.last + 1).saturating_sub(pin.first).max(1) as f64;
            for t in range(pin, frames) {
                let q = point(pin, shape, v, path, n, t);
                let e: Vec<f64> =
                    (0..3).map(|k| 2.0 * f64::from(pin.weight) / count * (q[k] - f64::from(pin.target[k]))).collect();
                let at = |c: usize, k: usize| (n * channels + c + k) * frames + t;
                match pin.space {
                    Space::World => {
                        let a = f64::from(path[(n * 3) * frames + t]);
                        let (c, s) = (a.cos(), a.sin());
                        let (x, z) = (f64::from(v[at(pin.channel, 0)]), f64::from(v[at(pin.channel, 2)]));
                        dv[at(pin.channel, 0)] += (c * e[0] - s * e[2]) as f32;
                        dv[at(pin.channel, 1)] += e[1] as f32;
                        dv[at(pin.channel, 2)] += (s * e[0] + c * e[2]) as f32;
                        dpath[(n * 3) * frames + t] += (e[0] * (-s * x + c * z) + e[2] * (-c * x - s * z)) as f32;
                        dpath[(n * 3 + 1) * frames + t] += e[0] as f32;
                        dpath[(n * 3 + 2) * frames + t] += e[2] as f32;
                    }
                    Space::Local { relative } => {
                        for k in 0..3 {
                            dv[at(pin.channel, k)] += e[k] as f32;
                            if let Some(r) = relative {
                                dv[at(r, k)] -= e[k] as f32;
                            }
                        }
                    }
                }
            }
        }
    }
    (dv, dpath)
}
