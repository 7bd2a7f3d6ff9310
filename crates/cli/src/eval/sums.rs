//! `eval`'s running sums: frame-weighted errors over clips, and the denoising gain over draws of
//! the corruption.

use manifold_core::Gpu;
use manifold_model::manifold::{Corruption, Manifold};
use manifold_motion::layout::CHANNELS;
use manifold_motion::metrics::{self, Errors};

/// The mean distance of one joint between two clips, root-local.
pub(super) fn joint_error(reference: &[f32], test: &[f32], joint: usize) -> f64 {
    let frames = (reference.len() / CHANNELS).min(test.len() / CHANNELS);
    let range = manifold_motion::layout::joint(joint);
    let sum: f64 = (0..frames)
        .map(|t| {
            let (a, b) = (&reference[t * CHANNELS..][range.clone()], &test[t * CHANNELS..][range.clone()]);
            a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>().sqrt()
        })
        .sum();
    sum / frames.max(1) as f64
}

#[derive(Default, Clone)]
pub(super) struct Sum {
    pub(super) frames: f64,
    errors: Errors,
    input_skate: f64,
    /// The missing joint's own error, cm, frame-weighted.
    pub(super) joint: f64,
    /// The published skating ratio (GMD), input and output, frame-weighted.
    pub(super) ratio_input: f64,
    pub(super) ratio: f64,
    /// Each clip's |root drift| and |turning drift|, frame-weighted: unlike the mean drift in
    /// `errors`, a clip that drifts left does not cancel one that drifts right.
    pub(super) drift: f64,
    pub(super) yaw_drift: f64,
}

impl Sum {
    pub(super) fn add(&mut self, e: Errors, input_skate: f64, frames: usize, cm: f64) {
        let (w, e) = (frames as f64, reported(e, cm));
        self.frames += w;
        self.errors.mpjpe += e.mpjpe * w;
        self.errors.mpjpe_world += e.mpjpe_world * w;
        self.errors.foot_skate += e.foot_skate * w;
        self.errors.bone_length += e.bone_length * w;
        self.errors.root_velocity += e.root_velocity * w;
        self.errors.yaw_velocity += e.yaw_velocity * w;
        self.errors.root_drift[0] += e.root_drift[0] * w;
        self.errors.root_drift[1] += e.root_drift[1] * w;
        self.errors.yaw_drift += e.yaw_drift * w;
        self.drift += e.root_drift_length() * w;
        self.yaw_drift += e.yaw_drift.abs() * w;
        self.input_skate += input_skate * cm * w;
    }

    pub(super) fn mean(&self) -> (Errors, f64) {
        let n = self.frames.max(1.0);
        let e = self.errors;
        (
            Errors {
                mpjpe: e.mpjpe / n,
                mpjpe_world: e.mpjpe_world / n,
                foot_skate: e.foot_skate / n,
                bone_length: e.bone_length / n,
                root_velocity: e.root_velocity / n,
                yaw_velocity: e.yaw_velocity / n,
                root_drift: e.root_drift.map(|d| d / n),
                yaw_drift: e.yaw_drift / n,
            },
            self.input_skate / n,
        )
    }
}

/// Errors in the units `eval` reports: centimetres (`cm` per canonical unit) and degrees.
pub(super) fn reported(e: Errors, cm: f64) -> Errors {
    Errors {
        mpjpe: e.mpjpe * cm,
        mpjpe_world: e.mpjpe_world * cm,
        foot_skate: e.foot_skate * cm,
        bone_length: e.bone_length * cm,
        root_velocity: e.root_velocity * cm,
        yaw_velocity: e.yaw_velocity.to_degrees(),
        root_drift: e.root_drift.map(|d| d * cm),
        yaw_drift: e.yaw_drift.to_degrees(),
    }
}

/// The corrupted input's and the projection's root-local error over every clip, for each of
/// `eval --masks` draws of the corruption: the denoising gain of each draw is their ratio.
pub(super) struct Draws {
    /// The first draw's seed; the k-th is `seed + k`, and clip `i` of it `seed + k + i`.
    seed: u64,
    /// Frame-weighted sums of cm, one per draw, over `frames`.
    corrupted: Vec<f64>,
    projected: Vec<f64>,
    frames: f64,
}

impl Draws {
    pub(super) fn new(seed: u64, count: u64) -> Draws {
        let zeros = vec![0.0; count as usize];
        Draws { seed, corrupted: zeros.clone(), projected: zeros, frames: 0.0 }
    }

    /// Draws `k` = 1, 2, … of the clip `clip` of the run (`features`, at `cm` per unit), the
    /// draw 0 being the one `eval` reports in full; returns the clip's own gain at each.
    pub(super) fn add_more(
        &mut self,
        gpu: &Gpu,
        model: &Manifold,
        features: &[f32],
        corruption: Corruption,
        clip: usize,
        cm: f64,
    ) -> anyhow::Result<Vec<f64>> {
        let n = features.len() / CHANNELS;
        let mut gains = Vec::with_capacity(self.corrupted.len().saturating_sub(1));
        for k in 1..self.corrupted.len() {
            let seed = self.seed.wrapping_add(k as u64).wrapping_add(clip as u64);
            let bad = model.corrupt(features, corruption, seed);
            let back = model.reconstruct(gpu, &bad)?;
            gains.push(self.add(k, metrics::errors(features, &bad), metrics::errors(features, &back), n, cm));
        }
        Ok(gains)
    }

    /// Adds a clip of `n` frames to draw `k`, and returns the clip's own gain there.
    pub(super) fn add(&mut self, k: usize, corrupted: Errors, projected: Errors, n: usize, cm: f64) -> f64 {
        let (corrupted, projected) = (reported(corrupted, cm).mpjpe, reported(projected, cm).mpjpe);
        self.corrupted[k] += corrupted * n as f64;
        self.projected[k] += projected * n as f64;
        if k == 0 {
            self.frames += n as f64;
        }
        corrupted / projected.max(1e-12)
    }

    fn gains(&self) -> Vec<f64> {
        self.corrupted.iter().zip(&self.projected).map(|(c, p)| c / p.max(1e-12)).collect()
    }

    pub(super) fn json(&self) -> serde_json::Value {
        let gains = self.gains();
        let n = self.frames.max(1.0);
        let draws: Vec<_> = (0..gains.len())
            .map(|k| {
                serde_json::json!({
                    "seed": self.seed.wrapping_add(k as u64),
                    "gain": gains[k],
                    "corrupted_input_mpjpe_cm": self.corrupted[k] / n,
                    "corrupted_mpjpe_cm": self.projected[k] / n,
                })
            })
            .collect();
        let mut json = spread(&gains);
        json["draws"] = draws.into();
        json
    }
}

/// The mean and range of denoising gains over draws of the corruption.
pub(super) fn spread(gains: &[f64]) -> serde_json::Value {
    serde_json::json!({
        "gain_mean": gains.iter().sum::<f64>() / gains.len().max(1) as f64,
        "gain_min": gains.iter().copied().fold(f64::INFINITY, f64::min),
        "gain_max": gains.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    })
}
