//! Weight initialisation (spec §1.5): Glorot-uniform, biases zero.

use manifold_core::Seed;
use manifold_core::ops::conv1d::Conv1d;
use manifold_core::rng::uniform;

/// `W ~ U(-a, a)`, `a = sqrt(6 / (fan_in + fan_out))`, fan_in = c_in * width, fan_out = c_out * width.
pub fn glorot_uniform(layer: Conv1d, seed: Seed) -> Vec<f32> {
    let fan = ((layer.c_in + layer.c_out) * layer.width) as f64;
    let bound = (6.0 / fan).sqrt();
    (0..layer.weight_len()).map(|i| ((f64::from(uniform(i as u32, seed)) * 2.0 - 1.0) * bound) as f32).collect()
}
