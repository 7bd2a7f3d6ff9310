//! The authors' released weights (`network_core.npz`, `preprocess_core.npz`) as a checkpoint.
//!
//! Theano's convolution is a true convolution, so every kernel is reversed in time for our
//! cross-correlation (spec §1.5). The normalisation is carried as released. The released model was
//! trained on the original export, so the checkpoint records `quirks = original`.

use std::path::Path;

use crate::autoencoder::{DECODER_BIAS, DECODER_WEIGHT, ENCODER_BIAS, ENCODER_WEIGHT};
use crate::checkpoint::{Checkpoint, CheckpointError, Named};
use crate::npz;

/// Reverses the last (time) axis of a (c_out, c_in, width) kernel.
pub fn flip(data: &[f32], width: usize) -> Vec<f32> {
    data.chunks(width).flat_map(|taps| taps.iter().rev().copied()).collect()
}

/// The released 2016 CAE and its normalisation.
pub fn import_core(network: &Path, preprocess: &Path) -> Result<Checkpoint, CheckpointError> {
    let weights = npz::read(network).map_err(|e| CheckpointError { path: e.path, problem: e.problem })?;
    let stats = npz::read(preprocess).map_err(|e| CheckpointError { path: e.path, problem: e.problem })?;
    let take = |file: &Path, arrays: &std::collections::HashMap<String, npz::NpyArray>, key: &str, shape: &[usize]| {
        let a = arrays.get(key).ok_or_else(|| CheckpointError {
            path: file.into(),
            problem: format!("no array `{key}`; is this the released network_core.npz / preprocess_core.npz?"),
        })?;
        if a.shape != shape {
            return Err(CheckpointError {
                path: file.into(),
                problem: format!("`{key}` has shape {:?}, expected {shape:?}", a.shape),
            });
        }
        Ok(a.data.clone())
    };
    let w_enc = take(network, &weights, "L000_L001_W", &[256, 73, 25])?;
    let b_enc = take(network, &weights, "L000_L002_b", &[256, 1])?;
    let w_dec = take(network, &weights, "L001_L002_W", &[73, 256, 25])?;
    let b_dec = take(network, &weights, "L001_L003_b", &[73, 1])?;
    let mean = take(preprocess, &stats, "Xmean", &[1, 73, 1])?;
    let std = take(preprocess, &stats, "Xstd", &[1, 73, 1])?;
    let named = |name: &str, shape: &[usize], data: Vec<f32>| Named { name: name.into(), shape: shape.to_vec(), data };
    Ok(Checkpoint {
        arch: "cae2016".into(),
        params: vec![
            named(ENCODER_WEIGHT, &[256, 73, 25], flip(&w_enc, 25)),
            named(ENCODER_BIAS, &[256], b_enc),
            named(DECODER_WEIGHT, &[73, 256, 25], flip(&w_dec, 25)),
            named(DECODER_BIAS, &[73], b_dec),
        ],
        adam: None,
        mean,
        std,
        meta: [
            ("quirks", "original"),
            ("joint_map", "cmu"),
            ("frame_rate", "60"),
            ("source", "Holden et al. 2016, released network_core.npz and preprocess_core.npz"),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect(),
    })
}
