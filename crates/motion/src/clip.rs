//! The whole path for one file: BVH → canonical motion at the model rate → features, and back.

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};

use crate::automap::without_namespace;
use crate::bvh;
use crate::canonical::JOINTS;
use crate::error::{BvhWarning, Error, Result};
use crate::features::{self, Features, Placement, Quirks};
use crate::ik::{self, Sweeps};
use crate::resample::resample;
use crate::retarget::{Binding, CanonicalMotion, Proportions, SkeletonChoice, to_canonical};
use crate::skeleton::{Motion, Pose, Skeleton};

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

/// The limbs' bones [`RestTurns`] lines up at rest: from the joint that turns the bone to the
/// point at its end.
const LIMB_BONES: [(usize, usize); 12] = {
    use crate::canonical::joint::*;
    [
        (LEFT_ARM, LEFT_FORE_ARM),
        (LEFT_FORE_ARM, LEFT_HAND),
        (LEFT_HAND, LEFT_HAND_INDEX),
        (RIGHT_ARM, RIGHT_FORE_ARM),
        (RIGHT_FORE_ARM, RIGHT_HAND),
        (RIGHT_HAND, RIGHT_HAND_INDEX),
        (LEFT_UP_LEG, LEFT_LEG),
        (LEFT_LEG, LEFT_FOOT),
        (LEFT_FOOT, LEFT_TOE),
        (RIGHT_UP_LEG, RIGHT_LEG),
        (RIGHT_LEG, RIGHT_FOOT),
        (RIGHT_FOOT, RIGHT_TOE),
    ]
};

/// How far the torso's rest may stand from the other rig's for the two rests to be alike: the
/// hips to the neck, the neck to the head, and across the shoulders.
const TORSO_ALIKE_DEG: f32 = 25.0;
/// How far a limb's bone may point from the other rig's at rest and still be lined up onto it:
/// arms held out (a T-pose) or down at the sides (an A- or I-pose) line up; a limb folded back
/// on itself does not.
const LIMB_ALIKE_DEG: f32 = 100.0;

/// Two rigs' rests, lined up so that a turn from one rest means the same on the other. A BVH
/// rest pose is every rotation zero, so every joint's frame at rest is the file's world frame:
/// a turn from the rest, in the world, is a turn of the body. The two rests are faced one way
/// (across the hips), and each limb's bone that points elsewhere at rest (arms down against
/// arms out) is swung onto the other's by the least turn, after the swing of the bone above it.
/// Where the torsos do not stand alike at rest there is none: Bandai-Namco's files lay every bone
/// along x at rest, as their position channels and rotations make the body, and stand alike only
/// with each other.
pub struct RestTurns {
    /// Per canonical joint both rigs play: the source's joint, the target's, and the swing that
    /// lines the target's bone up onto the source's at rest, in the shared world.
    joints: Vec<(usize, usize, Quat)>,
    /// The target's parents.
    parents: Vec<Option<usize>>,
    /// From each rig's world to the one they share: up, then facing.
    source_frame: Quat,
    target_frame: Quat,
}

impl RestTurns {
    /// The rests of `source` (bound by `source_binding`) and `target`, lined up, if they stand alike.
    pub fn between(
        source: &Motion,
        source_binding: &Binding,
        target: &Skeleton,
        binding: &Binding,
    ) -> Option<RestTurns> {
        use crate::canonical::joint;
        let source_rest = Target::of(source, source_binding).skeleton;
        let rest = |skeleton: &Skeleton, binding: &Binding| {
            let pose = Motion::rest(skeleton.clone(), 1, 1.0).pose(0);
            let up = binding.map.up.to_y_up();
            let points: Vec<Option<Vec3>> = (0..JOINTS).map(|c| binding.point(c, skeleton, &pose)).collect();
            // Faced one way: across the hips onto +x, in the shared y-up world.
            let across = up * (points[joint::LEFT_UP_LEG]? - points[joint::RIGHT_UP_LEG]?);
            let level = Vec3::new(across.x, 0.0, across.z).try_normalize()?;
            let frame = Quat::from_rotation_arc(level, Vec3::X) * up;
            Some((frame, points.into_iter().map(|p| p.map(|p| frame * p)).collect::<Vec<_>>()))
        };
        let (source_frame, theirs) = rest(&source_rest, source_binding)?;
        let (target_frame, ours) = rest(target, binding)?;
        let bone = |points: &[Option<Vec3>], a: usize, b: usize| (points[b]? - points[a]?).try_normalize();
        let angle = |a: usize, b: usize| Some(bone(&theirs, a, b)?.angle_between(bone(&ours, a, b)?).to_degrees());
        let torso = [(joint::HIPS, joint::NECK), (joint::NECK, joint::NECK + 1), (joint::RIGHT_ARM, joint::LEFT_ARM)];
        if torso.iter().any(|&(a, b)| angle(a, b).is_none_or(|deg| deg > TORSO_ALIKE_DEG)) {
            return None;
        }
        // Each limb's bone swung onto the other rig's after its parent's swing, which it turns
        // with: a rest that differs at the shoulder (arms down) differs so all the way down the arm.
        let mut swings = [Quat::IDENTITY; JOINTS];
        let mut joints = Vec::new();
        for c in 1..JOINTS {
            let parent = crate::canonical::PARENTS[c].map_or(Quat::IDENTITY, |p| swings[p]);
            swings[c] = match LIMB_BONES.iter().find(|&&(a, _)| a == c) {
                Some(&(a, b)) => match (bone(&ours, a, b).map(|from| parent * from), bone(&theirs, a, b)) {
                    (Some(from), Some(to)) if from.angle_between(to).to_degrees() <= LIMB_ALIKE_DEG => {
                        Quat::from_rotation_arc(from, to) * parent
                    }
                    (Some(_), Some(_)) => return None,
                    _ => parent,
                },
                None => parent,
            };
            if let (Some(s), Some(t)) = (source_binding.indices[c], binding.indices[c]) {
                joints.push((s, t, swings[c]));
            }
        }
        let parents = target.joints.iter().map(|j| j.parent).collect();
        Some(RestTurns { joints, parents, source_frame, target_frame })
    }

    /// The target's local rotations, frame for frame, for `source` (at the result's rate), each
    /// frame as [`RestTurns::carry_frame`] with `held` (one frame, the target file's first).
    pub fn carry(&self, source: &Motion, held: &[Quat]) -> Vec<Quat> {
        (0..source.frames()).flat_map(|f| self.carry_frame(&source.pose(f), held)).collect()
    }

    /// The target's local rotations for one pose of the source: each joint both rigs play turns
    /// from the target's rest as the source's turns from its own, in the world; every other joint
    /// keeps its turn against its parent from `held`, a frame of the target's.
    pub fn carry_frame(&self, pose: &Pose, held: &[Quat]) -> Vec<Quat> {
        let joints = held.len();
        let mut wanted: Vec<Option<Quat>> = vec![None; joints];
        for &(s, t, swing) in &self.joints {
            // The source joint's turn from its rest, in the shared world.
            let turn = self.source_frame * pose.rotations[s] * self.source_frame.inverse();
            wanted[t] = Some(self.target_frame.inverse() * turn * swing * self.target_frame);
        }
        // Parents come before their children, so one pass turns each joint in its parent's world.
        let mut world = vec![Quat::IDENTITY; joints];
        let mut out = Vec::with_capacity(joints);
        for t in 0..joints {
            let parent = self.parents[t].map_or(Quat::IDENTITY, |p| world[p]);
            world[t] = wanted[t].unwrap_or(parent * held[t]).normalize();
            out.push((parent.inverse() * world[t]).normalize());
        }
        out
    }
}

/// Gives `result` (on the skeleton `binding` binds) the turns that its IK left open, from the motion
/// it was made from: `source` (bound by `source_binding`, at the result's rate, frame for frame). A
/// joint that plays a canonical joint in both, and below which (its End Site included) the map
/// places nothing in the result, turns against its parent as the source's does against its own,
/// from the first frame on: the head, the toes, a hand whose index is derived. A joint with one
/// point placed next below it twists about the bone to it as the source's does
/// (`carry_open_twists`): a forearm, a hand, a foot whose toe is its End Site, the neck.
/// `retarget --onto FILE` so keeps the capture's nods, toe bends, wrist turns and forearm twists,
/// where IK held the result's first-frame turn throughout. The two rigs' joints need not share
/// axes: the turn is carried through the way the two stand in the first frame, in the one world
/// their frames share (the result is placed where the source stood and faced). Past the source's
/// last frame its last holds.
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
    carry_open_twists(result, binding, source, source_binding, from, at, &weight);
    // What the map places below each joint, its own End Site included.
    let below = ik::nearest_points(&result.skeleton, binding);
    let (result_up, source_up) = (binding.map.up.to_y_up(), source_binding.map.up.to_y_up());
    let (result_then, source_then) = (result.pose(from), source.pose(at(from)));
    for c in 1..JOINTS {
        let (Some(t), Some(s)) = (binding.indices[c], source_binding.indices[c]) else { continue };
        if result.skeleton.joints[t].rotation_order().count() != 3 || !below[t].is_empty() {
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

/// The twist [`carry_open_turns_by`] carries: each joint that plays a canonical joint in both rigs and
/// whose nearest placed point below is one and the same canonical joint in both (a forearm and its
/// hand, a hand and its index, the neck and its head, a foot and its toe) twists about the bone to
/// that point to come nearest the source's turn in the world since frame `from`, carried onto the
/// result's turn then. That twist is what one point leaves open: IK turns such a joint by the
/// least turn onto its point, and the capture's forearm turns about itself as the hand does. Not
/// the upper arms and thighs, whose hinge sets theirs ([`crate::ik`]), nor the shins, which twist
/// with the thigh about the knee's one axis: carried, a shin kept whatever twist it had at `from`
/// against the hinge's (on cmu-daz onto another take, 2.9° off the capture's went to 10.4°).
/// Carried against its parent instead of in the world, a joint takes on its parent's error (the
/// Xia clips' shins went from 2.7° to 5.0°, and cmu-daz's forearms put back onto their own rig
/// came to 7.1° off, against 0.0°). The rest of the joint's turn stays the result's, and its
/// children keep their turn in the world, so that nothing IK placed moves.
fn carry_open_twists(
    result: &mut Motion,
    binding: &Binding,
    source: &Motion,
    source_binding: &Binding,
    from: usize,
    at: impl Fn(usize) -> usize,
    weight: impl Fn(usize) -> f32,
) {
    use crate::canonical::joint;
    let (frames, joints) = (result.frames(), result.skeleton.len());
    let points = one_point_below(binding, &result.skeleton);
    let source_points = one_point_below(source_binding, &source.skeleton);
    // Every joint's turn in the world, frame by frame: a twist below changes none but its own, as
    // its children keep theirs.
    let (result_up, source_up) = (binding.map.up.to_y_up(), source_binding.map.up.to_y_up());
    let turns = |motion: &Motion, up: Quat, f: usize| motion.pose(f).rotations.into_iter().map(move |r| up * r);
    let ours: Vec<Quat> = (0..frames).flat_map(|f| turns(result, result_up, f)).collect();
    let theirs: Vec<Quat> = (0..source.frames()).flat_map(|f| turns(source, source_up, f)).collect();
    let theirs = |f: usize, s: usize| theirs[at(f) * source.skeleton.len() + s];
    let then = result.pose(from);
    // The upper arms and thighs take their twist from their hinge, and a shin's is the thigh's: a
    // knee bends about one axis.
    let left =
        [joint::LEFT_ARM, joint::RIGHT_ARM, joint::LEFT_UP_LEG, joint::RIGHT_UP_LEG, joint::LEFT_LEG, joint::RIGHT_LEG];
    for c in (1..JOINTS).filter(|c| !left.contains(c)) {
        let (Some(t), Some(s), Some(point)) = (binding.indices[c], source_binding.indices[c], points[c]) else {
            continue;
        };
        if source_points[c] != Some(point) || result.skeleton.joints[t].rotation_order().count() != 3 {
            continue;
        }
        // The bone to the point, in the joint's own frame.
        let bone = binding.point(point, &result.skeleton, &then).map(|p| p - then.positions[t]);
        let Some(axis) = bone.and_then(|b| (then.rotations[t].inverse() * b).try_normalize()) else { continue };
        // The source joint's turn in the world since `from`, carried onto the result's as it stood then.
        let across = theirs(from, s).inverse() * ours[from * joints + t];
        let children: Vec<usize> = result.skeleton.children(t).collect();
        for f in from + 1..frames {
            let carried = theirs(f, s) * across;
            // The twist about the bone that brings the joint nearest the carried turn.
            let angle = twist_angle(ours[f * joints + t].inverse() * carried, axis) * weight(f).clamp(0.0, 1.0);
            let change = Quat::from_axis_angle(axis, angle);
            let i = f * joints + t;
            result.rotations[i] = (result.rotations[i] * change).normalize();
            for &child in &children {
                let k = f * joints + child;
                result.rotations[k] = (change.inverse() * result.rotations[k]).normalize();
            }
        }
    }
}

/// Per canonical joint, the canonical joint whose point is the one nearest the map places below the
/// joint that plays it (its End Site included), where there is exactly one ([`ik::nearest_points`]).
fn one_point_below(binding: &Binding, skeleton: &Skeleton) -> [Option<usize>; JOINTS] {
    let nearest = ik::nearest_points(skeleton, binding);
    std::array::from_fn(|c| match binding.indices[c].map(|t| &nearest[t][..]) {
        Some(&[point]) => point.canonical(binding),
        _ => None,
    })
}

/// The angle `q` turns about the unit `axis`, in its swing-twist split (the twist about `axis`
/// first, then the swing that moves `axis`).
fn twist_angle(q: Quat, axis: Vec3) -> f32 {
    2.0 * axis.dot(Vec3::new(q.x, q.y, q.z)).atan2(q.w)
}

/// [`same_rig`], with the hips where `binding` (of `a`) has them; no rig without hips.
fn one_rig(a: &Skeleton, b: &Skeleton, binding: &Binding) -> bool {
    binding.indices[crate::canonical::joint::HIPS].is_some_and(|hips| same_rig(a, b, hips))
}

/// Whether two skeletons are one rig, whose local rotations mean the same: the same joints, by name
/// (a namespace aside, as Mixamo's `mixamorig:` and `mixamorig2:` for two characters;
/// [`without_namespace`]) and parent, with the same channels, and every bone below the hips
/// (`hips`, a joint of both) pointing the same way (within 20°) where both have one. Their lengths
/// may differ, and so may the offsets down to the hips, which place the character (Bandai-Namco's
/// files put their hips where each capture starts).
pub fn same_rig(a: &Skeleton, b: &Skeleton, hips: usize) -> bool {
    let along = |x: Vec3, y: Vec3| match (x.try_normalize(), y.try_normalize()) {
        (Some(x), Some(y)) => x.dot(y) >= 20f32.to_radians().cos(),
        _ => true,
    };
    let places = |j: usize| j == hips || a.is_below(hips, j);
    a.len() == b.len()
        && a.joints.iter().zip(&b.joints).enumerate().all(|(j, (x, y))| {
            without_namespace(&x.name) == without_namespace(&y.name)
                && x.parent == y.parent
                && x.channels == y.channels
                && (places(j) || along(x.offset, y.offset))
        })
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
