//! Datasets: many BVH files to training windows with their normalisation, in one safetensors file.
//!
//! | tensor | dtype | shape | content |
//! |---|---|---|---|
//! | `windows` | F32 | (N, 73, window) | features, unnormalised |
//! | `mean`, `std` | F32 | (73,) | spec §1.4 statistics of the training windows |
//! | `window_file` | I32 | (N,) | index into the `files` metadata list |
//! | `window_start` | I32 | (N,) | first feature frame of the window in its clip |
//! | `window_mirrored` | U8 | (N,) | 1 for left/right mirrored copies |
//! | `window_split` | U8 | (N,) | 0 training, 1 validation; split by source file |
//!
//! Metadata (strings): `format`, `frame_rate`, `window`, `step`, `quirks`, `mirror`, and `files`, a
//! JSON list with each file's path, joint map, scale, unit, frame counts and split.

use std::path::PathBuf;

use crate::error::{Error, Result};
use crate::features::Quirks;
use crate::layout::CHANNELS;
use crate::retarget::{Proportions, SkeletonChoice};
use crate::window::Windowing;

mod build;
mod file;

pub use build::{SYNTHETIC_MAP, held_out_by_name, prepare, synthetic};
pub use file::{parse, read, write};

pub const FORMAT: &str = "manifold-dataset-1";

#[derive(Clone, Debug)]
pub struct PrepareOptions {
    pub skeleton: SkeletonChoice,
    pub fps: f64,
    pub windowing: Windowing,
    pub quirks: Quirks,
    pub proportions: Proportions,
    pub mirror: bool,
    /// Fraction of source files held out for validation.
    pub validation: f64,
    /// Files whose name contains one of these also go to validation, whatever their hash: a style
    /// or a motion left out of training to measure how the manifold carries to it.
    pub hold_out: Vec<String>,
    /// Per-bone length augmentation of the training windows: each training clip, and its mirror
    /// image, gets every bone at its canonical length times a factor in [1 − a, 1 + a], drawn from
    /// its file name ([`crate::retarget::jittered_bone_lengths`]). 0 is off; validation windows are
    /// never jittered.
    pub bone_jitter: f32,
    /// Turning augmentation: each training clip, and its mirror image, turned by extra turning
    /// that swings left and right at up to this many degrees per second
    /// ([`crate::retarget::turning_rates`], drawn from its file name), so that the manifold sees
    /// every pose turning, standing as well as walking. 0 is off; validation windows never turn.
    pub turning: f32,
    /// The weight of the root-motion channels (velocity and turning) in the training loss,
    /// against the original system's normalisation: their deviations are divided by its square
    /// root. 1 keeps the spec §1.4 deviations; the windows themselves do not change.
    pub root_weight: f32,
    /// Arm mixing: this fraction of the training clips, and of their mirror images, take the arms
    /// of another training clip ([`crate::retarget::arm_donor`], drawn from the file name), so that
    /// the manifold sees arms and legs in combinations no capture holds. 0 is off; validation
    /// windows keep their own arms.
    pub arm_mix: f32,
    /// Reversal augmentation: this fraction of the training clips, and of their mirror images, play
    /// backwards ([`crate::retarget::CanonicalMotion::reversed`], drawn from the file name), so
    /// that the root motion's directions balance: in a capture that mostly walks forward, the root
    /// velocity's mean is a walk forward, and a manifold trained on it walks poses it does not know
    /// forward (README, "Transfer to another lab"). 0 is off; validation windows play as captured.
    pub reverse: f32,
    /// Tempo augmentation: each training clip, and its mirror image, plays at a rate drawn from its
    /// file name in [1 / (1 + a), 1 + a] ([`crate::retarget::tempo_rate`],
    /// [`crate::retarget::CanonicalMotion::at_tempo`]), so that the manifold sees each motion faster
    /// and slower than its performer did it. 0 is off; validation windows play as captured.
    pub tempo: f32,
    /// Shoulder augmentation: each training clip, and its mirror image, with each shoulder placed
    /// otherwise on the chest, the bone from Neck1 to it turned by up to this many degrees in the
    /// torso's frame ([`crate::retarget::shoulder_turns`], drawn from its file name,
    /// [`crate::retarget::CanonicalMotion::with_shoulders_turned`]), so that the manifold does not
    /// learn one rig's shoulders. 0 is off; validation windows keep theirs.
    pub shoulder_jitter: f32,
}

impl Default for PrepareOptions {
    fn default() -> Self {
        PrepareOptions {
            skeleton: SkeletonChoice::Auto,
            fps: crate::clip::MODEL_FPS,
            windowing: Windowing::default(),
            quirks: Quirks::Corrected,
            proportions: Proportions::CanonicalPelvis,
            mirror: false,
            validation: 0.1,
            hold_out: Vec::new(),
            bone_jitter: 0.0,
            turning: 0.0,
            root_weight: 1.0,
            arm_mix: 0.0,
            reverse: 0.0,
            tempo: 0.0,
            shoulder_jitter: 0.0,
        }
    }
}

/// One source file of a dataset.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FileEntry {
    pub path: String,
    pub joint_map: String,
    /// Canonical units per source unit.
    pub scale: f32,
    pub unit_cm: f64,
    pub source_fps: f64,
    pub source_frames: usize,
    /// Feature frames at the dataset rate.
    pub frames: usize,
    pub windows: usize,
    pub validation: bool,
}

#[derive(Clone, Debug, Default)]
pub struct Dataset {
    pub frame_rate: f64,
    pub window: usize,
    pub step: usize,
    pub quirks: String,
    /// `canonical` or `source` ([`Proportions`]); `source` for datasets from before it was recorded.
    pub proportions: String,
    /// [`PrepareOptions::bone_jitter`]; 0 for datasets from before it was recorded.
    pub bone_jitter: f32,
    /// [`PrepareOptions::turning`]; 0 for datasets from before it was recorded.
    pub turning: f32,
    /// [`PrepareOptions::root_weight`]; 1 for datasets from before it was recorded.
    pub root_weight: f32,
    /// [`PrepareOptions::arm_mix`]; 0 for datasets from before it was recorded.
    pub arm_mix: f32,
    /// [`PrepareOptions::reverse`]; 0 for datasets from before it was recorded.
    pub reverse: f32,
    /// [`PrepareOptions::tempo`]; 0 for datasets from before it was recorded.
    pub tempo: f32,
    /// [`PrepareOptions::shoulder_jitter`]; 0 for datasets from before it was recorded.
    pub shoulder_jitter: f32,
    pub mirror: bool,
    /// The [`features::VERSION`](crate::features::VERSION) of the build that computed the windows; 1
    /// for datasets from before it was recorded.
    pub features_version: u32,
    pub files: Vec<FileEntry>,
    /// (N, CHANNELS, window)
    pub windows: Vec<f32>,
    pub window_file: Vec<i32>,
    pub window_start: Vec<i32>,
    pub window_mirrored: Vec<u8>,
    pub window_split: Vec<u8>,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    /// Files that were left out, with the reason.
    pub skipped: Vec<(PathBuf, String)>,
    /// What files that were read do against the letter of the format (not stored).
    pub warnings: Vec<crate::error::BvhWarning>,
}

impl Dataset {
    /// No windows yet, with what `options` record, at `frame_rate`.
    fn empty(options: &PrepareOptions, frame_rate: f64) -> Dataset {
        Dataset {
            frame_rate,
            window: options.windowing.window,
            step: options.windowing.step,
            quirks: options.quirks.name().into(),
            proportions: options.proportions.name().into(),
            bone_jitter: options.bone_jitter,
            turning: options.turning,
            root_weight: options.root_weight,
            arm_mix: options.arm_mix,
            reverse: options.reverse,
            tempo: options.tempo,
            shoulder_jitter: options.shoulder_jitter,
            mirror: options.mirror,
            features_version: crate::features::VERSION,
            ..Dataset::default()
        }
    }

    pub fn len(&self) -> usize {
        self.window_file.len()
    }

    pub fn is_empty(&self) -> bool {
        self.window_file.is_empty()
    }

    pub fn window(&self, n: usize) -> &[f32] {
        let size = CHANNELS * self.window;
        &self.windows[n * size..(n + 1) * size]
    }

    /// A stable fingerprint of the normalisation, its mean and std bit for bit. A run fine-tuned on
    /// this dataset records it, since its checkpoint carries another dataset's normalisation.
    pub fn normalisation_fingerprint(&self) -> String {
        let bytes = self.mean.iter().chain(&self.std).flat_map(|v| v.to_le_bytes());
        format!("{:016x}", stable_hash(bytes))
    }

    /// Total feature frames and minutes of the files that made it in.
    pub fn frames_and_minutes(&self) -> (usize, f64) {
        let frames: usize = self.files.iter().map(|f| f.frames).sum();
        (frames, frames as f64 / self.frame_rate / 60.0)
    }
}

/// Every `.bvh` file under `inputs` (files as given, folders searched recursively), sorted.
pub fn collect_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack: Vec<PathBuf> = inputs.to_vec();
    while let Some(path) = stack.pop() {
        let meta = std::fs::metadata(&path).map_err(|source| Error::Io { path: path.clone(), source })?;
        if meta.is_dir() {
            let entries = std::fs::read_dir(&path).map_err(|source| Error::Io { path: path.clone(), source })?;
            for entry in entries.flatten() {
                let p = entry.path();
                let is_bvh = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh"));
                if p.is_dir() || is_bvh {
                    stack.push(p);
                }
            }
        } else {
            out.push(path);
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// FNV-1a of `bytes`, then two xor-shift-multiply rounds: the same value on every build and machine.
fn stable_hash(bytes: impl IntoIterator<Item = u8>) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h = (h ^ u64::from(b)).wrapping_mul(0x100000001b3);
    }
    h ^= h >> 30;
    h = h.wrapping_mul(0xbf58476d1ce4e5b9);
    h ^= h >> 27;
    h
}
