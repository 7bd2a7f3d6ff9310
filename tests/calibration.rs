//! Our features against the calibration of the authors' released CAE (spec errata and
//! `data/cmu-xia-sample/README.md`). An independent numpy implementation of the original export
//! ("floor as released") and the released CAE (spread depool, dropout off), on the two CMU-skeleton
//! clips at 60 fps, measured the root-local mean joint error in cm at 5.644 cm per unit:
//!
//! | clip | clean | corrupted (dropout 0.5) |
//! |---|---|---|
//! | neutral_01_000 | 1.64 | 14.0 |
//! | old_13_000 | 2.46 | 15.1 |
//!
//! The corrupted figure needs no mask: each normalised value becomes 0 or 2·Xn, both |Xn| from the
//! truth, so the error is the distance of every joint from the mean pose. Features that match the
//! original's land within a few tenths of a centimetre of both columns.

#[path = "support/shared.rs"]
mod shared;

use manifold_core::ops::activation::Activation;
use manifold_core::ops::conv1d::Conv1d;
use manifold_core::ops::depool::Depool;
use manifold_core::reference::{activation, conv1d, depool, maxpool};
use manifold_model::holden::flip;
use manifold_model::npz;
use manifold_motion::canonical::JOINTS;
use manifold_motion::clip::Clip;
use manifold_motion::features::Quirks;
use manifold_motion::layout::{self, CHANNELS};
use manifold_motion::retarget::SkeletonChoice;

fn read_npz(path: &std::path::Path) -> std::collections::HashMap<String, npz::NpyArray> {
    npz::read(path).unwrap_or_else(|e| panic!("{e}"))
}

const CM_PER_UNIT: f64 = 5.644;

/// Mean distance over frames and the 21 body joints between two (channels, frames) feature blocks.
fn mpjpe(a: &[f32], b: &[f32], frames: usize) -> f64 {
    let mut total = 0.0;
    for t in 0..frames {
        for j in 1..JOINTS {
            let d2: f64 = layout::joint(j).map(|c| f64::from(a[c * frames + t] - b[c * frames + t]).powi(2)).sum();
            total += d2.sqrt();
        }
    }
    total / (frames * (JOINTS - 1)) as f64
}

#[test]
fn released_cae_on_our_cmu_features_matches_the_independent_calibration() {
    let test = "calibration::released_cae_on_our_cmu_features_matches_the_independent_calibration";
    let Some(network) = shared::shared_file(test, "data/holden-release/network_core.npz") else { return };
    let Some(preprocess) = shared::shared_file(test, "data/holden-release/preprocess_core.npz") else { return };
    let core = read_npz(&network);
    let stats = read_npz(&preprocess);
    let (mean, std) = (&stats["Xmean"].data, &stats["Xstd"].data);
    assert_eq!(core["L000_L001_W"].shape, [256, 73, 25]);
    let w_enc = flip(&core["L000_L001_W"].data, 25);
    let w_dec = flip(&core["L001_L002_W"].data, 25);
    let (b_enc, b_dec) = (&core["L000_L002_b"].data, &core["L001_L003_b"].data);

    for (name, clean, corrupted) in [("neutral_01_000", 1.64, 14.0), ("old_13_000", 2.46, 15.1)] {
        let Some(path) = shared::shared_file(test, &format!("data/cmu-xia-sample/{name}.bvh")) else { return };
        let clip = Clip::load(&path, &SkeletonChoice::Auto, 60.0).unwrap();
        // The calibration used the floor as released; the corrected floor is reported beside it.
        for quirks in [Quirks::Original, Quirks::Corrected] {
            let features = clip.features(quirks);
            let frames = features.frames() / 2 * 2;
            // (channels, frames), normalised with the released statistics.
            let x: Vec<f32> = (0..CHANNELS)
                .flat_map(|c| (0..frames).map(move |t| (c, t)))
                .map(|(c, t)| features.frame(t)[c])
                .collect();
            let xn: Vec<f32> = x.iter().enumerate().map(|(i, v)| (v - mean[i / frames]) / std[i / frames]).collect();

            let encoder = Conv1d { c_in: CHANNELS, c_out: 256, width: 25 };
            let decoder = Conv1d { c_in: 256, c_out: CHANNELS, width: 25 };
            let z = conv1d::forward(encoder, 1, frames, &xn, &w_enc, b_enc);
            let (h, _) = maxpool::forward(&activation::forward(Activation::Relu, &z));
            let yn = conv1d::forward(decoder, 1, frames, &depool::forward(Depool::Spread, &h), &w_dec, b_dec);
            let y: Vec<f32> = yn.iter().enumerate().map(|(i, v)| v * std[i / frames] + mean[i / frames]).collect();
            let mean_pose: Vec<f32> = (0..x.len()).map(|i| mean[i / frames]).collect();

            let got_clean = mpjpe(&x, &y, frames) * CM_PER_UNIT;
            let got_corrupted = mpjpe(&x, &mean_pose, frames) * CM_PER_UNIT;
            eprintln!(
                "{name}, {} quirks: clean {got_clean:.2} cm (calibration {clean}), corrupted {got_corrupted:.2} cm (calibration {corrupted})",
                quirks.name()
            );
            assert!(
                (got_clean - clean).abs() < 0.3,
                "{name}: clean reconstruction error {got_clean:.3} cm, calibration {clean}"
            );
            assert!(
                (got_corrupted - corrupted).abs() < 0.5,
                "{name}: corrupted error {got_corrupted:.3} cm, calibration {corrupted}"
            );
        }
    }
}
