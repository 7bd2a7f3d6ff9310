//! Training windows (spec §1.3 step 13) and the normalisation statistics (spec §1.4).

use crate::features::{Features, Quirks};
use crate::layout::{self, CHANNELS};

/// Window length and step, in frames: 240 and 120 (4 s, half overlapping) by default.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Windowing {
    pub window: usize,
    pub step: usize,
}

impl Default for Windowing {
    fn default() -> Self {
        Windowing { window: 240, step: 120 }
    }
}

/// One window, (CHANNELS, window) channel-major, as the networks take it.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// First feature frame of the clip in the window (before padding).
    pub start: usize,
    pub data: Vec<f32>,
}

/// Window start frames for a clip of `frames` feature frames.
///
/// - [`Quirks::Original`]: `range(0, frames − window/8, step)`; a window running past the end is short
///   and gets padded, and a clip under window/8 frames gives none.
/// - [`Quirks::Corrected`]: full windows every `step` frames, plus one ending at the last frame when
///   the steps miss the tail; a clip shorter than one window gives one padded window.
pub fn starts(frames: usize, windowing: Windowing, quirks: Quirks) -> Vec<usize> {
    let Windowing { window, step } = windowing;
    let step = step.max(1);
    match quirks {
        Quirks::Original => (0..frames.saturating_sub(window / 8)).step_by(step).collect(),
        Quirks::Corrected if frames <= window => vec![0],
        Quirks::Corrected => {
            let mut s: Vec<usize> = (0..=frames - window).step_by(step).collect();
            if s.last().is_some_and(|&last| last + window < frames) {
                s.push(frames - window);
            }
            s
        }
    }
}

/// The clip's windows. A short one is padded by repeating its first and last frames,
/// `(w−n)/2 + (w−n)%2` before and `(w−n)/2` after, with the root motion of padded frames zero (the
/// character stands still there) and contacts copied.
pub fn windows(features: &Features, windowing: Windowing, quirks: Quirks) -> Vec<Window> {
    let frames = features.frames();
    let w = windowing.window;
    starts(frames, windowing, quirks)
        .into_iter()
        .map(|start| {
            let end = (start + w).min(frames);
            let n = end - start;
            let before = (w - n) / 2 + (w - n) % 2;
            let mut data = vec![0.0f32; CHANNELS * w];
            for t in 0..w {
                let source = (start + t.saturating_sub(before)).min(end - 1);
                let padded = t < before || t >= before + n;
                for (c, &value) in features.frame(source).iter().enumerate() {
                    let root = layout::ROOT_MOTION.contains(&c);
                    data[c * w + t] = if padded && root { 0.0 } else { value };
                }
            }
            Window { start, data }
        })
        .collect()
}

/// Per-channel mean and the pooled, re-weighted std of spec §1.4.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalisation {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Normalisation {
    /// Statistics of windows `(N, CHANNELS, frames)`:
    /// - mean: per channel; then 0 on the root motion channels and 0.5 on the contacts;
    /// - std: one scalar over every value, then 0.9× on the foot joints, 0.9× the pooled std of vx, vz
    ///   on those two, 0.9× the std of the yaw velocity on it, and 0.5 on the contacts.
    pub fn of(windows: &[f32], frames: usize) -> Normalisation {
        let list: Vec<&[f32]> = windows.chunks_exact(CHANNELS * frames).collect();
        Normalisation::of_windows(&list, frames)
    }

    /// [`Normalisation::of`] over windows held apart, each `(CHANNELS, frames)`.
    pub fn of_windows(windows: &[&[f32]], frames: usize) -> Normalisation {
        let n = windows.len();
        let row = |w: usize, c: usize| &windows[w][c * frames..(c + 1) * frames];
        let mut sum = [0.0f64; CHANNELS];
        for w in 0..n {
            for (c, s) in sum.iter_mut().enumerate() {
                *s += row(w, c).iter().map(|&x| f64::from(x)).sum::<f64>();
            }
        }
        let count = (n * frames).max(1) as f64;
        let mut mean: Vec<f64> = sum.iter().map(|s| s / count).collect();
        let std_of = |channels: &[usize]| {
            let values = || (0..n).flat_map(|w| channels.iter().map(move |&c| (w, c)));
            let total = (channels.len() * n * frames).max(1) as f64;
            let m = values().map(|(w, c)| row(w, c).iter().map(|&x| f64::from(x)).sum::<f64>()).sum::<f64>() / total;
            let var =
                values().map(|(w, c)| row(w, c).iter().map(|&x| (f64::from(x) - m).powi(2)).sum::<f64>()).sum::<f64>()
                    / total;
            var.sqrt()
        };
        let all: Vec<usize> = (0..CHANNELS).collect();
        let pooled = std_of(&all);
        let mut std = vec![pooled; CHANNELS];
        for c in layout::foot_channels() {
            std[c] = 0.9 * pooled;
        }
        let velocity: Vec<usize> = layout::ROOT_VELOCITY.collect();
        let v = 0.9 * std_of(&velocity);
        for c in layout::ROOT_VELOCITY {
            std[c] = v;
        }
        std[layout::ROOT_YAW] = 0.9 * std_of(&[layout::ROOT_YAW]);
        for c in layout::CONTACTS {
            std[c] = 0.5;
            mean[c] = 0.5;
        }
        for c in layout::ROOT_MOTION {
            mean[c] = 0.0;
        }
        // A constant channel (all zero, as on synthetic data) would divide by zero.
        let std = std.into_iter().map(|s| if s > 1e-8 { s } else { 1.0 }).collect::<Vec<f64>>();
        Normalisation { mean: mean.iter().map(|&x| x as f32).collect(), std: std.iter().map(|&x| x as f32).collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_starts_follow_both_rules() {
        let w = Windowing::default();
        assert_eq!(starts(250, w, Quirks::Original), vec![0, 120]);
        assert_eq!(starts(20, w, Quirks::Original), Vec::<usize>::new());
        assert_eq!(starts(250, w, Quirks::Corrected), vec![0, 10]);
        assert_eq!(starts(480, w, Quirks::Corrected), vec![0, 120, 240]);
        assert_eq!(starts(100, w, Quirks::Corrected), vec![0]);
    }
}
