//! Weight initialisation (spec §1.5): Glorot-uniform, biases zero.

use manifold_core::ops::conv1d::Conv1d;
use manifold_core::rng::uniform;
use manifold_core::{Gpu, ParamStore, Part, Result, Seed};

/// `W ~ U(-a, a)`, `a = sqrt(6 / (fan_in + fan_out))`, fan_in = c_in * width, fan_out = c_out * width.
pub fn glorot_uniform(layer: Conv1d, seed: Seed) -> Vec<f32> {
    let fan = ((layer.c_in + layer.c_out) * layer.width) as f64;
    let bound = (6.0 / fan).sqrt();
    (0..layer.weight_len()).map(|i| ((f64::from(uniform(i as u32, seed)) * 2.0 - 1.0) * bound) as f32).collect()
}

/// Glorot-uniform weights for every own conv of `layers`, the k-th from `seed.derive(k)`; biases
/// stay at the store's zeros.
pub fn initialise(gpu: &Gpu, store: &ParamStore, layers: &[crate::net::Layer], seed: Seed) -> Result<()> {
    let convs = layers.iter().filter_map(|layer| match layer {
        crate::net::Layer::Conv { conv, weight, store: crate::net::Store::Own, .. } => Some((conv, weight)),
        _ => None,
    });
    for (k, (conv, weight)) in convs.enumerate() {
        store.upload(gpu, Part::Value, weight, &glorot_uniform(*conv, seed.derive(k as u64)))?;
    }
    Ok(())
}
