//! The whole path for one file: BVH → canonical motion at the model rate → features, and back.

use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::bvh;
use crate::canonical::JOINTS;
use crate::error::{BvhWarning, Error, Result};
use crate::features::{self, Features, Placement, Quirks};
use crate::ik::{self, Sweeps};
use crate::resample::resample;
use crate::retarget::{Binding, CanonicalMotion, Proportions, SkeletonChoice, to_canonical};
use crate::skeleton::{Motion, Skeleton};

/// The model frame rate of the original (120 fps captures, every second frame).
pub const MODEL_FPS: f64 = 60.0;

/// A BVH file read, bound to its joint map and brought to the canonical skeleton at `fps`.
#[derive(Clone, Debug)]
pub struct Clip {
    pub path: PathBuf,
    pub source: Motion,
    pub binding: Binding,
    pub canonical: CanonicalMotion,
    /// What the file does against the letter of the format that its reading accepted.
    pub warnings: Vec<BvhWarning>,
}

impl Clip {
    pub fn load(path: &Path, skeleton: &SkeletonChoice, fps: f64) -> Result<Clip> {
        let (source, warnings) = bvh::read_noting(path, bvh::Limits::default())?;
        Ok(Clip { warnings, ..Clip::from_motion(path, source, skeleton, fps)? })
    }

    pub fn from_motion(path: &Path, source: Motion, skeleton: &SkeletonChoice, fps: f64) -> Result<Clip> {
        let binding = skeleton.bind(&source, path)?;
        let resampled = resample(&source, fps);
        if resampled.frames() < 2 {
            // A clip of a few frames at a high rate may keep two at its own.
            let hint = if source.frames() >= 2 {
                let rate = source.fps();
                format!(
                    " (it has {} at its own {rate:.0} fps, which `retarget --fps {rate:.0}` reads)",
                    source.frames()
                )
            } else {
                String::new()
            };
            return Err(Error::Unusable {
                path: path.into(),
                problem: format!("{} frame(s) at {fps} fps; features need at least 2{hint}", resampled.frames()),
            });
        }
        let canonical = to_canonical(&resampled, &binding);
        if let Some(f) = canonical.positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::Unusable {
                path: path.into(),
                problem: format!(
                    "joint positions overflow at frame {}; offsets or translations are absurdly large",
                    f / JOINTS
                ),
            });
        }
        Ok(Clip { path: path.into(), source, binding, canonical, warnings: Vec::new() })
    }

    /// The features in the source's own proportions.
    pub fn features(&self, quirks: Quirks) -> Features {
        features::extract(&self.canonical, quirks)
    }

    /// The features in `proportions`.
    pub fn features_in(&self, quirks: Quirks, proportions: Proportions) -> Features {
        features::extract(&self.canonical.in_proportions(proportions), quirks)
    }
}

/// The turn `proportions` give the toes of `motion`, read on the rig `binding` maps at the model
/// rate (radians, [`CanonicalMotion::toe_turn`]). Put in a [`Placement`], the way back to world
/// space takes feet in the canonical shape to that rig's, so that a result put onto the rig stands
/// on its feet rather than the canonical ones. A rig of one frame, or one that never stands
/// flat-footed, is measured by its rest pose when that stands; with neither the turn is zero, as it
/// is in proportions that leave the feet alone.
pub fn toe_turn(motion: &Motion, binding: &Binding, proportions: Proportions) -> f32 {
    if proportions != Proportions::CanonicalPelvisFeet {
        return 0.0;
    }
    to_canonical(&resample(motion, MODEL_FPS), binding).in_proportions(proportions).toe_turn
}

/// The skeleton a motion goes back onto.
#[derive(Clone, Debug)]
pub struct Target {
    pub skeleton: Skeleton,
    pub binding: Binding,
    /// Where IK starts on the skeleton: the first frame of the file it came from, or every frame.
    pub start: Option<ik::Start>,
}

impl Target {
    /// The canonical 21-joint skeleton, in canonical units.
    pub fn canonical() -> Target {
        let skeleton = crate::canonical::skeleton();
        let mut indices = [None; JOINTS];
        for (j, index) in indices.iter_mut().enumerate().skip(1) {
            *index = Some(j - 1);
        }
        let binding = Binding {
            map: crate::retarget::JointMap::cmu(),
            indices,
            end_sites: [None; JOINTS],
            derived_sites: [None; JOINTS],
            scale: 1.0,
            found: None,
        };
        Target { skeleton, binding, start: None }
    }

    /// The skeleton `motion` was captured on, bound by `binding`: results go back onto it by IK. A
    /// joint whose offset is zero but whose position channels carry its bone (a rig exported with a
    /// rest pose that says nothing, as some Xsens and game exports are) takes its first frame's
    /// translation as its rest offset, so that the file written back has its bones in the rest pose
    /// too. Every other joint, and the root, is written back as it was read. IK starts from the first
    /// frame ([`ik::Start`]): the translations of joints with position channels, and the pose of
    /// joints no canonical joint settles, such as the fingers.
    pub fn of(motion: &Motion, binding: &Binding) -> Target {
        let mut skeleton = motion.skeleton.clone();
        if motion.frames() > 0 {
            let first = motion.local_translations(0);
            for (joint, &t) in skeleton.joints.iter_mut().zip(first) {
                // The root's offset is only where its translation starts from; it stays as written.
                if joint.parent.is_some() && joint.offset == Vec3::ZERO && joint.has_position() {
                    joint.offset = t;
                }
            }
        }
        Target { skeleton, binding: binding.clone(), start: ik::Start::first_frame(motion) }
    }

    /// The skeleton `motion` was captured on, as [`Target::of`], for a result that is `motion`
    /// changed frame for frame at `fps` (a reconstruction, an edit, a style transfer of it): what no
    /// canonical joint settles (the fingers, a prop, the head's turn, keyed bone lengths, a forearm's
    /// twist) follows `motion` frame by frame instead of holding its first frame.
    pub fn following(motion: &Motion, binding: &Binding, fps: f64) -> Target {
        Target::following_for(motion, binding, fps, usize::MAX)
    }

    /// As [`Target::following`] for the result's first `frames` frames at `fps`, then holding the
    /// last of them: for a result that is `motion` up to there and another clip after (a blend
    /// from `motion` into another). At least the first frame is followed.
    pub fn following_for(motion: &Motion, binding: &Binding, fps: f64, frames: usize) -> Target {
        let mut own = resample(motion, fps);
        let keep = frames.clamp(1, own.frames().max(1)) * own.skeleton.len();
        own.translations.truncate(keep);
        own.rotations.truncate(keep);
        Target { start: ik::Start::every_frame(&own), ..Target::of(motion, binding) }
    }
}

/// Gives `result` (on the skeleton `binding` binds) the turns that its IK left open, from the motion
/// it was made from: `source` (bound by `source_binding`, at the result's rate, frame for frame). A
/// joint that plays a canonical joint in both, and below which (its End Site included) the map
/// places nothing in the result, turns against its parent as the source's does against its own,
/// from the first frame on: the head, the toes, a hand whose index is derived. `retarget --onto
/// FILE` so keeps the capture's nods, toe bends and wrist turns, where IK held the result's
/// first-frame turn throughout. The two rigs' joints need not share axes: the turn is
/// carried through the way the two stand in the first frame, in the one world their frames share
/// (the result is placed where the source stood and faced). Past the source's last frame its last
/// holds.
pub fn carry_open_turns(result: &mut Motion, binding: &Binding, source: &Motion, source_binding: &Binding) {
    carry_open_turns_by(result, binding, source, source_binding, 0, |f| f, |_| 1.0);
}

/// [`carry_open_turns`] from result frame `from` on, each frame `f` after it taking the turn of the
/// source's frame `frame(f)` since `frame(from)` (clamped into the source), by `weight(f)` of the
/// way from the turn it has: for a result that is the source only from some frame, or in part
/// (`blend`'s B).
pub fn carry_open_turns_by(
    result: &mut Motion,
    binding: &Binding,
    source: &Motion,
    source_binding: &Binding,
    from: usize,
    frame: impl Fn(usize) -> usize,
    weight: impl Fn(usize) -> f32,
) {
    let (frames, joints) = (result.frames(), result.skeleton.len());
    if from >= frames || source.frames() == 0 {
        return;
    }
    let at = |f: usize| frame(f).min(source.frames() - 1);
    // Whether the map places anything below each joint, its own End Site included.
    let mut below = vec![false; joints];
    for &j in binding.end_sites.iter().flatten().filter(|&&j| j < joints) {
        below[j] = true;
    }
    for &j in binding.indices.iter().chain(&binding.end_sites).flatten().filter(|&&j| j < joints) {
        for a in result.skeleton.ancestors(j) {
            below[a] = true;
        }
    }
    let (result_up, source_up) = (binding.map.up.to_y_up(), source_binding.map.up.to_y_up());
    let (result_then, source_then) = (result.pose(from), source.pose(at(from)));
    for c in 1..JOINTS {
        let (Some(t), Some(s)) = (binding.indices[c], source_binding.indices[c]) else { continue };
        if result.skeleton.joints[t].rotation_order().count() != 3 || below[t] {
            continue;
        }
        // From the source joint's frame to the result's, as they stand at `from`.
        let across = (source_up * source_then.rotations[s]).inverse() * (result_up * result_then.rotations[t]);
        let (then, start) = (source.local_rotations(at(from))[s], result.local_rotations(from)[t]);
        for f in from + 1..frames {
            let turn = then.inverse() * source.local_rotations(at(f))[s];
            let carried = (start * across.inverse() * turn * across).normalize();
            let i = f * joints + t;
            result.rotations[i] = result.rotations[i].slerp(carried, weight(f).clamp(0.0, 1.0)).normalize();
        }
    }
}

/// World-space canonical joint positions of features, with `placement` put back.
pub fn world_positions(features: &Features) -> Vec<Vec3> {
    features::to_world(&features.data, features.placement, false)
}

/// How closely a motion that [`to_motion`] solved reaches what it was asked: per canonical joint
/// (`None` for those the target does not map; one an End Site plays counts), the mean distance
/// between the joint's target and the pose achieved, in the target's units. Features in other
/// proportions than the target's cannot be reached exactly; this is by how much they are not.
pub fn ik_fit(data: &[f32], placement: Placement, target: &Target, motion: &Motion) -> Vec<Option<f64>> {
    let world = features::to_world(data, placement, true);
    let binding = &target.binding;
    let achieved = binding.mapped_points(motion);
    let down = binding.map.up.to_y_up().inverse();
    let frames = (world.len() / JOINTS).min(motion.frames());
    (0..JOINTS)
        .map(|c| {
            achieved.get(c).copied().flatten()?;
            let sum: f64 = (0..frames)
                .filter_map(|f| {
                    let at = achieved[f * JOINTS + c]?;
                    Some(f64::from((down * (world[f * JOINTS + c] / binding.scale) - at).length()))
                })
                .sum();
            Some(sum / frames.max(1) as f64)
        })
        .collect()
}

/// Features back to a motion on `target`, by IK onto its skeleton. The motion has one frame more than
/// the features (see [`features::to_world`]), as many as the clip they came from.
pub fn to_motion(data: &[f32], frame_time: f64, placement: Placement, target: &Target) -> Result<Motion> {
    let world = features::to_world(data, placement, true);
    ik::solve(&world, frame_time, &target.skeleton, &target.binding, target.start.as_ref(), Sweeps::default())
}
