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

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::clip::Clip;
use crate::error::{Error, Result};
use crate::features::Quirks;
use crate::layout::CHANNELS;
use crate::retarget::{CanonicalMotion, Proportions, SkeletonChoice};
use crate::window::{Normalisation, Windowing, windows};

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

fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// A stable 64-bit hash of a file name (a hash of a name, not a random stream: the engine's one
/// SplitMix64 is manifold_core::rng, which this crate does not depend on).
fn name_hash(name: &str) -> u64 {
    stable_hash(name.bytes())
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

/// Whether `path`'s file name contains one of `hold_out` (`PrepareOptions::hold_out`).
pub fn held_out_by_name(path: &Path, hold_out: &[String]) -> bool {
    let name = file_name(path);
    hold_out.iter().any(|pattern| name.contains(pattern.as_str()))
}

/// Whether a file goes to validation: a stable hash of its file name, so splits do not change when
/// files are added or folders move, or a name that contains one of `hold_out`. At least one file is
/// held out when there are two or more.
fn validation_files(files: &[PathBuf], fraction: f64, hold_out: &[String]) -> Vec<bool> {
    let hashes: Vec<f64> =
        files.iter().map(|p| (name_hash(&file_name(p)) >> 11) as f64 / (1u64 << 53) as f64).collect();
    let mut split: Vec<bool> = hashes.iter().map(|&h| h < fraction).collect();
    for (held, path) in split.iter_mut().zip(files) {
        *held |= held_out_by_name(path, hold_out);
    }
    if files.len() >= 2 && fraction > 0.0 && !split.contains(&true) {
        let lowest = hashes.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(i, _)| i);
        split[lowest] = true;
    }
    split
}

/// Reads, retargets and windows every file. Files that fail are listed in `skipped` with the reason;
/// `progress` is called after each file is read.
pub fn prepare(files: &[PathBuf], options: &PrepareOptions, mut progress: impl FnMut(&Path)) -> Dataset {
    let mut data = Dataset::empty(options, options.fps);
    let validation = validation_files(files, options.validation, &options.hold_out);
    // Arm mixing draws on the training clips of the whole set, so it reads every body before it
    // windows any; without it each file is windowed as it is read, and its motion dropped.
    let mixing = options.arm_mix > 0.0;
    let mut read = Vec::new();
    for (path, &held_out) in files.iter().zip(&validation) {
        match Clip::load(path, &options.skeleton, options.fps) {
            Ok(clip) => {
                data.warnings.extend(clip.warnings.iter().cloned());
                let entry = FileEntry {
                    path: path.to_string_lossy().into_owned(),
                    joint_map: clip.binding.map.name.clone(),
                    scale: clip.binding.scale,
                    unit_cm: clip.binding.map.unit_cm,
                    source_fps: clip.source.fps(),
                    source_frames: clip.source.frames(),
                    frames: 0,
                    windows: 0,
                    validation: held_out,
                };
                let body = clip.canonical.in_proportions(options.proportions);
                if mixing {
                    read.push((path, entry, body));
                } else {
                    add_file(&mut data, options, path, entry, &body, ArmDonors { bodies: &[], own: None });
                }
            }
            Err(e) => data.skipped.push((path.clone(), e.to_string())),
        }
        progress(path);
    }
    let donors = Donors::new(read.iter().map(|(_, entry, body)| (body, entry.validation)));
    for (n, (path, entry, body)) in read.iter().enumerate() {
        add_file(&mut data, options, path, entry.clone(), body, donors.for_clip(n));
    }
    data.skipped.sort_by(|a, b| a.0.cmp(&b.0));
    finish(&mut data, options.root_weight);
    data
}

/// The windows of one file's `body` appended with its `entry`, or the file listed as skipped when
/// it is too short for a window.
fn add_file(
    data: &mut Dataset,
    options: &PrepareOptions,
    path: &Path,
    entry: FileEntry,
    body: &CanonicalMotion,
    donors: ArmDonors<'_>,
) {
    let index = data.files.len() as i32;
    let (count, frames) = add_windows(data, options, body, index, entry.validation, &file_name(path), donors);
    if count == 0 {
        let (w, quirks) = (options.windowing.window, options.quirks.name());
        let why = format!("{frames} feature frames give no {w}-frame window under the {quirks} quirks");
        data.skipped.push((path.to_path_buf(), why));
    } else {
        data.files.push(FileEntry { frames, windows: count, ..entry });
    }
}

/// The training clips that arm mixing draws on, for each clip of a set.
struct Donors<'a> {
    bodies: Vec<&'a CanonicalMotion>,
    /// Each clip's own index among `bodies`, if it trains.
    own: Vec<Option<usize>>,
}

impl<'a> Donors<'a> {
    /// From every clip of a set, with whether it is held out for validation.
    fn new(clips: impl Iterator<Item = (&'a CanonicalMotion, bool)>) -> Self {
        let (mut bodies, mut own) = (Vec::new(), Vec::new());
        for (body, held_out) in clips {
            own.push((!held_out).then_some(bodies.len()));
            if !held_out {
                bodies.push(body);
            }
        }
        Donors { bodies, own }
    }

    /// What clip `n` may take its arms from: the others that train.
    fn for_clip(&self, n: usize) -> ArmDonors<'_> {
        ArmDonors { bodies: &self.bodies, own: self.own[n] }
    }
}

/// The training clips one clip may take its arms from, and its own index among them if it is one.
#[derive(Clone, Copy)]
struct ArmDonors<'a> {
    bodies: &'a [&'a CanonicalMotion],
    own: Option<usize>,
}

/// Windows of `motion` (and of its mirror image, with `options.mirror`) appended under file `index`.
/// When the file trains, each version may take the arms of one of `donors` (`options.arm_mix`),
/// then gets its own jittered body (`options.bone_jitter`) and shoulders
/// (`options.shoulder_jitter`), is turned (`options.turning`), may play backwards
/// (`options.reverse`) and plays at another tempo (`options.tempo`); `name` seeds all six.
/// Returns the window count and the feature frames.
fn add_windows(
    data: &mut Dataset,
    options: &PrepareOptions,
    motion: &CanonicalMotion,
    index: i32,
    held_out: bool,
    name: &str,
    donors: ArmDonors<'_>,
) -> (usize, usize) {
    let mut versions = vec![(motion.clone(), 0u8)];
    if options.mirror {
        versions.push((motion.mirrored(), 1));
    }
    let (mut count, mut frames) = (0, 0);
    for (motion, mirrored) in versions {
        let motion = if held_out { motion } else { augmented(motion, mirrored, options, name, &donors) };
        let features = crate::features::extract(&motion, options.quirks);
        frames = features.frames();
        for window in windows(&features, options.windowing, options.quirks) {
            data.windows.extend_from_slice(&window.data);
            data.window_file.push(index);
            data.window_start.push(window.start as i32);
            data.window_mirrored.push(mirrored);
            data.window_split.push(u8::from(held_out));
            count += 1;
        }
    }
    (count, frames)
}

/// A training version of `motion` (a mirror image where `mirrored` is 1) with the augmentations
/// `options` ask for, in order: another clip's arms, its own jittered bones and turned shoulders,
/// turning, backwards and another tempo. Each draws from its own stream of `name` and `mirrored`.
fn augmented(
    motion: CanonicalMotion,
    mirrored: u8,
    options: &PrepareOptions,
    name: &str,
    donors: &ArmDonors<'_>,
) -> CanonicalMotion {
    use crate::retarget::{
        arm_donor, jittered_bone_lengths, plays_backwards, shoulder_turns, tempo_rate, turning_rates,
    };
    // The jitter's stream is the name's own; the others are "arms", "shld", "turn", "back" and
    // "tmpo" in ASCII.
    let seed = |stream: u64| name_hash(name) ^ u64::from(mirrored) ^ stream;
    let mut motion = motion;
    if let Some(donor) = arm_donor(options.arm_mix, seed(0x6172_6d73), donors.own, donors.bodies.len()) {
        let body = donors.bodies[donor.index];
        let start = (donor.start * body.frames() as f32) as usize;
        motion = if donor.mirrored {
            motion.with_arms_of(&body.mirrored(), start)
        } else {
            motion.with_arms_of(body, start)
        };
    }
    if options.bone_jitter > 0.0 {
        motion = motion.with_bone_lengths(&jittered_bone_lengths(options.bone_jitter, seed(0)));
    }
    if options.shoulder_jitter > 0.0 {
        motion = motion.with_shoulders_turned(shoulder_turns(options.shoulder_jitter, seed(0x7368_6c64)));
    }
    if options.turning > 0.0 {
        let rates = turning_rates(options.turning.to_radians(), seed(0x7475_726e), motion.frames(), motion.frame_time);
        motion = motion.turned(&rates);
    }
    if plays_backwards(options.reverse, seed(0x6261_636b)) {
        motion = motion.reversed();
    }
    if options.tempo > 0.0 {
        motion = motion.at_tempo(tempo_rate(options.tempo, seed(0x746d_706f)));
    }
    motion
}

/// The normalisation of the training windows (of all windows, when none are held for training), the
/// root motion weighted by `root_weight` ([`PrepareOptions::root_weight`]).
fn finish(data: &mut Dataset, root_weight: f32) {
    let mut train: Vec<&[f32]> =
        (0..data.len()).filter(|&n| data.window_split[n] == 0).map(|n| data.window(n)).collect();
    if train.is_empty() {
        train = (0..data.len()).map(|n| data.window(n)).collect();
    }
    let stats = Normalisation::of_windows(&train, data.window);
    data.mean = stats.mean;
    data.std = stats.std;
    for c in crate::layout::ROOT_MOTION {
        data.std[c] /= root_weight.sqrt();
    }
}

/// The embedded synthetic locomotion set ([`crate::synth::locomotion_set`]) as a dataset, every fifth
/// clip held out for validation.
pub fn synthetic(options: &PrepareOptions) -> Dataset {
    let mut data = Dataset::empty(options, crate::clip::MODEL_FPS);
    let clips: Vec<_> = crate::synth::locomotion_set()
        .into_iter()
        .enumerate()
        .map(|(i, (name, clip))| (name, i % 5 == 2, clip.motion.in_proportions(options.proportions)))
        .collect();
    let donors = Donors::new(clips.iter().map(|(_, held_out, body)| (body, *held_out)));
    for (n, (name, held_out, body)) in clips.iter().enumerate() {
        let (held_out, index) = (*held_out, data.files.len() as i32);
        let (count, frames) = add_windows(&mut data, options, body, index, held_out, name, donors.for_clip(n));
        data.files.push(FileEntry {
            path: name.clone(),
            joint_map: SYNTHETIC_MAP.into(),
            scale: 1.0,
            unit_cm: 5.644,
            source_fps: crate::clip::MODEL_FPS,
            source_frames: body.frames(),
            frames,
            windows: count,
            validation: held_out,
        });
    }
    finish(&mut data, options.root_weight);
    data
}

fn bytes<T: bytemuck::Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// The joint map [`synthetic`] records for its walks, which are on the canonical skeleton.
pub const SYNTHETIC_MAP: &str = "canonical";

/// Writes the dataset atomically.
pub fn write(data: &Dataset, path: &Path) -> Result<()> {
    let fail = |problem: String| Error::Dataset { path: path.into(), problem };
    let n = data.len();
    let view = |dtype, shape: Vec<usize>, b| TensorView::new(dtype, shape, b).map_err(|e| fail(e.to_string()));
    let tensors = vec![
        ("windows", view(Dtype::F32, vec![n, CHANNELS, data.window], bytes(&data.windows))?),
        ("mean", view(Dtype::F32, vec![CHANNELS], bytes(&data.mean))?),
        ("std", view(Dtype::F32, vec![CHANNELS], bytes(&data.std))?),
        ("window_file", view(Dtype::I32, vec![n], bytes(&data.window_file))?),
        ("window_start", view(Dtype::I32, vec![n], bytes(&data.window_start))?),
        ("window_mirrored", view(Dtype::U8, vec![n], &data.window_mirrored)?),
        ("window_split", view(Dtype::U8, vec![n], &data.window_split)?),
    ];
    let files = serde_json::to_string(&data.files).map_err(|e| fail(e.to_string()))?;
    let metadata = HashMap::from([
        ("format".to_string(), FORMAT.to_string()),
        ("frame_rate".into(), data.frame_rate.to_string()),
        ("window".into(), data.window.to_string()),
        ("step".into(), data.step.to_string()),
        ("quirks".into(), data.quirks.clone()),
        ("proportions".into(), data.proportions.clone()),
        ("bone_jitter".into(), data.bone_jitter.to_string()),
        ("turning".into(), data.turning.to_string()),
        ("reverse".into(), data.reverse.to_string()),
        ("tempo".into(), data.tempo.to_string()),
        ("shoulder_jitter".into(), data.shoulder_jitter.to_string()),
        ("root_weight".into(), data.root_weight.to_string()),
        ("arm_mix".into(), data.arm_mix.to_string()),
        ("mirror".into(), data.mirror.to_string()),
        ("channels".into(), CHANNELS.to_string()),
        (crate::features::VERSION_KEY.into(), data.features_version.to_string()),
        ("files".into(), files),
    ]);
    crate::fsutil::replace_with(path, |tmp| {
        safetensors::tensor::serialize_to_file(tensors, Some(metadata), tmp).map_err(|e| match e {
            safetensors::SafeTensorError::IoError(source) => source,
            other => std::io::Error::other(other.to_string()),
        })?;
        // The same windows and metadata, the same bytes.
        crate::fsutil::sort_safetensors_header_of(tmp)
    })
    .map_err(|source| Error::Io { path: path.into(), source })
}

/// Reads a dataset written by [`write()`].
pub fn read(path: &Path) -> Result<Dataset> {
    let buffer = std::fs::read(path).map_err(|source| Error::Io { path: path.into(), source })?;
    parse(&buffer, path)
}

/// A dataset from the bytes of a file; `path` names it in errors. Every size is checked against the
/// bytes present before anything is allocated from it.
pub fn parse(buffer: &[u8], path: &Path) -> Result<Dataset> {
    let meta = Metadata::read(buffer, path)?;
    let tensors = SafeTensors::deserialize(buffer).map_err(|e| meta.fail(e.to_string()))?;
    let get = |name: &str, dtype: Dtype| {
        let t = tensors.tensor(name).map_err(|e| meta.fail(format!("tensor `{name}`: {e}")))?;
        if t.dtype() != dtype {
            return Err(meta.fail(format!("tensor `{name}` is {:?}, expected {dtype:?}", t.dtype())));
        }
        Ok(t.data().to_vec())
    };
    let f32s = |b: Vec<u8>| b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect::<Vec<_>>();
    let i32s = |b: Vec<u8>| b.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect::<Vec<_>>();
    let frame_rate = meta.frame_rate()?;
    let proportions = meta.proportions()?;
    let features_version =
        crate::features::read_version(meta.get(crate::features::VERSION_KEY)).map_err(|p| meta.fail(p))?;
    let bone_jitter = meta.optional("bone_jitter", 0.0, |a| (0.0..1.0).contains(&a), "a fraction in [0, 1)")?;
    let turning =
        meta.optional("turning", 0.0, |a| a.is_finite() && a >= 0.0, "a rate of 0 or more degrees a second")?;
    let root_weight = meta.optional("root_weight", 1.0, |w| w.is_finite() && w > 0.0, "a positive weight")?;
    let arm_mix = meta.optional("arm_mix", 0.0, |a| (0.0..=1.0).contains(&a), "a fraction in [0, 1]")?;
    let reverse = meta.optional("reverse", 0.0, |a| (0.0..=1.0).contains(&a), "a fraction in [0, 1]")?;
    let tempo = meta.optional("tempo", 0.0, |a| (0.0..=1.0).contains(&a), "an amount in [0, 1]")?;
    let shoulder_jitter =
        meta.optional("shoulder_jitter", 0.0, |a| (0.0..=45.0).contains(&a), "an angle in [0, 45] degrees")?;
    let files: Vec<FileEntry> = serde_json::from_str(meta.get("files").unwrap_or("[]"))
        .map_err(|e| meta.fail(format!("metadata `files`: {e}")))?;
    let data = Dataset {
        frame_rate,
        window: meta.count("window")?,
        step: meta.count("step")?,
        quirks: meta.get("quirks").unwrap_or_default().into(),
        proportions,
        bone_jitter,
        turning,
        root_weight,
        arm_mix,
        reverse,
        tempo,
        shoulder_jitter,
        mirror: meta.get("mirror") == Some("true"),
        features_version,
        files,
        windows: f32s(get("windows", Dtype::F32)?),
        window_file: i32s(get("window_file", Dtype::I32)?),
        window_start: i32s(get("window_start", Dtype::I32)?),
        window_mirrored: get("window_mirrored", Dtype::U8)?,
        window_split: get("window_split", Dtype::U8)?,
        mean: f32s(get("mean", Dtype::F32)?),
        std: f32s(get("std", Dtype::F32)?),
        skipped: Vec::new(),
        warnings: Vec::new(),
    };
    data.consistent().map_err(|p| meta.fail(p))?;
    Ok(data)
}

/// A dataset file's metadata, with the file's path for its errors.
struct Metadata<'a> {
    map: HashMap<String, String>,
    path: &'a Path,
}

impl<'a> Metadata<'a> {
    /// The metadata of the safetensors file in `buffer`, refused unless it is a Manifold dataset's.
    fn read(buffer: &[u8], path: &'a Path) -> Result<Self> {
        let fail = |problem: String| Error::Dataset { path: path.into(), problem };
        let (_, header) =
            SafeTensors::read_metadata(buffer).map_err(|e| fail(format!("not a safetensors file: {e}")))?;
        let meta = Metadata { map: header.metadata().clone().unwrap_or_default(), path };
        if meta.get("format") != Some(FORMAT) {
            return Err(fail(format!(
                "not a Manifold dataset (format `{}`); make one with `manifold prepare`",
                meta.get("format").unwrap_or("none")
            )));
        }
        Ok(meta)
    }

    fn fail(&self, problem: String) -> Error {
        Error::Dataset { path: self.path.into(), problem }
    }

    fn get(&self, key: &str) -> Option<&str> {
        self.map.get(key).map(String::as_str)
    }

    fn text(&self, key: &str) -> Result<&str> {
        self.get(key).ok_or_else(|| self.fail(format!("metadata `{key}` missing")))
    }

    fn count(&self, key: &str) -> Result<usize> {
        let v = self.text(key)?;
        v.parse::<usize>().map_err(|_| self.fail(format!("metadata `{key}` is {v:?}, not a whole number")))
    }

    fn frame_rate(&self) -> Result<f64> {
        let v = self.text("frame_rate")?;
        v.parse().map_err(|_| self.fail(format!("metadata `frame_rate` is {v:?}, not a number")))
    }

    /// The proportions' name, [`Proportions::Source`]'s where it is absent.
    fn proportions(&self) -> Result<String> {
        match self.get("proportions") {
            None => Ok(Proportions::Source.name().into()),
            Some(p) if Proportions::parse(p).is_some() => Ok(p.into()),
            Some(p) => {
                let known: Vec<String> = Proportions::ALL.iter().map(|p| format!("`{}`", p.name())).collect();
                let problem =
                    format!("metadata `proportions` is {p:?}; a dataset is in {} proportions", known.join(", "));
                Err(self.fail(problem))
            }
        }
    }

    /// A number that datasets from before it was recorded lack: `default` when absent.
    fn optional(&self, key: &str, default: f32, valid: fn(f32) -> bool, what: &str) -> Result<f32> {
        match self.get(key) {
            None => Ok(default),
            Some(text) => match text.parse::<f32>() {
                Ok(x) if valid(x) => Ok(x),
                _ => Err(self.fail(format!("metadata `{key}` is {text:?}, not {what}"))),
            },
        }
    }
}

impl Dataset {
    /// Whether the parts agree, so that every window, file index and statistic a reader takes is
    /// there: a file that parses but disagrees with itself is refused here rather than panicking in
    /// the trainer or the viewer.
    fn consistent(&self) -> std::result::Result<(), String> {
        let n = self.len();
        if self.window == 0 || self.step == 0 || !(self.frame_rate.is_finite() && self.frame_rate > 0.0) {
            return Err(format!(
                "window {}, step {} and frame rate {} must be positive",
                self.window, self.step, self.frame_rate
            ));
        }
        let values = n.checked_mul(CHANNELS * self.window);
        if values != Some(self.windows.len()) {
            return Err(format!(
                "{} window values for {n} windows of {CHANNELS} × {} frames",
                self.windows.len(),
                self.window
            ));
        }
        for (what, len) in [
            ("window_start", self.window_start.len()),
            ("window_mirrored", self.window_mirrored.len()),
            ("window_split", self.window_split.len()),
        ] {
            if len != n {
                return Err(format!("{what} has {len} entries for {n} windows"));
            }
        }
        if let Some(k) = (0..n).find(|&k| usize::try_from(self.window_file[k]).map_or(true, |f| f >= self.files.len()))
        {
            return Err(format!("window {k} names file {} of {}", self.window_file[k], self.files.len()));
        }
        if self.window_mirrored.iter().chain(&self.window_split).any(|&flag| flag > 1) {
            return Err("window_mirrored and window_split hold flags other than 0 and 1".into());
        }
        if self.mean.len() != CHANNELS || self.std.len() != CHANNELS {
            return Err(format!("{} means and {} deviations, expected {CHANNELS}", self.mean.len(), self.std.len()));
        }
        if !self.mean.iter().all(|m| m.is_finite()) || !self.std.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err("the normalisation holds a non-finite mean or a deviation that is not positive".into());
        }
        Ok(())
    }
}
