//! The whole path for one file: BVH → canonical motion at the model rate → features, and back.

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};

use crate::bvh;
use crate::canonical::JOINTS;
use crate::error::{BvhWarning, Error, Result};
use crate::features::{self, Features, Placement, Quirks};
use crate::ik::{self, Sweeps};
use crate::resample::resample;
use crate::retarget::{Binding, CanonicalMotion, Proportions, SkeletonChoice, to_canonical};
use crate::skeleton::{Motion, Skeleton};

mod turns;

use turns::one_rig;
pub use turns::{RestTurns, carry_open_turns, carry_open_turns_by, same_rig};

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

/// The turns `proportions` give the toes and the shoulders of `motion`, read on the rig `binding`
/// maps at the model rate ([`CanonicalMotion::toe_turn`], [`CanonicalMotion::shoulder_turn`]). Put
/// in a [`Placement`] ([`Turns::place`]), the way back to world space takes feet and shoulders in
/// the canonical shape to that rig's, so that a result put onto the rig stands on its feet and hangs
/// its arms from its shoulders rather than the canonical ones. A rig of one frame, or one that never
/// stands flat-footed, is measured for the feet by its rest pose when that stands; with neither the
/// toes' turn is zero, as it is in proportions that leave the feet alone. Shoulders that never hang
/// take no turn.
pub fn rig_turns(motion: &Motion, binding: &Binding, proportions: Proportions) -> Turns {
    if !proportions.canonical_feet() {
        return Turns::default();
    }
    let body = to_canonical(&resample(motion, MODEL_FPS), binding).in_proportions(proportions);
    Turns { toe: body.toe_turn, shoulder: body.shoulder_turn }
}

/// What a body's proportions turn on a rig ([`rig_turns`]): the toes about the ankles (radians) and
/// the shoulders in the chest.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Turns {
    pub toe: f32,
    pub shoulder: Quat,
}

impl Turns {
    /// `placement` with these turns to undo on the way back.
    pub fn place(self, placement: Placement) -> Placement {
        Placement { toe_turn: self.toe, shoulder_turn: self.shoulder, ..placement }
    }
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

    /// The skeleton of `motion`, a file to write onto, as [`Target::of`], for a result made from
    /// `input` (bound by `input_binding`) at `fps`, and where IK starts on it ([`Onto`]). Where the
    /// two are one rig ([`same_rig`]: another performer's or character's file of the same joints
    /// and axes), IK starts each frame from the input's rotations, keeping the target's bones (its
    /// first frame's translations), so that what the features leave open (a forearm's twist, the
    /// fingers, the head's turn) is the input's, frame for frame. Where they are two rigs whose
    /// rest poses stand alike ([`RestTurns`]), it starts each frame from the input's turns from its
    /// rest carried onto the file's rest. From the target's first frame instead, those hold the
    /// target file's first pose, turned as the input's turns since its first frame at best
    /// ([`carry_open_turns`]): Bandai-Namco clips onto the next file of theirs, its limbs' bones
    /// made 10 % shorter or longer, came back with every mapped joint 9.7° off their own
    /// rotations, the forearms 20.9° (3.6° and 10.9° so); cmu-daz's 6.1° (4.9°).
    pub fn onto(
        motion: &Motion,
        binding: &Binding,
        input: &Motion,
        input_binding: &Binding,
        fps: f64,
    ) -> (Target, Onto) {
        let target = Target::of(motion, binding);
        let Some(first) = &target.start else { return (target, Onto::FirstFrame) };
        let (rotations, onto) = if one_rig(&motion.skeleton, &input.skeleton, binding) {
            (resample(input, fps).rotations, Onto::OwnRig)
        } else if let Some(turns) = RestTurns::between(input, input_binding, &target.skeleton, binding) {
            (turns.carry(&resample(input, fps), &first.rotations), Onto::Rests)
        } else {
            return (target, Onto::FirstFrame);
        };
        let translations = first.translations.repeat(rotations.len() / motion.skeleton.len().max(1));
        (Target { start: Some(ik::Start { rotations, translations }), ..target }, onto)
    }

    /// The skeleton of `a`, for a result at `fps` that mixes `a` and `b` (bound by `bindings`),
    /// where the two are one rig ([`same_rig`]) or two whose rests stand alike ([`RestTurns`]);
    /// none otherwise. Its frame `f` takes frames `sources(f)` of the two at `fps`, `b`'s by
    /// `weight(f)`, for `frames` frames, the last holding after. IK starts each frame from the two
    /// frames' rotations mixed so (a slerp per joint), `b`'s carried onto `a`'s rest where it is
    /// another rig, with `a`'s bones, so that what the features leave open (the fingers, a
    /// forearm's twist, the head's turn) goes from `a`'s into `b`'s as the rest of the body does.
    /// Otherwise a result follows `a` for as long as it is `a`'s alone
    /// ([`Target::following_for`]), and its open turns are carried ([`carry_open_turns_by`]).
    pub fn mixing(
        (a, b): (&Motion, &Motion),
        (binding, b_binding): (&Binding, &Binding),
        fps: f64,
        frames: usize,
        sources: impl Fn(usize) -> (usize, usize),
        weight: impl Fn(usize) -> f32,
    ) -> Option<Target> {
        let (a_at, b_at) = (resample(a, fps), resample(b, fps));
        if a_at.frames() == 0 || b_at.frames() == 0 {
            return None;
        }
        let target = Target::of(a, binding);
        let turns = match one_rig(&a.skeleton, &b.skeleton, binding) {
            true => None,
            false => Some(RestTurns::between(b, b_binding, &target.skeleton, binding)?),
        };
        let mut start = ik::Start::default();
        for f in 0..frames.max(1) {
            let (i, k) = sources(f);
            let (i, k) = (i.min(a_at.frames() - 1), k.min(b_at.frames() - 1));
            let w = weight(f).clamp(0.0, 1.0);
            let ra = a_at.local_rotations(i);
            let rb = match &turns {
                None => b_at.local_rotations(k).to_vec(),
                Some(turns) => turns.carry_frame(&b_at.pose(k), ra),
            };
            start.rotations.extend(ra.iter().zip(rb).map(|(ra, rb)| ra.slerp(rb, w).normalize()));
            start.translations.extend_from_slice(a_at.local_translations(i));
        }
        Some(Target { start: Some(start), ..target })
    }

    /// Whether IK starts every frame from a motion's own ([`Target::following`], [`Target::onto`]
    /// onto the input's rig), rather than holding one frame.
    pub fn follows(&self) -> bool {
        self.start.as_ref().is_some_and(|s| s.rotations.len() > self.skeleton.len())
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

/// Where [`Target::onto`] starts IK on a file's skeleton.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Onto {
    /// From the file's first frame: what the features leave open holds its first pose, and the
    /// input's turns since its first frame are carried onto it ([`carry_open_turns`]).
    FirstFrame,
    /// From the input's own rotations, frame for frame: the file is of the input's rig.
    OwnRig,
    /// From the input's turns from its rest, carried onto the file's rest frame for frame: two
    /// rigs whose rests stand alike ([`RestTurns`]).
    Rests,
}

impl Onto {
    /// What `retarget` says of it.
    pub fn describe(self) -> &'static str {
        match self {
            Onto::FirstFrame => "the file's first frame; the input's twists and open turns carried from there",
            Onto::OwnRig => "the input's own frames, as the file is of the input's rig (the same joints and axes)",
            Onto::Rests => {
                "the input's own frames, turned from its rest pose onto the file's (the two rests stand alike)"
            }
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
