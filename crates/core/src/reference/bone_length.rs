//! `loss = weight * mean_{n, b, t} (sqrt(|p_child − p_parent|² + eps) − length_b)²` and its gradient,
//! with positions `p = v · gain + offset` per channel and, when matching, `length_b` the bone's
//! length in a reference motion at the same frame.

use crate::ops::bone_length::{Bone, EPS};
use crate::tensor::Shape;

/// The per-channel map positions are read through, and the motion target lengths come from (none:
/// each [`Bone::length`]).
#[derive(Clone, Copy)]
pub struct Mapped<'a> {
    pub gain: &'a [f32],
    pub offset: &'a [f32],
    pub reference: Option<&'a [f32]>,
}

fn position(shape: Shape, v: &[f32], map: Option<&Mapped>, n: usize, c: usize, t: usize) -> [f64; 3] {
    let base = (n * shape.channels + c) * shape.frames + t;
    [0, 1, 2].map(|k| {
        let x = f64::from(v[base + k * shape.frames]);
        map.map_or(x, |m| x * f64::from(m.gain[c + k]) + f64::from(m.offset[c + k]))
    })
}

fn length(shape: Shape, v: &[f32], map: Option<&Mapped>, n: usize, b: &Bone, t: usize) -> ([f64; 3], f64) {
    let (p, q) = (position(shape, v, map, n, b.child, t), position(shape, v, map, n, b.parent, t));
    let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
    (d, (d.iter().map(|x| x * x).sum::<f64>() + f64::from(EPS)).sqrt())
}

fn target(shape: Shape, map: Option<&Mapped>, n: usize, b: &Bone, t: usize) -> f64 {
    match map.and_then(|m| m.reference) {
        Some(r) => length(shape, r, map, n, b, t).1,
        None => f64::from(b.length),
    }
}

pub fn forward(
    bones: &[Bone],
    shape: Shape,
    v: &[f32], // (batch, channels, frames)
    weight: f32,
) -> f32 {
    forward_mapped(bones, shape, v, None, weight)
}

pub fn forward_mapped(bones: &[Bone], shape: Shape, v: &[f32], map: Option<&Mapped>, weight: f32) -> f32 {
    let mut sum = 0.0f64;
    for n in 0..shape.batch {
        for b in bones {
            for t in 0..shape.frames {
                sum += (length(shape, v, map, n, b, t).1 - target(shape, map, n, b, t)).powi(2);
            }
        }
    }
    (f64::from(weight) * sum / (shape.batch * bones.len().max(1) * shape.frames) as f64) as f32
}

/// Returns dv `(batch, channels, frames)`.
pub fn backward(bones: &[Bone], shape: Shape, v: &[f32], weight: f32) -> Vec<f32> {
    backward_mapped(bones, shape, v, None, weight)
}

/// Returns dv `(batch, channels, frames)`; no gradient flows to the reference.
pub fn backward_mapped(bones: &[Bone], shape: Shape, v: &[f32], map: Option<&Mapped>, weight: f32) -> Vec<f32> {
    let scale = f64::from(weight) / (shape.batch * bones.len().max(1) * shape.frames) as f64;
    let gain = |c: usize| map.map_or(1.0, |m| f64::from(m.gain[c]));
    let mut dv = vec![0.0f32; shape.len()];
    for n in 0..shape.batch {
        for b in bones {
            for t in 0..shape.frames {
                let (d, l) = length(shape, v, map, n, b, t);
                let g = 2.0 * scale * (l - target(shape, map, n, b, t)) / l;
                for k in 0..3 {
                    dv[(n * shape.channels + b.child + k) * shape.frames + t] += (g * d[k] * gain(b.child + k)) as f32;
                    dv[(n * shape.channels + b.parent + k) * shape.frames + t] -=
                        (g * d[k] * gain(b.parent + k)) as f32;
                }
            }
        }
    }
    dv
}
