//! What a broken capture still knows: a mask of its values, frame-major `(frames, CHANNELS)` with 1
//! where a value is a measurement and 0 where it was lost (a dropped marker, a missing joint, a
//! frame held from an earlier one), and the plain answer that knows no manifold: each channel
//! linearly interpolated across its gaps.

use manifold_motion::layout::{self, CHANNELS};

/// The mask of a clip whose frames repeat the one before where the capture had no new frame (a low
/// frame rate, held): a frame equal to its predecessor in every channel is lost.
pub fn held_frames(data: &[f32]) -> Vec<f32> {
    let frames = data.len() / CHANNELS;
    let frame = |t: usize| &data[t * CHANNELS..(t + 1) * CHANNELS];
    (0..frames)
        .flat_map(|t| {
            let lost = t > 0 && frame(t) == frame(t - 1);
            std::iter::repeat_n(if lost { 0.0 } else { 1.0 }, CHANNELS)
        })
        .collect()
}

/// `mask` with the three channels of each of `joints` (canonical indices) lost on every frame.
pub fn without_joints(mut mask: Vec<f32>, joints: &[usize]) -> Vec<f32> {
    let frames = mask.len() / CHANNELS;
    for t in 0..frames {
        for &j in joints {
            mask[t * CHANNELS..][layout::joint(j)].fill(0.0);
        }
    }
    mask
}

/// Each channel's lost values linearly interpolated between the known values on either side, held
/// from the nearest known value at the ends; a channel with no known value keeps what it has (a
/// missing joint's mean position).
pub fn interpolate(data: &[f32], mask: &[f32]) -> Vec<f32> {
    let frames = data.len() / CHANNELS;
    let mut out = data.to_vec();
    for c in 0..CHANNELS {
        let known: Vec<usize> = (0..frames).filter(|&t| mask[t * CHANNELS + c] > 0.5).collect();
        let (Some(&first), Some(&last)) = (known.first(), known.last()) else { continue };
        let at = |t: usize| data[t * CHANNELS + c];
        for t in 0..first {
            out[t * CHANNELS + c] = at(first);
        }
        for t in last + 1..frames {
            out[t * CHANNELS + c] = at(last);
        }
        for pair in known.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            for t in a + 1..b {
                let w = (t - a) as f32 / (b - a) as f32;
                out[t * CHANNELS + c] = at(a) * (1.0 - w) + at(b) * w;
            }
        }
    }
    out
}

/// Each channel averaged over the frames within `radius` of each frame: the plain answer to noise
/// on every value (unbiased for dropout, whose kept values are rescaled by 1/(1 − rate)).
pub fn smooth(data: &[f32], radius: usize) -> Vec<f32> {
    let frames = data.len() / CHANNELS;
    (0..frames)
        .flat_map(|t| {
            let (lo, hi) = (t.saturating_sub(radius), (t + radius + 1).min(frames));
            (0..CHANNELS).map(move |c| (lo..hi).map(|u| data[u * CHANNELS + c]).sum::<f32>() / (hi - lo) as f32)
        })
        .collect()
}
