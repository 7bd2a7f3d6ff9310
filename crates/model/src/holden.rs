//! The authors' released weights as checkpoints: the CAE (`network_core.npz`, `preprocess_core.npz`)
//! and the foot-contact network (`network_footstepper.npz`, `preprocess_footstepper.npz`, whose
//! input normalisation is the CAE's, so it needs `preprocess_core.npz` too).
//!
//! Theano's convolution is a true convolution, so every kernel is reversed in time for our
//! cross-correlation (spec §1.5). The normalisation is carried as released. The released model was
//! trained on the original export, so the checkpoint records `quirks = original`.

use std::path::Path;

use crate::autoencoder::{Arch, DECODER_BIAS, DECODER_WEIGHT, ENCODER_BIAS, ENCODER_WEIGHT};
use crate::checkpoint::{Checkpoint, CheckpointError, Named};
use crate::footstepper::{self, Footstepper};
use crate::network::Network;
use crate::npz;

/// Reverses the last (time) axis of a (c_out, c_in, width) kernel.
pub fn flip(data: &[f32], width: usize) -> Vec<f32> {
    data.chunks(width).flat_map(|taps| taps.iter().rev().copied()).collect()
}

type Arrays = std::collections::HashMap<String, npz::NpyArray>;

fn read(path: &Path) -> Result<Arrays, CheckpointError> {
    npz::read(path).map_err(|e| CheckpointError { path: e.path, problem: e.problem })
}

/// Array `key` of `file`, which must have `shape`.
fn take(file: &Path, arrays: &Arrays, key: &str, shape: &[usize]) -> Result<Vec<f32>, CheckpointError> {
    let a = arrays.get(key).ok_or_else(|| CheckpointError {
        path: file.into(),
        problem: format!("no array `{key}`; is this the released file it stands for (see `import-holden --help`)?"),
    })?;
    if a.shape != shape {
        return Err(CheckpointError {
            path: file.into(),
            problem: format!("`{key}` has shape {:?}, expected {shape:?}", a.shape),
        });
    }
    Ok(a.data.clone())
}

fn named(name: &str, shape: &[usize], data: Vec<f32>) -> Named {
    Named { name: name.into(), shape: shape.to_vec(), data }
}

fn released_meta(source: &str) -> std::collections::BTreeMap<String, String> {
    // The original pipeline reads each clip in its own proportions (the authors retargeted their
    // databases onto CMU 01_01 beforehand, with separate scripts); so does the calibration it is held to.
    [("quirks", "original"), ("proportions", "source"), ("joint_map", "cmu"), ("frame_rate", "60"), ("source", source)]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// The released foot-contact network Γ, its output normalisation (`Wmean`, `Wstd`) and the CAE's
/// input normalisation it reads its root motion with.
pub fn import_footstepper(
    network: &Path,
    preprocess: &Path,
    core_preprocess: &Path,
) -> Result<Checkpoint, CheckpointError> {
    let (weights, stats, core) = (read(network)?, read(preprocess)?, read(core_preprocess)?);
    let w1 = take(network, &weights, "L001_W", &[64, 3, 65])?;
    let b1 = take(network, &weights, "L002_b", &[64, 1])?;
    let w2 = take(network, &weights, "L005_W", &[5, 64, 45])?;
    let b2 = take(network, &weights, "L006_b", &[5, 1])?;
    let mut meta = released_meta("Holden et al. 2016, released network_footstepper.npz and preprocess_footstepper.npz");
    let (mean, std) = (take(preprocess, &stats, "Wmean", &[1, 5, 1])?, take(preprocess, &stats, "Wstd", &[1, 5, 1])?);
    meta.insert(footstepper::MEAN_KEY.into(), footstepper::format_statistics(&mean));
    meta.insert(footstepper::STD_KEY.into(), footstepper::format_statistics(&std));
    Ok(Checkpoint {
        arch: Footstepper::ARCHS[0].into(),
        params: vec![
            named("layer1.weight", &[64, 3, 65], flip(&w1, 65)),
            named("layer1.bias", &[64], b1),
            named("layer2.weight", &[5, 64, 45], flip(&w2, 45)),
            named("layer2.bias", &[5], b2),
        ],
        adam: None,
        mean: take(core_preprocess, &core, "Xmean", &[1, 73, 1])?,
        std: take(core_preprocess, &core, "Xstd", &[1, 73, 1])?,
        meta,
    })
}

/// The released 2016 CAE and its normalisation.
pub fn import_core(network: &Path, preprocess: &Path) -> Result<Checkpoint, CheckpointError> {
    let (weights, stats) = (read(network)?, read(preprocess)?);
    let w_enc = take(network, &weights, "L000_L001_W", &[256, 73, 25])?;
    let b_enc = take(network, &weights, "L000_L002_b", &[256, 1])?;
    let w_dec = take(network, &weights, "L001_L002_W", &[73, 256, 25])?;
    let b_dec = take(network, &weights, "L001_L003_b", &[73, 1])?;
    let mean = take(preprocess, &stats, "Xmean", &[1, 73, 1])?;
    let std = take(preprocess, &stats, "Xstd", &[1, 73, 1])?;
    Ok(Checkpoint {
        arch: Arch::Cae2016.name().into(),
        params: vec![
            named(ENCODER_WEIGHT, &[256, 73, 25], flip(&w_enc, 25)),
            named(ENCODER_BIAS, &[256], b_enc),
            named(DECODER_WEIGHT, &[73, 256, 25], flip(&w_dec, 25)),
            named(DECODER_BIAS, &[73], b_dec),
        ],
        adam: None,
        mean,
        std,
        meta: released_meta("Holden et al. 2016, released network_core.npz and preprocess_core.npz"),
    })
}
