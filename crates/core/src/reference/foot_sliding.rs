//! Foot sliding (spec §1.10), the obvious loops. For each foot j with contact c (> 0.5), position p in
//! the root frame, root velocity (vx, vz) and yaw velocity w at frame t:
//! `e = (Δx + vx − w z, Δy, Δz + vz + w x)`, loss = k_step Σ c |e|² + k_floor Σ min(y, 0)²
//! (see [`crate::ops::foot_sliding::scales`]).

use crate::ops::foot_sliding::{Feet, scales};
use crate::tensor::Shape;

struct At<'a> {
    shape: Shape,
    v: &'a [f32],
}

impl At<'_> {
    fn get(&self, n: usize, c: usize, t: usize) -> f32 {
        self.v[(n * self.shape.channels + c) * self.shape.frames + t]
    }

    fn slide(&self, feet: Feet, n: usize, f: usize, t: usize) -> [f32; 3] {
        let w = self.get(n, feet.root.yaw, t);
        let (x, y, z) = (self.get(n, f, t), self.get(n, f + 1, t), self.get(n, f + 2, t));
        [
            self.get(n, f, t + 1) - x + self.get(n, feet.root.vx, t) - w * z,
            self.get(n, f + 1, t + 1) - y,
            self.get(n, f + 2, t + 1) - z + self.get(n, feet.root.vz, t) + w * x,
        ]
    }
}

fn down(contacts: &[f32], shape: Shape, n: usize, j: usize, t: usize) -> f32 {
    if contacts[(n * 4 + j) * shape.frames + t] > 0.5 { 1.0 } else { 0.0 }
}

pub fn forward(
    feet: Feet,
    shape: Shape,
    v: &[f32],        // (batch, channels, frames)
    contacts: &[f32], // (batch, 4, frames)
    weight: f32,
) -> f32 {
    let (k_step, k_floor) = scales(weight, shape.batch, shape.frames);
    let at = At { shape, v };
    let mut sum = 0.0f64;
    for n in 0..shape.batch {
        for (j, &f) in feet.feet.iter().enumerate() {
            for t in 0..shape.frames {
                if t + 1 < shape.frames {
                    let e = at.slide(feet, n, f, t);
                    let e2 = e.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>();
                    sum += f64::from(k_step * down(contacts, shape, n, j, t)) * e2;
                }
                sum += f64::from(k_floor) * f64::from(at.get(n, f + 1, t).min(0.0)).powi(2);
            }
        }
    }
    sum as f32
}

/// Returns dv `(batch, channels, frames)`, zero on every channel the cost does not read.
pub fn backward(feet: Feet, shape: Shape, v: &[f32], contacts: &[f32], weight: f32) -> Vec<f32> {
    let (k_step, k_floor) = scales(weight, shape.batch, shape.frames);
    let at = At { shape, v };
    let mut dv = vec![0.0f32; shape.len()];
    let index = |n: usize, c: usize, t: usize| (n * shape.channels + c) * shape.frames + t;
    for n in 0..shape.batch {
        for (j, &f) in feet.feet.iter().enumerate() {
            for t in 0..shape.frames {
                if t + 1 < shape.frames {
                    let e = at.slide(feet, n, f, t).map(|x| 2.0 * k_step * down(contacts, shape, n, j, t) * x);
                    let (w, x, z) = (at.get(n, feet.root.yaw, t), at.get(n, f, t), at.get(n, f + 2, t));
                    // e depends on p(t) (with the rotational term), p(t + 1) and the root at t.
                    dv[index(n, f, t)] += -e[0] + w * e[2];
                    dv[index(n, f + 1, t)] += -e[1];
                    dv[index(n, f + 2, t)] += -e[2] - w * e[0];
                    for k in 0..3 {
                        dv[index(n, f + k, t + 1)] += e[k];
                    }
                    dv[index(n, feet.root.vx, t)] += e[0];
                    dv[index(n, feet.root.vz, t)] += e[2];
                    dv[index(n, feet.root.yaw, t)] += -z * e[0] + x * e[2];
                }
                dv[index(n, f + 1, t)] += 2.0 * k_floor * at.get(n, f + 1, t).min(0.0);
            }
        }
    }
    dv
}
