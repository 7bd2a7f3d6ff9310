//! What training takes from a dataset and records of it: its splits normalised, whether a
//! checkpoint's run trained on it and in its conventions, and the checkpoint metadata that
//! describes it (joint maps, unit, speeds, skating).

use manifold_motion::dataset::Dataset;
use manifold_motion::layout::{self, CHANNELS};

use super::FINE_TUNED_DATA_KEY;
use crate::checkpoint::{Checkpoint, FEATURES_VERSION_KEY};
use crate::error::Error;
use crate::network::Network;

/// Whether `checkpoint`'s run trained on `data`, as far as its normalisation tells, so that it
/// may resume there: a fine-tuned run's by the fingerprint it recorded of its data's, any
/// other's by being its data's own.
pub fn trained_on(checkpoint: &Checkpoint, data: &Dataset) -> bool {
    match checkpoint.meta.get(FINE_TUNED_DATA_KEY) {
        Some(fingerprint) => *fingerprint == data.normalisation_fingerprint(),
        None => checkpoint.mean == data.mean && checkpoint.std == data.std,
    }
}

/// Whether `data` is in the conventions the run of `checkpoint` trained in: its quirks and its
/// proportions (absent: a checkpoint from before they were recorded, whose data was in the
/// source's).
pub(super) fn same_conventions(checkpoint: &Checkpoint, data: &Dataset) -> Result<(), String> {
    for (key, data_has, absent) in
        [("quirks", data.quirks.as_str(), None), ("proportions", data.proportions.as_str(), Some("source"))]
    {
        let run = checkpoint.meta.get(key).map(String::as_str).or(absent);
        if let Some(run) = run
            && run != data_has
        {
            return Err(format!(
                "the run trained on data prepared with --{key} {run}, but this dataset has {data_has}; \
                 prepare it with --{key} {run}"
            ));
        }
    }
    Ok(())
}

/// The metadata key of the training windows' speed range: the 5th and 95th percentile of each
/// window's mean ground speed, in canonical units per frame, comma-separated.
pub const SPEED_RANGE_KEY: &str = "speed_range";

fn speed_range(data: &Dataset) -> [f32; 2] {
    let frames = data.window;
    let mut speeds: Vec<f32> = (0..data.len())
        .filter(|&n| data.window_split[n] == 0)
        .map(|n| {
            let w = data.window(n);
            let (vx, vz) =
                (&w[layout::ROOT_VELOCITY.start * frames..], &w[(layout::ROOT_VELOCITY.start + 1) * frames..]);
            (0..frames).map(|t| vx[t].hypot(vz[t])).sum::<f32>() / frames as f32
        })
        .collect();
    if speeds.is_empty() {
        return [0.0, 0.0];
    }
    speeds.sort_by(f32::total_cmp);
    let at = |q: f32| speeds[((speeds.len() - 1) as f32 * q).round() as usize];
    [at(0.05), at(0.95)]
}

/// The metadata key of the training windows' mean skating ratio (Guided Motion Diffusion's measure),
/// the figure of the captures a synthesis is compared with.
pub const SKATING_RATIO_KEY: &str = "skating_ratio";

fn skating_ratio(data: &Dataset) -> f64 {
    let (frames, cm) = (data.window, cm_per_unit(data));
    let windows: Vec<usize> = (0..data.len()).filter(|&n| data.window_split[n] == 0).collect();
    let sum: f64 = windows
        .iter()
        .map(|&n| {
            let w = data.window(n);
            let frame_major: Vec<f32> =
                (0..frames * CHANNELS).map(|i| w[(i % CHANNELS) * frames + i / CHANNELS]).collect();
            let world = manifold_motion::features::to_world(&frame_major, Default::default(), false);
            manifold_motion::metrics::skating_ratio(&world, data.frame_rate, cm)
        })
        .sum();
    sum / windows.len().max(1) as f64
}

/// `data`'s training and validation windows normalised by `mean` and `std`, refused where there is
/// not one batch of `batch` to train on or its windows do not halve as often as `model` pools.
pub(super) fn normalised_splits<N: Network>(
    data: &Dataset,
    model: &N,
    batch: usize,
    (mean, std): (&[f32], &[f32]),
) -> Result<(Vec<f32>, Vec<f32>), Error> {
    let frames = data.window;
    let size = CHANNELS * frames;
    let normalise = |split: u8| -> Vec<f32> {
        (0..data.len())
            .filter(|&n| data.window_split[n] == split)
            .flat_map(|n| data.window(n).iter().enumerate().map(|(i, &x)| (x - mean[i / frames]) / std[i / frames]))
            .collect()
    };
    let (train, validation) = (normalise(0), normalise(1));
    if train.len() / size < batch {
        return Err(Error::Train(format!(
            "{} training windows are fewer than one batch of {batch}; lower --batch or add data",
            train.len() / size,
        )));
    }
    if frames % model.frame_multiple() != 0 {
        return Err(Error::Train(format!(
            "the dataset's {frames}-frame windows do not halve {} times; prepare it with a --window that \
             is a multiple of {}",
            model.frame_multiple().trailing_zeros(),
            model.frame_multiple()
        )));
    }
    Ok((train, validation))
}

/// What a checkpoint records of the data it was trained on: its features, body and frame rate, its
/// joint maps and unit, and the speeds and skating of its captures.
pub(super) fn data_metadata(data: &Dataset) -> Vec<(String, String)> {
    vec![
        ("quirks".to_string(), data.quirks.clone()),
        ("proportions".to_string(), data.proportions.clone()),
        (FEATURES_VERSION_KEY.to_string(), data.features_version.to_string()),
        ("frame_rate".to_string(), data.frame_rate.to_string()),
        ("window".to_string(), data.window.to_string()),
        ("joint_map".to_string(), joint_maps(data)),
        ("cm_per_unit".to_string(), cm_per_unit(data).to_string()),
        (SPEED_RANGE_KEY.to_string(), speed_range(data).map(|s| s.to_string()).join(",")),
        (SKATING_RATIO_KEY.to_string(), skating_ratio(data).to_string()),
    ]
}

/// The training files' mean centimetres per canonical unit.
fn cm_per_unit(data: &Dataset) -> f64 {
    let files = data.files.iter().filter(|f| f.scale > 0.0);
    let (sum, count) = files.fold((0.0, 0usize), |(s, n), f| (s + f.unit_cm / f64::from(f.scale), n + 1));
    if count == 0 { 5.644 } else { sum / count as f64 }
}

fn joint_maps(data: &Dataset) -> String {
    let mut maps: Vec<&str> = data.files.iter().map(|f| f.joint_map.as_str()).collect();
    maps.sort_unstable();
    maps.dedup();
    maps.join(",")
}
