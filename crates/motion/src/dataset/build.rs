//! Datasets built from clips: each file's windows, with its mirror image and the training files'
//! augmentations, the split by file name, and the training windows' normalisation.

use std::path::{Path, PathBuf};

use super::{Dataset, FileEntry, PrepareOptions, stable_hash};
use crate::clip::Clip;
use crate::retarget::CanonicalMotion;
use crate::window::{Normalisation, windows};

fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// A stable 64-bit hash of a file name (a hash of a name, not a random stream: the engine's one
/// SplitMix64 is manifold_core::rng, which this crate does not depend on).
fn name_hash(name: &str) -> u64 {
    stable_hash(name.bytes())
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

/// The joint map [`synthetic`] records for its walks, which are on the canonical skeleton.
pub const SYNTHETIC_MAP: &str = "canonical";
