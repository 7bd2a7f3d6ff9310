//! The root's world path from its velocities, `θ(t) = −Σ_{s<t} w(s)`,
//! `tr(t) = Σ_{s<t} Ry(θ(s+1)) (vx(s), vz(s))`, and the gradient of a cost through it, summed in f64
//! in plain order.

use crate::ops::root_path::Root;
use crate::tensor::Shape;

fn rotate(a: f64, x: f64, z: f64) -> (f64, f64) {
    (a.cos() * x + a.sin() * z, -a.sin() * x + a.cos() * z)
}

/// Returns path `(batch, 3, frames)`: θ, tx, tz.
pub fn forward(
    root: Root,
    shape: Shape,
    v: &[f32], // (batch, channels, frames)
) -> Vec<f32> {
    let Shape { batch, channels, frames } = shape;
    let get = |n: usize, c: usize, t: usize| f64::from(v[(n * channels + c) * frames + t]);
    let mut path = vec![0.0f32; batch * 3 * frames];
    for n in 0..batch {
        let (mut heading, mut tx, mut tz) = (0.0f64, 0.0f64, 0.0f64);
        for t in 0..frames {
            path[(n * 3) * frames + t] = heading as f32;
            path[(n * 3 + 1) * frames + t] = tx as f32;
            path[(n * 3 + 2) * frames + t] = tz as f32;
            heading -= get(n, root.yaw, t);
            let (x, z) = rotate(heading, get(n, root.vx, t), get(n, root.vz, t));
            tx += x;
            tz += z;
        }
    }
    path
}

/// Returns dv `(batch, channels, frames)` (zero off the root's channels) for `dpath`, the cost's
/// gradient with respect to the path.
pub fn backward(root: Root, shape: Shape, v: &[f32], dpath: &[f32]) -> Vec<f32> {
    let Shape { batch, channels, frames } = shape;
    let get = |n: usize, c: usize, t: usize| f64::from(v[(n * channels + c) * frames + t]);
    let path = forward(root, shape, v);
    let mut dv = vec![0.0f32; shape.len()];
    for n in 0..batch {
        let g = |k: usize, t: usize| f64::from(dpath[(n * 3 + k) * frames + t]);
        let theta = |t: usize| f64::from(path[(n * 3) * frames + t]);
        for s in 0..frames {
            // d/d(vx, vz)(s): Ry(θ(s+1))ᵀ Σ_{t > s} g_tr(t).
            let next = theta(s) - get(n, root.yaw, s);
            let (sx, sz) =
                ((s + 1..frames).map(|t| g(1, t)).sum::<f64>(), (s + 1..frames).map(|t| g(2, t)).sum::<f64>());
            let (c, si) = (next.cos(), next.sin());
            dv[(n * channels + root.vx) * frames + s] = (c * sx - si * sz) as f32;
            dv[(n * channels + root.vz) * frames + s] = (si * sx + c * sz) as f32;
            // d/dw(s): every later heading moves by −1, and with it every later turned velocity.
            let mut dw = 0.0;
            for u in s + 1..frames {
                let a = theta(u);
                let (x, z) = (get(n, root.vx, u - 1), get(n, root.vz, u - 1));
                let (dx, dz) = (-a.sin() * x + a.cos() * z, -a.cos() * x - a.sin() * z);
                let (ux, uz) = ((u..frames).map(|t| g(1, t)).sum::<f64>(), (u..frames).map(|t| g(2, t)).sum::<f64>());
                dw -= g(0, u) + dx * ux + dz * uz;
            }
            dv[(n * channels + root.yaw) * frames + s] = dw as f32;
        }
    }
    dv
}
