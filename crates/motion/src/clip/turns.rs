//! A rig's turns from its rest carried onto another rig: the two rests lined up ([`RestTurns`]),
//! and what the canonical skeleton cannot hold (turns about a bone past its last canonical joint)
//! put back on a result.

use glam::{Quat, Vec3};

use super::Target;
use crate::automap::without_namespace;
use crate::canonical::JOINTS;
use crate::ik;
use crate::retarget::Binding;
use crate::skeleton::{Motion, Pose, Skeleton};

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
pub(super) fn one_rig(a: &Skeleton, b: &Skeleton, binding: &Binding) -> bool {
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
