//! The training set's random augmentations, drawn from a seed: arm mixing, reversal, tempo,
//! shoulder turns, bone lengths and turning.

use glam::{Quat, Vec3};

use crate::canonical::{self, JOINTS};

/// Arm mixing for one clip version: the donor it takes its arms from, if any
/// ([`CanonicalMotion::with_arms_of`](super::CanonicalMotion::with_arms_of)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmDonor {
    /// Among the `donors` given to [`arm_donor`].
    pub index: usize,
    /// The donor's mirror image rather than the donor.
    pub mirrored: bool,
    /// Where in the donor to start, as a fraction of its length, in [0, 1).
    pub start: f32,
}

/// Whether a clip version takes another's arms, with probability `fraction`, and whose, all drawn
/// from `seed`: one of `donors` clips other than `own` (its own index among them, if it is one).
pub fn arm_donor(fraction: f32, seed: u64, own: Option<usize>, donors: usize) -> Option<ArmDonor> {
    let others = donors - usize::from(own.is_some_and(|o| o < donors));
    if others == 0 || unit(seed, 1) >= fraction {
        return None;
    }
    let pick = ((unit(seed, 2) * others as f32) as usize).min(others - 1);
    let index = if own.is_some_and(|o| pick >= o) { pick + 1 } else { pick };
    Some(ArmDonor { index, mirrored: unit(seed, 3) < 0.5, start: unit(seed, 4) })
}

/// Whether a clip version plays backwards for reversal augmentation, with probability `fraction`,
/// drawn from `seed`.
pub fn plays_backwards(fraction: f32, seed: u64) -> bool {
    unit(seed, 1) < fraction
}

/// A playback rate drawn by `seed` from [1 / (1 + amount), 1 + amount], evenly in its logarithm, so
/// that as many clips slow down as speed up, and by as much.
pub fn tempo_rate(amount: f32, seed: u64) -> f32 {
    (1.0 + amount).powf(2.0 * unit(seed, 2) - 1.0)
}

/// The turns of the two shoulders for shoulder augmentation
/// ([`CanonicalMotion::with_shoulders_turned`](super::CanonicalMotion::with_shoulders_turned)), drawn from `seed`: each about an axis drawn evenly
/// over the sphere, by an angle drawn evenly from [0, `max_degrees`], left and right on their own.
pub fn shoulder_turns(max_degrees: f32, seed: u64) -> [Quat; 2] {
    std::array::from_fn(|side| {
        let key = 16 + 3 * side as u64;
        let z = 2.0 * unit(seed, key) - 1.0;
        let around = std::f32::consts::TAU * unit(seed, key + 1);
        let flat = (1.0 - z * z).max(0.0).sqrt();
        let axis = Vec3::new(flat * around.cos(), flat * around.sin(), z);
        Quat::from_axis_angle(axis.normalize_or(Vec3::Y), max_degrees.to_radians() * unit(seed, key + 2))
    })
}

/// Canonical bone lengths, each scaled by a factor drawn uniformly from [1 − amount, 1 + amount]
/// by `seed`: a plausible other body for length augmentation. A left bone and its right mirror
/// take the same factor, so the body stays symmetric (a limb is longer on both sides).
pub fn jittered_bone_lengths(amount: f32, seed: u64) -> [f32; JOINTS] {
    std::array::from_fn(|j| {
        // The factor of the bone's left/right pair: the lower of the two joint indices keys it.
        let key = j.min(canonical::MIRROR[j]) as u64;
        canonical::bone_length(j) * (1.0 + amount * (2.0 * unit(seed, key) - 1.0))
    })
}

/// Extra turning for turning augmentation ([`CanonicalMotion::turned`](super::CanonicalMotion::turned)), radians per frame for
/// `frames` frames `frame_time` seconds apart: a sine wave in time whose period is 2 to 6 s, whose
/// phase is anything and whose peak is `peak` radians per second times a factor in [0, 1], all
/// drawn from `seed`. So one clip turns left and right by turns, at up to `peak`, and clips
/// differ in how fast.
pub fn turning_rates(peak: f32, seed: u64, frames: usize, frame_time: f64) -> Vec<f32> {
    let height = peak * unit(seed, 1) * frame_time as f32;
    let period = 2.0 + 4.0 * f64::from(unit(seed, 2));
    let phase = std::f64::consts::TAU * f64::from(unit(seed, 3));
    (0..frames)
        .map(|f| height * (std::f64::consts::TAU * f as f64 * frame_time / period + phase).sin() as f32)
        .collect()
}

/// A number in [0, 1) from `seed` and `key` (SplitMix64's finaliser).
fn unit(seed: u64, key: u64) -> f32 {
    let mut z = seed ^ key.wrapping_mul(0x9e3779b97f4a7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}
