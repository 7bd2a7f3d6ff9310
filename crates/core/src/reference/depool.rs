//! Depool x2: spread puts `x/2` in both slots; random keeps `x` in slot `hash(j) & 1`, 0 in the other.

use crate::ops::depool::Depool;
use crate::rng::hash;

fn slot(j: usize, mode: Depool) -> Option<usize> {
    match mode {
        Depool::Spread => None,
        Depool::Random(seed) => Some((hash(j as u32, seed) & 1) as usize),
    }
}

/// Returns y `(batch, channels, 2*frames)`.
pub fn forward(
    mode: Depool,
    x: &[f32], // (batch, channels, frames)
) -> Vec<f32> {
    let mut y = vec![0.0; x.len() * 2];
    for (j, &v) in x.iter().enumerate() {
        match slot(j, mode) {
            None => {
                y[2 * j] = v / 2.0;
                y[2 * j + 1] = v / 2.0;
            }
            Some(s) => y[2 * j + s] = v,
        }
    }
    y
}

/// Returns dx `(batch, channels, frames)`.
pub fn backward(
    mode: Depool,
    dy: &[f32], // (batch, channels, 2*frames)
) -> Vec<f32> {
    (0..dy.len() / 2)
        .map(|j| match slot(j, mode) {
            None => (dy[2 * j] + dy[2 * j + 1]) / 2.0,
            Some(s) => dy[2 * j + s],
        })
        .collect()
}
